"""``forcestate linearize``: JSON contract, Earth vs space, sweeps, plots, one-line errors."""

import json
import math

import numpy as np
import pytest

from cases.cli import main
from joints.io.jointfile import Joint, save_joint
from joints.laws.surface import Surface
from joints.laws.table import Table
from joints.laws.terms import Coulomb, Cubic, Linear
from joints.linearize.linearization import secant, tangent
from joints.linearize.reference import earth_state

K, K3, FC, P = 8291.0, 4.5e9, 5.05, 19.6133
RANGE = ((-4e-3, 4e-3), (-0.5, 0.5))
CUBIC = Surface((Linear(k=K, c=5.95), Cubic(k3=K3)), valid=RANGE)
FRICTION = Surface((Linear(k=K, c=1.0), Coulomb(fc=FC)), valid=RANGE)


@pytest.fixture
def joints_dir(tmp_path):
    save_joint(Joint(surface=CUBIC), tmp_path / "cubic.json")
    save_joint(Joint(surface=FRICTION), tmp_path / "friction.json")
    xe, ve = np.linspace(*RANGE[0], 21), np.linspace(*RANGE[1], 21)
    xc, vc = (xe[1:] + xe[:-1]) / 2, (ve[1:] + ve[:-1]) / 2
    X, V = np.meshgrid(xc, vc, indexing="ij")
    table = Table.from_cells(xc, vc, CUBIC.force(X, V), x_range=RANGE[0], v_range=RANGE[1])
    save_joint(Joint(surface=CUBIC, table=table), tmp_path / "both.json")
    return tmp_path


def run_json(capsys, *argv):
    assert main(["linearize", *map(str, argv), "--json"]) == 0
    out = capsys.readouterr()
    assert out.err == ""
    return json.loads(out.out)


def test_state_json_contract(joints_dir, capsys):
    d = run_json(capsys, joints_dir / "cubic.json", "--x0", 1e-3, "--amplitude", 5e-4, "--frequency", 20)
    assert set(d["tangent"]) >= {"k", "c"}
    assert set(d["secant"]) >= {"k", "c", "energy_per_cycle", "loss_factor"}
    t, q = tangent(CUBIC, 1e-3, 0.0), secant(CUBIC, 1e-3, 5e-4, 20.0)
    assert d["tangent"]["k"] == t.k and d["tangent"]["c"] == t.c
    assert d["secant"]["k"] == q.k and d["secant"]["energy_per_cycle"] == q.energy_per_cycle
    assert d["secant"]["loss_factor"] == q.loss_factor
    assert d["energy_check"]["ok"] is True and d["warnings"] == []


def test_default_state_is_the_unloaded_one(joints_dir, capsys):
    d = run_json(capsys, joints_dir / "cubic.json")
    assert d["x0"] == 0.0 and d["tangent"]["k"] == K and d["secant"] is None


def test_preload_json_contract_earth_vs_space(joints_dir, capsys):
    d = run_json(capsys, joints_dir / "cubic.json", "--preload", P, "--offload", 0.5,
                 "--amplitude", 5e-4, "--frequency", 20)
    for side in ("earth", "space"):
        assert set(d[side]) >= {"x0", "tangent", "secant"}
        assert set(d[side]["tangent"]) >= {"k", "c"}
        assert set(d[side]["secant"]) >= {"k", "c", "energy_per_cycle", "loss_factor"}
    x0 = earth_state(CUBIC, P, 0.5).x0
    assert d["earth"]["x0"] == x0 and d["space"]["x0"] == 0.0
    assert d["earth"]["tangent"]["k"] == pytest.approx(K + 3 * K3 * x0**2, rel=1e-12)
    assert d["difference"]["tangent"]["k"] == pytest.approx(3 * K3 * x0**2, rel=1e-9)


