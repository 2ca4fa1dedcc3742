"""``forcestate sweep``: the sweep file, the Dask runs (local and a real cluster), the outputs."""

import csv
import importlib.util
import os
import socket
from pathlib import Path

import numpy as np
import pytest

from cases.cli import main
from joints.errors import InputError
from joints.io.jointfile import Joint, ParameterCovariance, save_joint
from joints.laws.surface import Surface
from joints.laws.terms import Cubic, Linear
from structure.boomfile import load_boom
from structure.modes import boom_modes
from structure.sweep.spec import load_sweep

BOOM = """\
[boom]
base = "fixed"

[[boom.node]]
mass = 1.0
joint = "cubic.json"

[[boom.node]]
mass = 1.0
k = 3.0e4
c = 2.0

[[boom.node]]
mass = 0.5
terms = [{type = "linear", k = 9000.0, c = 1.0}, {type = "coulomb", fc = 2.0, v_slip = 0.05}]

[gravity]
g = 9.81
offload = 0.0
"""


@pytest.fixture
def folder(tmp_path: Path) -> Path:
    law = Surface((Linear(k=8000.0, c=1.0), Cubic(k3=4.5e9)))
    cov = np.array([[40.0**2, 0.0, -0.5 * 40.0 * 5e7],
                    [0.0, 0.05**2, 0.0],
                    [-0.5 * 40.0 * 5e7, 0.0, 5e7**2]])
    save_joint(Joint(surface=law, covariance=ParameterCovariance(
        ("0.linear.k", "0.linear.c", "1.cubic.k3"), cov)), tmp_path / "cubic.json")
    (tmp_path / "boom.toml").write_text(BOOM)
    return tmp_path


def _sweep(folder: Path, body: str, name: str = "s.toml") -> Path:
    p = folder / name
    p.write_text('[sweep]\nboom = "boom.toml"\n' + body)
    return p


def _rows(path: Path) -> list[dict[str, str]]:
    with open(path, newline="") as fh:
        return list(csv.DictReader(fh))


OFFLOAD = """\
state = "earth"
[sweep.analysis]
name = "modes"
n_modes = 2
[[sweep.parameter]]
name = "gravity.offload"
range = [0.0, 1.0, 3]
[[sweep.parameter]]
name = "link[2].linear.k"
values = [2.0e4, 3.0e4]
"""


def test_grid_sweep_gives_the_modes_of_each_point(folder, capsys):
    sw = _sweep(folder, OFFLOAD)
    assert main(["sweep", str(sw), "-o", str(folder / "out"), "--workers", "1"]) == 0
    rows = _rows(folder / "out" / "results.csv")
    assert list(rows[0]) == ["point", "gravity.offload", "link[2].linear.k", "output", "value"]
    assert len(rows) == 6 * 4  # 3 x 2 points, 2 modes x (frequency, damping ratio)
    boom = load_boom(folder / "boom.toml")
    for r in rows:
        if r["output"] != "mode[2].frequency":
            continue
        b = boom.replace(offload=float(r["gravity.offload"]))
        from structure.sweep.fields import set_field

        b = set_field(b, "link[2].linear.k", float(r["link[2].linear.k"]))
        res = boom_modes(b, "earth")
        assert float(r["value"]) == res.modes[res.flexible()[1]].frequency  # exact
    assert _rows(folder / "out" / "failures.csv") == []
    out = sorted(os.listdir(folder / "out"))
    assert "summary.json" in out and any(n.startswith("sweep_mode_1_frequency") for n in out)
    assert not [n for n in os.listdir(folder) if n.endswith(".part")]
    assert "wrote" in capsys.readouterr().out


def test_a_failed_point_is_recorded_and_the_sweep_goes_on(folder):
    # a tip mass whose weight the cubic joint cannot carry in its valid range fails in 1 g
    law = Surface((Linear(k=8000.0, c=1.0), Cubic(k3=4.5e9)), valid=((-3e-3, 3e-3), (-1.0, 1.0)))
    joint = Joint(surface=law)
    save_joint(joint, folder / "cubic.json")
    sw = _sweep(folder, 'state = "earth"\n[sweep.analysis]\nname = "modes"\n'
                        '[[sweep.parameter]]\nname = "node[3].mass"\nvalues = [0.5, 50.0, 1.0]\n')
    assert main(["sweep", str(sw), "-o", str(folder / "out"), "--workers", "2"]) == 0
    fails = _rows(folder / "out" / "failures.csv")
    assert [f["point"] for f in fails] == ["1"]
    assert fails[0]["parameters"] == "node[3].mass=50.0"
    assert "cannot be carried" in fails[0]["message"]
    assert {r["point"] for r in _rows(folder / "out" / "results.csv")} == {"0", "2"}


