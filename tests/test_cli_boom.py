"""The boom verbs: ``forcestate modes`` and ``forcestate earth-orbit``."""

import json

import pytest
from closeness import MODES_REL

from cases.cli import main
from joints.io.jointfile import Joint, save_joint
from joints.laws.surface import Surface
from joints.laws.terms import Cubic, Linear

BOOM = """
[boom]
base = "fixed"

[[boom.node]]
mass = 2.0
joint = "cubic.json"

[[boom.node]]
mass = 1.0
terms = [{type = "linear", k = 8000.0, c = 1.0}, {type = "coulomb", fc = 3.0}]

[[boom.node]]
mass = 0.5
k = 2.0e4
c = 0.5

[gravity]
g = 9.81
"""


@pytest.fixture
def boom_file(tmp_path):
    save_joint(Joint(surface=Surface((Linear(k=8e3, c=2.0), Cubic(k3=4.5e9)))), tmp_path / "cubic.json")
    (tmp_path / "boom.toml").write_text(BOOM)
    return tmp_path / "boom.toml"


def _json(capsys, argv):
    assert main(argv) == 0
    out = capsys.readouterr().out
    return json.loads(out)


def test_modes_json_contract(boom_file, capsys):
    from structure.boomfile import load_boom
    from structure.modes import boom_modes

    for state in ("earth", "orbit"):
        d = _json(capsys, ["modes", str(boom_file), "--state", state, "--json"])
        assert d["state"] == state and d["method"] == "tangent"
        f = [m["frequency"] for m in d["modes"]]
        assert f == sorted(f) and len(f) == 3
        assert all(len(m["shape"]) == 3 and "damping_ratio" in m for m in d["modes"])
        want = boom_modes(load_boom(boom_file), state)
        assert f == pytest.approx([m.frequency for m in want.modes], rel=MODES_REL)
    d = _json(capsys, ["modes", str(boom_file), "--state", "earth", "--amplitude", "1e-3", "--json"])
    assert d["method"] == "secant" and d["amplitude"] == 1e-3
    assert all(m["converged"] for m in d["modes"])


def test_modes_table(boom_file, capsys):
    assert main(["modes", str(boom_file)]) == 0
    out = capsys.readouterr().out
    assert "modes in state 'orbit'" in out and "frequency" in out
    assert "kink" in out  # the friction link's tangent is taken at its step


def test_earth_orbit_json_and_plots(boom_file, tmp_path, capsys):
    d = _json(capsys, ["earth-orbit", str(boom_file), "--json", "--plot", str(tmp_path / "fig")])
    assert len(d["links"]) == 3
    e, o = d["links"][0]["earth"], d["links"][0]["orbit"]
    assert e["x0"] > 0 and o["x0"] == 0.0
    k3, k = 4.5e9, 8e3
    assert e["k"] == pytest.approx(k + 3 * k3 * e["x0"] ** 2, rel=1e-12) and o["k"] == k
    assert set(d["modes"]) == {"earth", "orbit"}
    # link 1 carries everything: its load is the whole weight
    assert e["load"] == pytest.approx(3.5 * 9.81, rel=1e-14)
    names = sorted(p.name for p in (tmp_path / "fig").iterdir())
    assert names == sorted(["modes_earth_orbit.png", "links_earth_orbit.png", "static_deflection.png",
                            "mode_shapes.png", "link1_earth_orbit.png", "link2_earth_orbit.png"])
    assert all((tmp_path / "fig" / n).stat().st_size > 10_000 for n in names)
    assert [str(tmp_path / "fig" / n) for n in sorted(names)] == sorted(d["figures"])


def test_earth_orbit_table(boom_file, capsys):
    assert main(["earth-orbit", str(boom_file), "--amplitude", "0.5e-3"]) == 0
    out = capsys.readouterr().out
    assert "1 g versus orbit" in out and "secant, link amplitude 0.0005 m" in out
    assert out.count("\n") > 10


@pytest.mark.parametrize(("argv", "message"), [
    (["modes", "{dir}/none.toml"], "boom file does not exist"),
    (["modes", "{boom}", "--amplitude", "-1"], "--amplitude must be > 0"),
    (["earth-orbit", "{dir}/bad.toml"], "node 1: k must be >= 0, got -5"),
    (["earth-orbit", "{dir}/heavy.toml"], "link 1: static load"),
])
def test_errors_are_one_line(boom_file, capsys, argv, message):
    d = boom_file.parent
    (d / "bad.toml").write_text('[boom]\nbase = "fixed"\n[[boom.node]]\nmass = 1.0\nk = -5\n'
                                '[gravity]\ng = 0\n')
    (d / "heavy.toml").write_text('[boom]\nbase = "fixed"\n[[boom.node]]\nmass = 10.0\n'
                                  'terms = [{type = "coulomb", fc = 1.0}]\n[gravity]\ng = 9.81\n')
    argv = [a.format(dir=d, boom=boom_file) for a in argv]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert message in err and err.count("\n") == 1 and "Traceback" not in err


def test_help_texts(capsys):
    for verb in ("modes", "earth-orbit"):
        with pytest.raises(SystemExit) as ex:
            main([verb, "--help"])
        assert ex.value.code == 0
        assert "examples:" in capsys.readouterr().out
