"""Joint laws: term forces and slopes, surfaces, tables, and the joint file round trip."""

import json

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from joints.errors import InputError, OutOfRangeError
from joints.io.jointfile import Joint, TestMass, load_joint, save_joint
from joints.laws.surface import Surface
from joints.laws.table import Table
from joints.laws.terms import (
    TERM_TYPES,
    Constant,
    Coulomb,
    Cubic,
    Deadband,
    Linear,
    QuadraticDamping,
    term_from_dict,
)

ALL = Surface((Linear(k=8000.0, c=5.0), Cubic(k3=4.5e8), Coulomb(fc=4.0, v_slip=0.05),
               Deadband(gap=0.002, k=5e4, c=20.0), QuadraticDamping(c2=3.0), Constant(f0=1.5)))

# central differences of smooth pieces: error ~ h^2 f''' ~ 1e-6 relative at h = 1e-6 scale
FD_REL = 1e-5


def test_each_term_force_matches_its_basis():
    x = np.linspace(-0.01, 0.01, 41)
    v = np.linspace(-0.3, 0.3, 41)
    for t in ALL.terms:
        lin = np.array([getattr(t, p) for p in t.LINEAR])
        np.testing.assert_allclose(t.basis(x, v) @ lin, t.force(x, v), rtol=1e-14, atol=1e-12)


def test_slopes_match_finite_differences_away_from_kinks():
    rng = np.random.default_rng(0)
    x = rng.uniform(-0.01, 0.01, 200)
    v = rng.uniform(-0.3, 0.3, 200)
    hx, hv = 1e-8, 1e-7
    # keep points away from kinks (|x| = gap, |v| = v_slip) by more than the FD step
    ok = (np.abs(np.abs(x) - 0.002) > 10 * hx) & (np.abs(np.abs(v) - 0.05) > 10 * hv)
    x, v = x[ok], v[ok]
    fdx = (ALL.force(x + hx, v) - ALL.force(x - hx, v)) / (2 * hx)
    fdv = (ALL.force(x, v + hv) - ALL.force(x, v - hv)) / (2 * hv)
    np.testing.assert_allclose(ALL.dfdx(x, v), fdx, rtol=FD_REL, atol=1e-6 * 5e4)
    np.testing.assert_allclose(ALL.dfdv(x, v), fdv, rtol=FD_REL, atol=1e-6 * 100)


def test_known_values():
    assert float(Deadband(gap=0.001, k=1000.0).force(0.003, 0.0)) == pytest.approx(2.0)
    assert float(Deadband(gap=0.001, k=1000.0).force(-0.003, 0.0)) == pytest.approx(-2.0)
    assert float(Deadband(gap=0.001, k=1000.0, c=10.0).force(0.0005, 1.0)) == 0.0
    assert float(Coulomb(fc=3.0).force(0.0, -1e-9)) == -3.0
    assert float(Coulomb(fc=3.0, v_slip=0.1).force(0.0, 0.05)) == pytest.approx(1.5)
    assert float(QuadraticDamping(c2=2.0).force(0.0, -3.0)) == pytest.approx(-18.0)


def test_kinks_flag_non_differentiable_states():
    assert bool(Coulomb(fc=1.0).kinks(0.0, 0.0))
    assert not bool(Coulomb(fc=1.0).kinks(0.0, 0.1))
    assert bool(Coulomb(fc=1.0, v_slip=0.05).kinks(0.0, 0.05))
    assert bool(Deadband(gap=0.002, k=1.0).kinks(-0.002, 0.3))
    assert not bool(Linear(k=1.0).kinks(0.0, 0.0))


@pytest.mark.parametrize("bad", [
    {"type": "nope"},
    {"type": "linear", "k": "stiff"},
    {"type": "linear", "k": float("nan")},
    {"type": "coulomb", "fc": -1.0},
    {"type": "deadband", "gap": -0.1, "k": 1.0},
    {"type": "cubic", "k3": 1.0, "k5": 2.0},
    {"type": "linear", "k": 1.0, "std": {"q": 1.0}},
])
def test_bad_terms_are_named(bad):
    with pytest.raises(InputError, match="terms\\[0\\]"):
        term_from_dict(bad, "j.json: surface.terms[0]")


@settings(max_examples=50, deadline=None)
@given(st.floats(-0.05, 0.05), st.floats(-1.0, 1.0))
def test_odd_terms_are_odd(x, v):
    odd = Surface(tuple(t for t in ALL.terms if t.ODD))
    assert odd.is_odd and not ALL.is_odd
    assert float(odd.force(-x, -v)) == pytest.approx(-float(odd.force(x, v)), abs=1e-9)


