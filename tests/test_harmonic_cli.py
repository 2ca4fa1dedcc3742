"""``forcestate frf`` and ``forcestate nlmodes``: files, columns, and bad input."""

import csv
import json

import numpy as np
import pytest

from cases.cli import main

BOOM = """\
[boom]
base = "fixed"

[[boom.node]]
mass = 1.0
terms = [{type = "linear", k = 1.0e4, c = 4.0}, {type = "cubic", k3 = 5.0e8}]

[[boom.node]]
mass = 0.5
k = 2.0e4
c = 1.0

[gravity]
g = 9.81
offload = 0.0
"""


@pytest.fixture
def boom(tmp_path):
    p = tmp_path / "boom.toml"
    p.write_text(BOOM)
    return p


def _rows(path):
    with open(path) as fh:
        return list(csv.DictReader(fh))


def test_frf_writes_the_columns(boom, tmp_path, capsys):
    out = tmp_path / "frf.csv"
    assert main(["frf", str(boom), "--node", "2", "--force", "1", "--band", "5:30", "--harmonics", "3",
                 "-o", str(out), "--json", "--plot", str(tmp_path / "figs")]) == 0
    s = json.loads(capsys.readouterr().out)
    rows = _rows(out)
    assert list(rows[0]) == ["frequency", "h1[1]", "h1[2]", "amplitude[1]", "amplitude[2]", "stable"]
    f = np.array([float(r["frequency"]) for r in rows])
    assert f[0] == 5.0 and f[-1] == pytest.approx(30.0) and len(rows) == s["points"]
    assert {r["stable"] for r in rows} <= {"0", "1"}
    assert (tmp_path / "figs" / "frf.png").stat().st_size > 2000


def test_frf_force_continuation(boom, tmp_path):
    out = tmp_path / "force.csv"
    assert main(["frf", str(boom), "--node", "2", "--frequency", "12", "--force-range", "0.1:2",
                 "--harmonics", "3", "-o", str(out)]) == 0
    rows = _rows(out)
    assert list(rows[0])[:2] == ["frequency", "force"]
    assert float(rows[0]["force"]) == 0.1 and float(rows[-1]["force"]) == pytest.approx(2.0)
    assert all(float(r["frequency"]) == 12.0 for r in rows)


def test_nlmodes_writes_the_columns(boom, tmp_path):
    out = tmp_path / "modes.csv"
    assert main(["nlmodes", str(boom), "--mode", "1", "--amplitudes", "1e-5:2e-3", "--points", "8",
                 "--harmonics", "3", "-o", str(out)]) == 0
    rows = _rows(out)
    assert list(rows[0]) == ["amplitude", "frequency", "damping_ratio", "shape[1]", "shape[2]"]
    f = [float(r["frequency"]) for r in rows]
    assert len(rows) == 8 and f[-1] > f[0]      # the cubic hardens


@pytest.mark.parametrize("args, needle", [
    (["--node", "2", "--force", "1", "--band", "30:5"], "empty"),
    (["--node", "2", "--force", "1", "--band", "5:5"], "empty"),
    (["--node", "2", "--force", "0", "--band", "5:30"], "non-zero"),
    (["--node", "7", "--force", "1", "--band", "5:30"], "node 7 does not exist"),
    (["--node", "2", "--frequency", "12", "--force-range", "0:2"], "force-range"),
])
def test_frf_bad_input(boom, tmp_path, capsys, args, needle):
    out = tmp_path / "frf.csv"
    assert main(["frf", str(boom), *args, "-o", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and needle in err
    assert not out.exists()


def test_diverging_law_is_one_line(tmp_path, capsys):
    # a measured table that stops at 1 mm, extrapolation "error": a drive that takes the joint
    # beyond it has no answer the law can give
    from joints.io.jointfile import Joint, save_joint
    from joints.laws.table import Table

    xc, vc = np.linspace(-1e-3, 1e-3, 11), np.linspace(-1.0, 1.0, 11)
    t = Table.from_cells(xc, vc, 1.0e4 * xc[:, None] + 4.0 * vc[None, :], extrapolation="error")
    save_joint(Joint(table=t), tmp_path / "t.json")
    p = tmp_path / "tab.toml"
    p.write_text('[boom]\nbase = "fixed"\n[[boom.node]]\nmass = 1.0\njoint = "t.json"\n'
                 'law = "table"\n[gravity]\ng = 0.0\n')
    out = tmp_path / "frf.csv"
    assert main(["frf", str(p), "--node", "1", "--force", "50", "--band", "5:30", "-o", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "link 1" in err and "range" in err
    assert not out.exists()


def test_nlmodes_bad_input(boom, tmp_path, capsys):
    out = tmp_path / "m.csv"
    assert main(["nlmodes", str(boom), "--mode", "5", "--amplitudes", "1e-5:1e-3", "-o", str(out)]) == 2
    assert "mode 5 does not exist" in capsys.readouterr().err
    assert main(["nlmodes", str(boom), "--mode", "1", "--amplitudes", "1e-3:1e-5", "-o", str(out)]) == 2
    assert "empty" in capsys.readouterr().err
    assert not out.exists()
