"""``forcestate export`` and ``forcestate cosim``: outputs, agreement with simulate, errors."""

from __future__ import annotations

import json

import numpy as np
import pytest
from closeness import FMU_CS_REL

from cases.cli import main
from joints.io.jointfile import Joint, save_joint
from joints.laws.table import Table

BOOM = """\
[boom]
base = "fixed"
[[boom.node]]
mass = 1.0
terms = [{type = "linear", k = 4000.0, c = 1.5}, {type = "coulomb", fc = 2.0, v_slip = 0.01}]
[[boom.node]]
mass = 0.8
joint = "tab.json"
[[boom.node]]
mass = 0.5
k = 2500.0
c = 0.8
[gravity]
g = 9.81
"""


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    d = tmp_path_factory.mktemp("cli")
    xc, vc = np.linspace(-0.02, 0.02, 9), np.linspace(-1.0, 1.0, 7)
    x, v = np.meshgrid(xc, vc, indexing="ij")
    save_joint(Joint(table=Table.from_cells(xc, vc, 3000 * x + 2 * v + 1e6 * x**3,
                                            extrapolation="linear")), d / "tab.json")
    (d / "boom.toml").write_text(BOOM)
    (d / "ideal.toml").write_text(BOOM.replace(", v_slip = 0.01", ""))
    t = np.linspace(0.0, 0.5, 51)
    np.savetxt(d / "forces.csv", np.column_stack([t, 20 * np.sin(2 * np.pi * 3 * t)]),
               delimiter=",", header="t,force[3]", comments="")
    np.savetxt(d / "short.csv", np.column_stack([t[:10], t[:10]]), delimiter=",",
               header="t,force[3]", comments="")
    return d


def run_json(capsys, argv):
    assert main(argv) == 0
    return json.loads(capsys.readouterr().out)


def test_export_writes_a_validated_fmu(files, capsys):
    out = files / "b2.fmu"
    s = run_json(capsys, ["export", str(files / "boom.toml"), "-o", str(out), "--step", "1e-4",
                          "--json"])
    assert out.is_file() and s["fmu"] == str(out)
    assert (s["fmi"], s["kind"], s["step"], s["inputs"], s["outputs"]) == (2, "cs", 1e-4, 3, 9)
    assert s["validation"]["ok"] and s["validation"]["problems"] == []
    assert s["token"].startswith("{") and len(s["token"]) == 38
    assert not [p for p in files.iterdir() if p.name.startswith(".b2.fmu")]  # no temp left


@pytest.mark.parametrize("fmi,kind", [("3", "cs"), ("2", "me"), ("3", "me")])
def test_export_other_kinds(files, capsys, fmi, kind):
    out = files / f"b{fmi}{kind}.fmu"
    s = run_json(capsys, ["export", str(files / "boom.toml"), "-o", str(out), "--fmi", fmi,
                          "--kind", kind, "--json"])
    assert (s["fmi"], s["kind"]) == (int(fmi), kind) and s["validation"]["ok"]
    assert s["event_indicators"] == (2 if kind == "me" else 0)  # the Coulomb ramp's edges
    assert s["step"] > 0  # the default step of forcestate simulate


def test_export_human_output(files, capsys):
    assert main(["export", str(files / "boom.toml"), "-o", str(files / "h.fmu")]) == 0
    text = capsys.readouterr().out
    assert "FMI 2.0 Co-Simulation" in text and "fmpy validation: no problem" in text


def test_cosim_drives_the_fmu_with_simulate_s_input_file(files, capsys, tmp_path):
    fmu = files / "b2c.fmu"
    assert main(["export", str(files / "boom.toml"), "-o", str(fmu), "--step", "1e-4"]) == 0
    capsys.readouterr()
    s = run_json(capsys, ["cosim", str(fmu), "--input", str(files / "forces.csv"), "--t-end",
                          "0.5", "--step", "0.01", "-o", str(tmp_path / "co.csv"), "--json"])
    assert s["n_outputs"] == 51 and s["fmi"] == 2
    assert main(["simulate", str(files / "boom.toml"), "--input", str(files / "forces.csv"),
                 "--t-end", "0.5", "--dt", "1e-4", "--output-interval", "0.01",
                 "-o", str(tmp_path / "sim.csv")]) == 0
    capsys.readouterr()
    co = np.genfromtxt(tmp_path / "co.csv", delimiter=",", names=True)
    sim = np.genfromtxt(tmp_path / "sim.csv", delimiter=",", names=True)
    assert co.dtype.names == sim.dtype.names  # the same response CSV columns
    a, b = np.array(co.tolist()), np.array(sim.tolist())
    assert np.max(np.abs(a - b) / np.max(np.abs(b), axis=0)) < FMU_CS_REL


def test_cosim_settings_and_defaults(files, capsys, tmp_path):
    fmu = files / "b2s.fmu"
    assert main(["export", str(files / "boom.toml"), "-o", str(fmu), "--step", "2e-4"]) == 0
    capsys.readouterr()
    s = run_json(capsys, ["cosim", str(fmu), "--t-end", "0.01", "--set", "x[3]=0.002",
                          "--set", "mass[3]=0.6", "-o", str(tmp_path / "r.csv"), "--json"])
    assert s["step"] == 2e-4  # the FMU's default experiment step
    r = np.genfromtxt(tmp_path / "r.csv", delimiter=",", names=True)
    assert r["x3"][0] == 0.002 and abs(r["x3"][-1]) < 0.002


@pytest.mark.parametrize("argv,words", [
    (["export", "{d}/none.toml", "-o", "{d}/x.fmu"], "none.toml"),
    (["export", "{d}/boom.toml", "-o", "{d}/x.zip"], ".fmu"),
    (["export", "{d}/boom.toml", "-o", "{d}/x.fmu", "--step", "-1"], "--step"),
    (["export", "{d}/ideal.toml", "-o", "{d}/x.fmu", "--kind", "me"], "v_reg"),
    (["cosim", "{d}/none.fmu", "--t-end", "1", "-o", "{d}/x.csv"], "does not exist"),
    (["cosim", "{d}/h.fmu", "--t-end", "1", "--input", "{d}/short.csv", "-o", "{d}/x.csv"],
     "cover"),
    (["cosim", "{d}/h.fmu", "--t-end", "0.1", "--set", "mass[9]=1", "-o", "{d}/x.csv"],
     "mass[9]"),
    (["cosim", "{d}/h.fmu", "--t-end", "0.1", "--set", "mass[1]=-1", "-o", "{d}/x.csv"],
     "mass[1] = -1"),
    (["cosim", "{d}/h.fmu", "--t-end", "abc", "-o", "{d}/x.csv"], "--t-end"),
])
def test_errors_are_one_line_and_leave_no_output(files, capsys, argv, words):
    if not (files / "h.fmu").exists():
        assert main(["export", str(files / "boom.toml"), "-o", str(files / "h.fmu")]) == 0
    capsys.readouterr()
    args = [a.format(d=files) for a in argv]
    assert main(args) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and words in err, err
    assert not (files / "x.fmu").exists() and not (files / "x.csv").exists()
    assert not [p for p in files.iterdir() if p.name.startswith(".x.")]


@pytest.mark.parametrize("verb", ["export", "cosim"])
def test_help(verb, capsys):
    with pytest.raises(SystemExit) as exc:
        main([verb, "--help"])
    assert exc.value.code == 0
    text = capsys.readouterr().out
    assert "force[i]" in text and "--json" in text