MC = """\
seed = 3
[sweep.analysis]
name = "earth-orbit"
n_modes = 1
[[sweep.parameter]]
name = "gravity.offload"
values = [0.0, 0.5]
[sweep.monte_carlo]
samples = 30
"""


def test_monte_carlo_sweep_is_the_same_on_one_and_two_workers_and_threads(folder):
    sw = _sweep(folder, MC)
    for i, extra in enumerate((["--workers", "1"], ["--workers", "2"], ["--workers", "2", "--threads"])):
        assert main(["sweep", str(sw), "-o", str(folder / f"o{i}"), "--no-figures", *extra]) == 0
    a = (folder / "o0" / "results.csv").read_bytes()
    assert a == (folder / "o1" / "results.csv").read_bytes() == (folder / "o2" / "results.csv").read_bytes()
    rows = _rows(folder / "o0" / "results.csv")
    assert list(rows[0])[:3] == ["point", "sample", "gravity.offload"]
    k = [float(r["value"]) for r in rows if r["output"] == "link[1].orbit.k" and r["point"] == "0"]
    # the draws of link[1].linear.k (std 40 N/m) are the orbit stiffness of link 1
    assert len(k) == 30 and 20.0 < np.std(k, ddof=1) < 60.0
    # common draws: the same sample has the same orbit stiffness at every off-load point
    k1 = [float(r["value"]) for r in rows if r["output"] == "link[1].orbit.k" and r["point"] == "1"]
    assert k == k1


@pytest.mark.slow
def test_sweep_on_a_real_cluster_matches_the_embedded_scheduler(folder, monkeypatch):
    distributed = pytest.importorskip("distributed")
    sw = _sweep(folder, MC)
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  host="127.0.0.1", dashboard_address=None) as cluster:
        assert main(["sweep", str(sw), "-o", str(folder / "cl"), "--no-figures",
                     "--scheduler", cluster.scheduler_address]) == 0
        monkeypatch.setenv("FORCESTATE_SCHEDULER", cluster.scheduler_address)
        assert main(["sweep", str(sw), "-o", str(folder / "env"), "--no-figures"]) == 0
    monkeypatch.delenv("FORCESTATE_SCHEDULER")
    assert main(["sweep", str(sw), "-o", str(folder / "loc"), "--no-figures"]) == 0
    loc = (folder / "loc" / "results.csv").read_bytes()
    assert (folder / "cl" / "results.csv").read_bytes() == loc
    assert (folder / "env" / "results.csv").read_bytes() == loc