def test_surface_addition_and_lookup():
    s = Surface((Linear(k=1.0),)) + Cubic(k3=2.0) + Surface((Coulomb(fc=1.0),))
    assert s.types() == ["linear", "cubic", "coulomb"]
    assert s.find("cubic") == [1]


def _table() -> Table:
    xc = np.linspace(-0.01, 0.01, 21)
    vc = np.linspace(-0.5, 0.5, 11)
    X, V = np.meshgrid(xc, vc, indexing="ij")
    mean = 8000 * X + 5 * V
    valid = np.ones(mean.shape, bool)
    valid[0, 0] = valid[3, 4] = False
    mean[~valid] = np.nan
    return Table.from_cells(xc, vc, mean, count=np.where(valid, 10, 0), std=np.full(mean.shape, 0.1),
                            valid=valid, fill="linear")


def test_table_reproduces_a_plane_exactly_including_filled_cells():
    t = _table()
    rng = np.random.default_rng(1)
    x = rng.uniform(-0.0105, 0.0105, 500)
    v = rng.uniform(-0.52, 0.52, 500)
    # bilinear interpolation of a plane is exact; the linear fill of an interior hole is exact
    # too; cell [0, 0] is a corner (outside the hull of the valid cells) and filled by nearest
    far = (x > -0.0085) | (v > -0.35)
    np.testing.assert_allclose(t.force(x, v)[far], (8000 * x + 5 * v)[far], atol=1e-9)
    np.testing.assert_allclose(t.dfdx(0.001, 0.01), 8000.0, rtol=1e-9)
    np.testing.assert_allclose(t.dfdv(0.001, 0.01), 5.0, rtol=1e-9)


def test_table_extrapolation_policies():
    t = _table()
    assert float(t.force(0.1, 0.0)) == pytest.approx(8000 * t.x_range[1])  # clamp
    lin = t.replace(extrapolation="linear")
    assert float(lin.force(0.1, 0.0)) == pytest.approx(800.0)
    with pytest.raises(OutOfRangeError, match="outside the measured range"):
        t.replace(extrapolation="error").force(0.1, 0.0)


def test_joint_file_round_trip_is_exact(tmp_path):
    j = Joint(surface=Surface((Linear(k=8291.123456789012, c=5.95, std={"k": 3.1, "c": 0.02}),
                               Coulomb(fc=4.62, v_slip=0.05)), valid=((-0.01, 0.01), (-0.5, 0.5))),
              table=_table(), test_mass=TestMass(2.000123, 0.0004), meta={"source": "rig"})
    p = tmp_path / "j.json"
    save_joint(j, p)
    back = load_joint(p)
    assert back.surface == j.surface
    assert back.surface.terms[0].std == {"k": 3.1, "c": 0.02}
    assert back.test_mass == j.test_mass
    for name in ("x", "v", "force_grid", "count", "valid"):
        np.testing.assert_array_equal(getattr(back.table, name), getattr(j.table, name))
    np.testing.assert_array_equal(back.table.std, j.table.std)
    # and the file is plain JSON of the design's format
    d = json.loads(p.read_text())
    assert d["format"] == "forcestate/joint" and d["version"] == 1
    assert d["surface"]["terms"][1] == {"type": "coulomb", "fc": 4.62, "v_slip": 0.05}
    save_joint(back, tmp_path / "again.json")
    assert (tmp_path / "again.json").read_text() == p.read_text()


@pytest.mark.parametrize("text, match", [
    ("", "not valid JSON"),
    ("[]", "JSON object"),
    ('{"format": "other", "version": 1}', "format"),
    ('{"format": "forcestate/joint", "version": 1}', "surface"),
    ('{"format": "forcestate/joint", "version": 1, "surface": {"terms": [{"type": "x"}]}}',
     "unknown term type"),
])
def test_bad_joint_files_name_the_file(tmp_path, text, match):
    p = tmp_path / "bad.json"
    p.write_text(text)
    with pytest.raises(InputError, match=match) as info:
        load_joint(p)
    assert "bad.json" in str(info.value)


def test_missing_joint_file():
    with pytest.raises(InputError, match="does not exist"):
        load_joint("/nonexistent/j.json")


def test_every_term_type_is_registered():
    assert set(TERM_TYPES) >= {"linear", "cubic", "coulomb", "deadband", "quadratic_damping",
                               "constant"}
