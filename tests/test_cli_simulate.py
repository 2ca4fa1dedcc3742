"""``forcestate simulate``: files in, response CSV out, errors as one line."""

from __future__ import annotations

import json

import numpy as np
import pytest

from cases.cli import main
from structure.boomfile import load_boom
from structure.simulate.integrate import simulate
from structure.simulate.loads import load_forces_csv, parse
from structure.simulate.responsefile import columns, read_response

BOOM = """\
[boom]
base = "{base}"
{base_mass}

[[boom.node]]
mass = 2.0
terms = [{{type = "linear", k = 3.0e4, c = 4.0}}, {{type = "coulomb", fc = 8.0}}]

[[boom.node]]
mass = 1.5
terms = [{{type = "linear", k = 1.0e4, c = 1.0}}, {{type = "deadband", gap = 1e-3, k = 5e4, c = 10.0}}]

[[boom.node]]
mass = 1.0
k = 2.0e4
c = 2.0

[gravity]
g = 9.81
"""


@pytest.fixture
def boom_file(tmp_path):
    p = tmp_path / "boom.toml"
    p.write_text(BOOM.format(base="fixed", base_mass=""))
    return p


@pytest.fixture
def free_boom_file(tmp_path):
    p = tmp_path / "free.toml"
    p.write_text(BOOM.format(base="free", base_mass="base_mass = 40.0"))
    return p


def test_input_csv_drives_the_same_response_as_the_api(boom_file, tmp_path, capsys):
    forces = tmp_path / "forces.csv"
    t = np.linspace(0.0, 0.2, 81)
    forces.write_text("# a drive on nodes 1 and 3\nt,force[3],force[1]\n" + "".join(
        f"{a:.17g},{20 * np.sin(60 * a):.17g},{-5.0 * a:.17g}\n" for a in t.tolist()))
    out = tmp_path / "resp.csv"
    assert main(["simulate", str(boom_file), "--input", str(forces), "--t-end", "0.2",
                 "--output-interval", "1e-3", "--dt", "2.5e-4", "-o", str(out)]) == 0
    assert "wrote" in capsys.readouterr().out
    got = read_response(out)
    assert list(got) == columns(3)
    want = simulate(load_boom(boom_file), load_forces_csv(forces), 0.2, dt=2.5e-4,
                    output_interval=1e-3)
    np.testing.assert_array_equal(got["t"], want.t)
    for i in range(3):
        np.testing.assert_array_equal(got[f"x[{i + 1}]"], want.x[:, i])
        np.testing.assert_array_equal(got[f"v[{i + 1}]"], want.v[:, i])
        np.testing.assert_array_equal(got[f"link_force[{i + 1}]"], want.link_force[:, i])


def test_excitation_json_and_plots(free_boom_file, tmp_path, capsys):
    out = tmp_path / "r.csv"
    figs = tmp_path / "figs"
    assert main(["simulate", str(free_boom_file), "--state", "earth",
                 "--excitation", "impulse:node=3,area=0.05,t0=0.01,width=0.004",
                 "--excitation", "random:node=2,rms=1,fmax=200,seed=1", "--t-end", "0.1",
                 "--output-interval", "1e-3", "-o", str(out), "--plot", str(figs),
                 "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["success"] and summary["state"] == "earth" and summary["n_outputs"] == 101
    assert summary["output"] == str(out)
    assert set(summary["energy"]) >= {"work_external", "dissipated", "closure"}
    got = read_response(out)
    assert list(got) == columns(3, free_base=True)
    for name in ("displacements", "link_forces", "energy"):
        assert (figs / f"{name}.png").stat().st_size > 10_000
    # the seeded random excitation makes the run reproducible
    assert main(["simulate", str(free_boom_file), "--state", "earth",
                 "--excitation", "impulse:node=3,area=0.05,t0=0.01,width=0.004",
                 "--excitation", "random:node=2,rms=1,fmax=200,seed=1", "--t-end", "0.1",
                 "--output-interval", "1e-3", "-o", str(tmp_path / "again.csv"), "--json"]) == 0
    assert read_response(tmp_path / "again.csv")["x[3]"].tolist() == got["x[3]"].tolist()


@pytest.mark.parametrize("args, message", [
    (["--excitation", "sine:node=9,amp=1,freq=5"], "node 9 does not exist"),
    (["--excitation", "sine:node=1,amp=1"], "missing freq"),
    (["--excitation", "sine:node=1,amp=x,freq=5"], "amp must be a number"),
    (["--t-end", "-1"], "--t-end must be > 0"),
    (["--dt", "abc"], "--dt must be a number"),
])
def test_bad_input_is_one_line_and_no_file(boom_file, tmp_path, capsys, args, message):
    out = tmp_path / "r.csv"
    base = ["simulate", str(boom_file), "--t-end", "0.01", "-o", str(out)]
    assert main(base + args) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and message in err, err
    assert not out.exists()


def test_bad_forces_file_names_the_line(boom_file, tmp_path, capsys):
    forces = tmp_path / "f.csv"
    forces.write_text("t,force[1]\n0,1\n0.5,oops\n")
    assert main(["simulate", str(boom_file), "--input", str(forces), "--t-end", "0.1",
                 "-o", str(tmp_path / "r.csv")]) == 2
    assert "line 3: column 'force[1]': not a number 'oops'" in capsys.readouterr().err
    forces.write_text("t,force[1],speed\n0,1,2\n1,1,2\n")
    assert main(["simulate", str(boom_file), "--input", str(forces), "--t-end", "0.1",
                 "-o", str(tmp_path / "r.csv")]) == 2
    assert "unknown column 'speed'" in capsys.readouterr().err


def test_failed_integration_writes_nothing(tmp_path, capsys):
    boom = tmp_path / "b.toml"
    boom.write_text('[boom]\nbase = "fixed"\n[[boom.node]]\nmass = 1.0\nk = 1.0e6\n'
                    "[gravity]\ng = 0.0\n")
    out = tmp_path / "r.csv"
    assert main(["simulate", str(boom), "--excitation", "sine:node=1,amp=1,freq=5",
                 "--t-end", "5", "--dt", "0.01", "-o", str(out)]) == 2
    err = capsys.readouterr().err
    assert "non-finite" in err and err.count("\n") == 1
    assert not out.exists()


def test_help_documents_the_excitation_syntax(capsys):
    with pytest.raises(SystemExit):
        main(["simulate", "--help"])
    text = capsys.readouterr().out
    for kind in ("sine:", "sweep:", "impulse:", "random:", "FORCES.csv", "RK4"):
        assert kind in text


def test_spec_parser_builds_the_loads():
    s = parse("sweep:node=2,amp=3,f0=1,f1=10", t_end=2.0)
    assert (s.nodes, s.duration, s.f1) == ((2,), 2.0, 10.0)
    r = parse("random:node=1,rms=2,fmax=100,seed=7,duration=1")
    r2 = parse("random:node=1,rms=2,fmax=100,seed=7,duration=1")
    np.testing.assert_array_equal(r.values, r2.values)
    assert r.values.std() == pytest.approx(2.0, rel=0.15) and r.t[1] == pytest.approx(5e-3)
    with pytest.raises(ValueError, match="give duration"):
        parse("random:node=1,rms=2,fmax=100,seed=7")
    with pytest.raises(ValueError, match="node must be an integer"):
        parse("sine:node=1.5,amp=1,freq=2")