def _closed_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.mark.parametrize("body, extra, msg", [
    ('[sweep.analysis]\nname = "modes"\n[[sweep.parameter]]\nname = "gravity.offlaod"\n'
     'values = [0.1]\n', [], "unknown parameter 'gravity.offlaod'"),
    ('[sweep.analysis]\nname = "modes"\n[[sweep.parameter]]\nname = "link[2].cubic.k3"\n'
     'values = [1.0]\n', [], "link 2 has no 'cubic' term"),
    ('[sweep.analysis]\nname = "modes"\n[[sweep.parameter]]\nname = "node[9].mass"\n'
     'values = [1.0]\n', [], "node 9 is not within 1..3"),
    ('[sweep.analysis]\nname = "modes"\n[[sweep.parameter]]\nname = "analysis.t_end"\n'
     'values = [1.0]\n', [], "'t_end' is not an option of analysis 'modes'"),
    ('[sweep.analysis]\nname = "modes"\n[[sweep.parameter]]\nname = "gravity.g"\n'
     'values = []\n', [], "values is empty"),
    ('[sweep.analysis]\nname = "modes"\n[[sweep.parameter]]\nname = "gravity.g"\n'
     'range = [0.0, 9.81, 0]\n', [], "range count must be >= 1"),
    ('[sweep.analysis]\nname = "simulate"\n', [], "needs t_end"),
    ('analysis = "modes"\n[sweep.analysis]\nn_modes = 2\n', [], "not valid TOML"),
    ('[sweep.analysis]\nname = "modes"\n[sweep.monte_carlo]\nsamples = 5\n', [], "needs 'seed'"),
    ('[sweep.analysis]\nname = "modes"\n', ["--scheduler", "tcp://127.0.0.1:{port}",
                                              "--timeout", "1"], "cannot be reached"),
])
def test_bad_sweep_gives_one_line_exit_2_and_no_output(folder, capsys, body, extra, msg):
    sw = _sweep(folder, body)
    port = _closed_port()
    extra = [e.format(port=port) for e in extra]
    assert main(["sweep", str(sw), "-o", str(folder / "out"), *extra]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and msg in err, err
    assert not (folder / "out").exists()
    assert not [n for n in os.listdir(folder) if n.startswith(".out")]


def test_interrupted_sweep_leaves_no_output_and_keeps_an_old_one(folder, monkeypatch):
    sw = _sweep(folder, OFFLOAD)
    (folder / "out").mkdir()
    (folder / "out" / "results.csv").write_text("old\n")
    import structure.sweep.results as results

    def interrupt(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(results, "_figures", interrupt)
    assert main(["sweep", str(sw), "-o", str(folder / "out"), "--workers", "1"]) == 130
    assert (folder / "out" / "results.csv").read_text() == "old\n"
    assert sorted(os.listdir(folder / "out")) == ["results.csv"]
    assert not [n for n in os.listdir(folder) if n.startswith(".out")]


def test_analysis_options_sweep_as_analysis_names(folder):
    sw = _sweep(folder, """\
state = "orbit"
[sweep.analysis]
name = "simulate"
t_end = 0.2
output_interval = 0.001
excitation = {kind = "sine", node = 3, amp = 1.0, freq = 8.0}
[[sweep.parameter]]
name = "analysis.excitation.amp"
values = [1.0, 2.0]
[[sweep.parameter]]
name = "analysis.state"
values = ["orbit", "earth"]
""")
    spec = load_sweep(sw)
    assert spec.n_points == 4 and spec.options["state"] == "orbit"
    assert main(["sweep", str(sw), "-o", str(folder / "out"), "--workers", "2", "--threads"]) == 0
    rows = _rows(folder / "out" / "results.csv")
    peak = {(r["analysis.excitation.amp"], r["analysis.state"]): float(r["value"])
            for r in rows if r["output"] == "x[3].peak"}
    assert len(peak) == 4
    # twice the force, (nearly) twice the motion: the Coulomb joint keeps it from exact
    assert 1.5 < peak[("2.0", "orbit")] / peak[("1.0", "orbit")] < 2.5


def test_frf_without_harmonic_balance_is_a_clear_error(folder, monkeypatch):
    if importlib.util.find_spec("structure.harmonic") is not None:
        pytest.skip("harmonic balance is installed: the adapter runs instead")
    sw = _sweep(folder, '[sweep.analysis]\nname = "frf"\nforce = 1.0\nband = [2.0, 30.0]\n')
    with pytest.raises(InputError, match="needs harmonic balance"):
        load_sweep(sw)


def test_frf_sweep_through_harmonic_balance(folder):
    if importlib.util.find_spec("structure.harmonic") is None:
        pytest.skip("harmonic balance (structure.harmonic) is not installed")
    sw = _sweep(folder, '[sweep.analysis]\nname = "frf"\nforce = 0.5\nband = [5.0, 40.0]\n'
                        '[[sweep.parameter]]\nname = "analysis.force"\nvalues = [0.5, 1.0]\n')
    assert main(["sweep", str(sw), "-o", str(folder / "out"), "--workers", "1"]) == 0
    rows = _rows(folder / "out" / "results.csv")
    amp = {r["analysis.force"]: float(r["value"]) for r in rows if r["output"] == "x[3].peak_amplitude"}
    assert amp["1.0"] > amp["0.5"] > 0


def test_parquet_table_matches_the_csv_when_pyarrow_is_there(folder):
    pq = pytest.importorskip("pyarrow.parquet")
    sw = _sweep(folder, MC)
    assert main(["sweep", str(sw), "-o", str(folder / "out"), "--no-figures", "--workers", "1"]) == 0
    tab = pq.read_table(folder / "out" / "results.parquet").to_pydict()
    rows = _rows(folder / "out" / "results.csv")
    assert tab["value"] == [float(r["value"]) for r in rows]
    assert tab["output"] == [r["output"] for r in rows]


def test_sweep_figure_axes_carry_units():
    from structure.sweep.results import axis_label

    assert axis_label("earth.mode[1].frequency") == "earth.mode[1].frequency [Hz]"
    assert axis_label("link[2].coulomb.fc") == "link[2].coulomb.fc [N]"   # from the registry
    assert axis_label("link[1].cubic.k3") == "link[1].cubic.k3 [N/m^3]"
    assert axis_label("link[1].force.peak") == "link[1].force.peak [N]"
    assert axis_label("x[3].peak") == "x[3].peak [m]"
    assert axis_label("gravity.offload") == "gravity.offload [-]"
    assert axis_label("something.unknown") == "something.unknown"
