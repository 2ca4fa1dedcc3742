"""``forcestate identify``: the joint file, --json, --plot, and one-line errors on bad input."""

import json

import numpy as np
import pytest

from cases.cli import main
from joints.io.jointfile import load_joint
from joints.io.record import Record
from joints.io.recordio import save_record
from joints.laws.surface import Surface
from joints.laws.terms import Coulomb, Linear

MASS = 2.0
LAW = Surface((Linear(k=9500.0, c=3.0), Coulomb(fc=4.0, v_slip=0.02)))


def rig_record(n=8000, fs=1000.0, f_drive=9.0):
    """A clean, self-consistent record: F = M a + f(x, v) on a ramped sine."""
    t = np.arange(n) / fs
    w = 2 * np.pi * f_drive
    dur = n / fs
    env = np.sin(np.pi * t / dur)
    denv = np.pi / dur * np.cos(np.pi * t / dur)
    ddenv = -(np.pi / dur) ** 2 * env
    amp = 2e-3
    x = amp * env * np.sin(w * t)
    v = amp * (denv * np.sin(w * t) + env * w * np.cos(w * t))
    a = amp * (ddenv * np.sin(w * t) + 2 * denv * w * np.cos(w * t) - env * w**2 * np.sin(w * t))
    return Record(t, MASS * a + LAW.force(x, v), x, v, a)


@pytest.fixture
def record_csv(tmp_path):
    p = tmp_path / "rig.csv"
    save_record(rig_record(), p)
    return p


def run(capsys, *argv):
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def test_identify_writes_the_joint_file(tmp_path, record_csv, capsys):
    out = tmp_path / "joint.json"
    code, stdout, err = run(capsys, "identify", str(record_csv), "--mass", "2", "--terms",
                            "linear,coulomb", "--no-drift", "-o", str(out))
    assert code == 0, err
    joint = load_joint(out)
    lin, cou = joint.surface.terms
    assert lin.k == pytest.approx(9500.0, rel=1e-6) and cou.fc == pytest.approx(4.0, rel=1e-6)
    assert "k" in lin.std and joint.table is not None and joint.test_mass is None
    assert "linear" in stdout and "9500" in stdout


def test_json_and_estimated_mass(tmp_path, record_csv, capsys):
    out = tmp_path / "joint.json"
    code, stdout, err = run(capsys, "identify", str(record_csv), "--terms", "linear,coulomb",
                            "--no-drift", "-o", str(out), "--json")
    assert code == 0, err
    d = json.loads(stdout)  # exactly one JSON object on stdout
    assert d["mass"]["estimated"] and d["mass"]["value"] == pytest.approx(MASS, rel=1e-6)
    assert {t["type"] for t in d["terms"]} == {"linear", "coulomb"}
    assert all("std" in t for t in d["terms"])
    assert d["quality"]["r2"] > 0.999999
    tm = load_joint(out).test_mass
    assert tm.value == pytest.approx(MASS, rel=1e-6) and tm.std >= 0


def test_auto_terms_say_why(tmp_path, record_csv, capsys):
    out = tmp_path / "joint.json"
    code, stdout, err = run(capsys, "identify", str(record_csv), "--mass", "2", "--terms",
                            "auto", "--no-drift", "-o", str(out))
    assert code == 0, err
    assert "chose linear + coulomb" in stdout and "held-out" in stdout
    assert [t.type for t in load_joint(out).surface.terms] == ["linear", "coulomb"]


def test_plots_are_written(tmp_path, record_csv, capsys):
    out, figs = tmp_path / "joint.json", tmp_path / "figs"
    code, _, err = run(capsys, "identify", str(record_csv), "--mass", "2", "--no-drift",
                       "--grid", "12x10", "-o", str(out), "--plot", str(figs))
    assert code == 0, err
    for name in ("surface.png", "projection.png", "residual.png"):
        assert (figs / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert load_joint(out).table.force_grid.shape == (12, 10)


def write(path, text):
    path.write_text(text)
    return path


ROWS = [[f"{i * 1e-3}", f"{np.sin(i)}", f"{np.cos(i)}", f"{i % 3}", f"{i % 5}"]
        for i in range(10)]


def csv(rows, header="t,force,x,v,a"):
    return header + "\n" + "".join(",".join(r) + "\n" for r in rows)


def with_cell(row, col, value):
    rows = [list(r) for r in ROWS]
    rows[row][col] = value
    return csv(rows)


GOOD = csv(ROWS)


@pytest.mark.parametrize("name, text, extra, match", [
    ("nan.csv", with_cell(3, 1, "nan"), [], "nan"),
    ("missing.csv", "t,x,v\n" + "".join(f"{i},{i},{i}\n" for i in range(10)), [], "force"),
    ("unequal.npz", None, [], "rows"),
    ("decreasing.csv", with_cell(5, 0, "0.001"), [], "increasing"),
    ("single.csv", "t,force,x\n0,1,2\n", [], "sample"),
    ("text.csv", with_cell(4, 2, "abc"), [], "abc"),
    ("empty.csv", "", [], "empty"),
    ("absent.csv", None, [], "no such file"),
    ("good.csv", GOOD, ["--grid", "1"], "--grid"),
    ("good.csv", GOOD, ["--grid", "twenty"], "--grid"),
    ("good.csv", GOOD, ["--mass", "-2"], "--mass"),
    ("good.csv", GOOD, ["--terms", "linear,spring"], "spring"),
    ("good.csv", GOOD, ["--calibration", "cal.csv"], "--cal-mass"),
])
def test_bad_input_is_one_line_and_writes_nothing(tmp_path, capsys, name, text, extra, match):
    path = tmp_path / name
    if name == "unequal.npz":
        np.savez(path, t=np.arange(10.0), force=np.ones(10), x=np.ones(9))
    elif text is not None:
        write(path, text)
    out = tmp_path / "joint.json"
    argv = ["identify", str(path), "-o", str(out), *extra]
    if "--mass" not in extra:
        argv += ["--mass", "2"]
    code, stdout, err = run(capsys, *argv)
    assert code != 0
    lines = err.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in err, err
    assert match.lower() in lines[0].lower(), lines[0]
    assert not out.exists()
    assert list(tmp_path.glob(".joint.json*")) == []  # no temporary left behind either
