"""Reference states: the 1 g state under a preload, the orbit state, friction bands."""

import json
import math

import numpy as np
import pytest

from joints.errors import InputError
from joints.laws.surface import Surface
from joints.laws.table import Table
from joints.laws.terms import Constant, Coulomb, Cubic, Deadband, Linear
from joints.linearize.reference import earth_state, earth_vs_space, space_state, static_state
from tests.closeness import LIN_SECANT_CLOSED_REL, LIN_STATIC_REL

K, K3, FC = 8291.0, 4.5e9, 5.05
P = 2.0 * 9.80665  # the paper's 2 kg test mass in 1 g [N]
RANGE = ((-4e-3, 4e-3), (-0.5, 0.5))


def test_linear_spring_earth_and_space():
    s = Surface((Linear(k=K, c=3.0),))
    assert space_state(s).x0 == 0.0
    e = earth_state(s, P, offload=0.25)
    assert e.x0 == pytest.approx(0.75 * P / K, rel=LIN_STATIC_REL)
    assert e.load == pytest.approx(0.75 * P) and not e.set_valued and e.band == (e.x0, e.x0)
    assert e.stable and e.message == ""


def test_offset_law_has_its_own_zero_force_state():
    s = Surface((Linear(k=K), Constant(f0=-3.0)))
    assert space_state(s).x0 == pytest.approx(3.0 / K, rel=LIN_STATIC_REL)
    assert earth_state(s, P).x0 == pytest.approx((P + 3.0) / K, rel=LIN_STATIC_REL)


def test_cubic_spring_state_is_the_real_root():
    s = Surface((Linear(k=K), Cubic(k3=K3)), valid=RANGE)
    e = earth_state(s, P)
    roots = np.roots([K3, 0.0, K, -P])
    want = float(roots[np.abs(roots.imag) < 1e-12].real[0])
    assert e.x0 == pytest.approx(want, rel=LIN_STATIC_REL)
    assert float(s.force(e.x0, 0.0)) == pytest.approx(P, rel=LIN_STATIC_REL)


def test_negative_preload_hangs_the_other_way():
    s = Surface((Linear(k=K), Cubic(k3=K3)))
    assert earth_state(s, -P).x0 == pytest.approx(-earth_state(s, P).x0, rel=LIN_STATIC_REL)


def test_coulomb_friction_state_is_a_band():
    s = Surface((Linear(k=K, c=2.0), Coulomb(fc=FC)), valid=RANGE)
    e = earth_state(s, P)
    assert e.set_valued and e.friction == FC
    assert e.band[0] == pytest.approx((P - FC) / K, rel=LIN_STATIC_REL)
    assert e.band[1] == pytest.approx((P + FC) / K, rel=LIN_STATIC_REL)
    assert e.x0 == pytest.approx(P / K, rel=LIN_STATIC_REL) and e.rule == "centre"
    sp = space_state(s)
    assert sp.band == pytest.approx((-FC / K, FC / K), rel=LIN_STATIC_REL) and sp.x0 == 0.0


@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_loaded_rule_stops_at_the_near_end_of_the_band(sign):
    s = Surface((Linear(k=K), Coulomb(fc=FC)))
    e = earth_state(s, sign * P, rule="loaded")
    # loading slowly from rest, the joint slides until the spring holds P - fc
    assert e.x0 == pytest.approx(sign * (P - FC) / K, rel=LIN_STATIC_REL)
    assert e.x0 == (e.band[0] if sign > 0 else e.band[1])


def test_microslip_friction_creeps_to_a_point_and_reports_the_band():
    s = Surface((Linear(k=K), Coulomb(fc=FC, v_slip=0.05)))
    e = earth_state(s, P)
    assert not e.set_valued and e.x0 == pytest.approx(P / K, rel=LIN_STATIC_REL)
    assert e.band == pytest.approx(((P - FC) / K, (P + FC) / K), rel=LIN_STATIC_REL)
    assert "creeps" in e.message


def test_deadband_state_lies_beyond_the_gap():
    gap, kc = 0.5e-3, 5e4
    s = Surface((Deadband(gap=gap, k=kc),))
    assert earth_state(s, P).x0 == pytest.approx(gap + P / kc, rel=LIN_STATIC_REL)
    assert space_state(s).x0 == 0.0


def test_preload_beyond_the_valid_range_names_it():
    s = Surface((Linear(k=K), Cubic(k3=K3)), valid=RANGE)
    fmax = float(s.force(4e-3, 0.0))
    with pytest.raises(InputError, match=r"preload 1000 N cannot be carried .* valid range x in "
                                         r"\[-0.004, 0.004\] m.*at most"):
        earth_state(s, 1000.0)
    assert earth_state(s, 0.99 * fmax).x0 < 4e-3


def test_softening_joint_cannot_be_loaded_past_its_peak():
    s = Surface((Linear(k=K), Cubic(k3=-K3)))
    peak = 2 * K / 3 * math.sqrt(K / (3 * K3))  # max of k x - k3 x^3
    e = earth_state(s, 0.9 * peak)
    assert 0.0 < e.x0 < math.sqrt(K / (3 * K3)) and e.stable
    with pytest.raises(InputError, match="cannot be carried"):
        earth_state(s, 1.1 * peak)