def test_friction_earth_state_is_a_band_and_tangent_c_is_null(joints_dir, capsys):
    d = run_json(capsys, joints_dir / "friction.json", "--preload", P, "--amplitude", 3e-4,
                 "--frequency", 20)
    st = d["earth"]["state"]
    assert st["set_valued"] is True
    assert st["band"] == pytest.approx([(P - FC) / K, (P + FC) / K], rel=1e-10)
    assert d["earth"]["tangent"]["c"] is None and d["earth"]["tangent"]["differentiable"] is False
    w = 2 * math.pi * 20
    assert d["earth"]["secant"]["c"] == pytest.approx(1.0 + 4 * FC / (math.pi * 3e-4 * w), rel=1e-9)


def test_sweep(joints_dir, capsys):
    d = run_json(capsys, joints_dir / "cubic.json", "--preload", P, "--frequency", 20,
                 "--sweep", "1e-4:1e-3:4")
    sw = d["sweep"]["space"]
    assert sw["amplitude"] == pytest.approx([1e-4, 4e-4, 7e-4, 1e-3])
    assert sw["k"] == pytest.approx([K + 0.75 * K3 * a**2 for a in sw["amplitude"]], rel=1e-9)
    assert len(d["sweep"]["earth"]["c"]) == 4


def test_table_law(joints_dir, capsys):
    d = run_json(capsys, joints_dir / "both.json", "--law", "table", "--x0", 1e-3)
    assert d["law"] == "table"
    # 1 mm is a cell centre of the 20-cell grid: the slope errs by k3 h^2 exactly
    assert d["tangent"]["k"] == pytest.approx(K + 3 * K3 * 1e-6 + K3 * 4e-4**2, rel=1e-9)


def test_human_output_and_plot(joints_dir, capsys):
    plots = joints_dir / "figs"
    assert main(["linearize", str(joints_dir / "friction.json"), "--preload", str(P),
                 "--amplitude", "3e-4", "--frequency", "20", "--plot", str(plots)]) == 0
    out = capsys.readouterr().out
    assert "earth (1 g)" in out and "space (orbit)" in out and "stick band" in out
    png = plots / "linearize.png"
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_energy_warning_on_stderr(tmp_path, capsys):
    save_joint(Joint(surface=Surface((Linear(k=K, c=-1.0),), valid=RANGE)), tmp_path / "bad.json")
    assert main(["linearize", str(tmp_path / "bad.json")]) == 0
    err = capsys.readouterr().err
    assert "warning: tangent damping df/dv < 0" in err


@pytest.mark.parametrize("args,match", [
    (["--amplitude", "-1e-3", "--frequency", "20"], "--amplitude must be > 0"),
    (["--amplitude", "1e-3", "--frequency", "0"], "--frequency must be > 0"),
    (["--amplitude", "1e-3"], "--amplitude needs --frequency"),
    (["--preload", "1000"], "preload 1000 N cannot be carried"),
    (["--preload", "10", "--offload", "2"], "--offload must be within 0..1"),
    (["--offload", "0.5"], "--offload needs --preload"),
    (["--x0", "0", "--preload", "10"], "either --x0 or --preload"),
    (["--x0", "one"], "--x0 must be a number"),
    (["--sweep", "1e-3:1e-4:5", "--frequency", "20"], "--sweep: sweep amplitudes must satisfy"),
    (["--sweep", "1e-4:1e-3", "--frequency", "20"], "--sweep: sweep must be A1:A2:N"),
    (["--sweep", "1e-4:1e-3:1", "--frequency", "20"], "N >= 2"),
    (["--sweep", "1e-4:1e-3:5"], "--sweep needs --frequency"),
])
def test_bad_arguments_are_one_line_and_write_nothing(joints_dir, capsys, args, match):
    plots = joints_dir / "never"
    rc = main(["linearize", str(joints_dir / "cubic.json"), *args, "--plot", str(plots)])
    out = capsys.readouterr()
    assert rc == 2
    assert out.err.count("\n") == 1 and match in out.err and "Traceback" not in out.err
    assert out.out == "" and not plots.exists()


def test_missing_joint_file(tmp_path, capsys):
    assert main(["linearize", str(tmp_path / "none.json")]) == 2
    assert "joint file does not exist" in capsys.readouterr().err