def test_friction_alone_holds_a_small_load_and_not_a_large_one():
    s = Surface((Coulomb(fc=FC),), valid=RANGE)
    e = earth_state(s, 0.5 * FC)
    assert e.set_valued and e.band == RANGE[0] and "friction holds" in e.message
    with pytest.raises(InputError, match=r"with \+-5.05 N of friction"):
        earth_state(s, 2 * FC)


def test_table_state_agrees_with_its_surface_within_the_interpolation_error():
    s = Surface((Linear(k=K), Cubic(k3=K3)))
    xe, ve = np.linspace(-4e-3, 4e-3, 21), np.linspace(-0.5, 0.5, 21)
    xc, vc = (xe[1:] + xe[:-1]) / 2, (ve[1:] + ve[:-1]) / 2
    X, V = np.meshgrid(xc, vc, indexing="ij")
    t = Table.from_cells(xc, vc, s.force(X, V), x_range=(-4e-3, 4e-3), v_range=(-0.5, 0.5))
    a, b = earth_state(s, P), earth_state(t, P)
    # the interpolant errs by <= h^2/8 max|f_xx| = h^2/8 6 k3 |x|; the state by that / k
    h = xc[1] - xc[0]
    assert abs(b.x0 - a.x0) <= h**2 / 8 * 6 * K3 * (a.x0 + h) / K
    assert float(t.force(b.x0, 0.0)) == pytest.approx(P, rel=LIN_STATIC_REL)


def test_earth_vs_space_side_by_side():
    s = Surface((Linear(k=K, c=4.0), Cubic(k3=K3)), valid=RANGE)
    es = earth_vs_space(s, P, amplitude=0.5e-3, frequency=20.0)
    x0 = es.earth.state.x0
    d = es.differences()
    assert d["tangent"]["k"] == pytest.approx(3 * K3 * x0**2, rel=LIN_SECANT_CLOSED_REL)
    assert d["tangent"]["c"] == 0.0
    assert d["secant"]["k"] == pytest.approx(3 * K3 * x0**2, rel=1e-8)
    assert es.space.secant.k == pytest.approx(K + 0.75 * K3 * 0.5e-3**2, rel=LIN_SECANT_CLOSED_REL)
    out = json.loads(json.dumps(es.to_dict(), allow_nan=False))
    assert set(out) >= {"earth", "space", "difference"}
    for side in ("earth", "space"):
        assert set(out[side]) >= {"x0", "tangent", "secant"}
        assert set(out[side]["secant"]) >= {"k", "c", "energy_per_cycle", "loss_factor"}
    assert earth_vs_space(s, P).earth.secant is None


def test_earth_vs_space_friction_tangent_is_flagged_secant_is_not():
    s = Surface((Linear(k=K), Coulomb(fc=FC)), valid=RANGE)
    es = earth_vs_space(s, P, amplitude=0.3e-3, frequency=20.0)
    assert not es.earth.tangent.differentiable and math.isnan(es.earth.tangent.c)
    assert es.earth.secant.c == pytest.approx(4 * FC / (math.pi * 0.3e-3 * 2 * math.pi * 20.0),
                                              rel=LIN_SECANT_CLOSED_REL)
    assert es.differences()["tangent"]["c"] is None


@pytest.mark.parametrize("kw,match", [
    ({"offload": 1.5}, "offload must be within 0..1"),
    ({"offload": -0.1}, "offload must be within 0..1"),
    ({"preload": float("nan")}, "preload must be finite"),
])
def test_bad_earth_arguments(kw, match):
    args = {"preload": P, "offload": 0.0} | kw
    with pytest.raises(InputError, match=match):
        earth_state(Surface((Linear(k=K),)), **args)


def test_bad_rule_and_missing_frequency():
    s = Surface((Linear(k=K),))
    with pytest.raises(InputError, match="rule must be one of"):
        static_state(s, 1.0, rule="middle")
    with pytest.raises(InputError, match="needs a frequency"):
        earth_vs_space(s, P, amplitude=1e-3)


def test_full_offload_is_the_space_state():
    s = Surface((Linear(k=K), Cubic(k3=K3)))
    assert earth_state(s, P, offload=1.0).x0 == space_state(s).x0


def test_loaded_rule_stays_at_rest_while_friction_holds_the_load():
    """Loaded slowly from rest, a friction joint does not move until the load exceeds fc."""
    from joints.laws.surface import Surface
    from joints.laws.terms import Coulomb, Linear
    from joints.linearize.reference import static_state

    s = Surface((Linear(k=8000.0), Coulomb(fc=4.0)))
    assert static_state(s, 2.0, rule="loaded").x0 == 0.0          # |P| < fc: held at rest
    assert static_state(s, 20.0, rule="loaded").x0 == pytest.approx((20.0 - 4.0) / 8000.0)
    assert static_state(s, 20.0).x0 == pytest.approx(20.0 / 8000.0)  # centre rule
