"""Static equilibrium of the boom (structure.statics): closed forms, residuals, stick bands."""

import numpy as np
import pytest
from closeness import STATICS_CLOSED_REL, STATICS_RESIDUAL_REL

from joints.errors import InputError
from joints.laws.surface import Surface
from joints.laws.table import Table
from joints.laws.terms import Coulomb, Cubic, Deadband, Linear
from joints.linearize.reference import static_state
from structure.boom import Boom, Link
from structure.statics import equilibrium, link_loads, reference_state


def _chain(laws, masses, **kw) -> Boom:
    return Boom(tuple(masses), tuple(Link(Surface(tuple(t))) for t in laws), **kw)


def test_linear_chain_matches_closed_form():
    m = np.array([1.5, 0.7, 1.1, 0.4])
    k = np.array([9e3, 7e3, 5e3, 3e3])
    f = np.array([0.0, 2.0, -1.0, 0.5])
    g, off = 9.81, 0.3
    boom = _chain([[Linear(k=kj, c=1.0)] for kj in k], m, g=g, offload=off)
    eq = equilibrium(boom, f)
    # the load through link j is everything outboard of it: P_j = sum_{i>=j} (m_i g (1-off) + F_i)
    P = np.array([np.sum(m[j:] * g * (1 - off) + f[j:]) for j in range(4)])
    np.testing.assert_allclose(eq.load, P, rtol=STATICS_CLOSED_REL)
    np.testing.assert_allclose(link_loads(boom, f), P, rtol=STATICS_CLOSED_REL)
    np.testing.assert_allclose(eq.d, P / k, rtol=STATICS_CLOSED_REL)
    np.testing.assert_allclose(eq.x, np.cumsum(P / k), rtol=STATICS_CLOSED_REL)
    assert eq.base_reaction == pytest.approx(-P[0], rel=STATICS_CLOSED_REL)
    assert all(lk.band == (lk.x0, lk.x0) and not lk.set_valued for lk in eq.links)


def test_orbit_state_of_odd_laws_is_zero():
    boom = _chain([[Linear(k=9e3)], [Linear(k=4e3), Cubic(k3=1e9)]], [1.0, 1.0], g=9.81)
    eq = reference_state(boom, "orbit")
    assert eq.g_eff == 0.0 and np.all(eq.d == 0.0) and np.all(eq.load == 0.0)


def test_cubic_chain_satisfies_link_balance():
    laws = [[Linear(k=2e3), Cubic(k3=4.5e9)], [Cubic(k3=1e10)], [Linear(k=500.0), Cubic(k3=3e8)]]
    boom = _chain(laws, [2.0, 1.0, 3.0], g=9.81)
    eq = equilibrium(boom, [0.0, 5.0, 0.0])
    assert eq.load.tolist() == pytest.approx([6.0 * 9.81 + 5.0, 4.0 * 9.81 + 5.0, 3.0 * 9.81])
    for lk, st in zip(boom.links, eq.links, strict=True):
        assert abs(float(lk.law.force(st.x0, 0.0)) - st.load) <= STATICS_RESIDUAL_REL * st.load
    # a pure cubic has a closed form, d = cbrt(P / k3)
    assert eq.links[1].x0 == pytest.approx(np.cbrt(eq.load[1] / 1e10), rel=STATICS_CLOSED_REL)


@pytest.mark.parametrize("P", [30.0, 2.0, -0.5, -40.0])
def test_friction_stick_band_of_a_boom_link(P):
    k, fc, m = 8e3, 4.0, 1.0
    boom = _chain([[Linear(k=k, c=3.0), Coulomb(fc=fc)]], [m], g=P / m)
    lo, hi = (P - fc) / k, (P + fc) / k
    # "loaded": the load applied slowly from d = 0 slips to the band's near edge
    cases = [("centre", P / k)] + ([("loaded", lo if P > 0 else hi)] if abs(P) > fc else [])
    for rule, want in cases:
        (st,) = equilibrium(boom, rule=rule).links
        assert st.band == pytest.approx((lo, hi), rel=STATICS_CLOSED_REL)
        assert st.set_valued and st.friction == fc and st.rule == rule
        assert st.x0 == pytest.approx(want, rel=STATICS_CLOSED_REL, abs=1e-18)
    # microslip friction creeps at rest: a point state, the ideal band still reported
    boom = _chain([[Linear(k=k), Coulomb(fc=fc, v_slip=0.05)]], [m], g=P / m)
    (st,) = equilibrium(boom).links
    assert not st.set_valued and st.x0 == pytest.approx(P / k, rel=STATICS_CLOSED_REL)


def test_deadband_with_friction_band_at_zero_load_and_under_load():
    gap, kc, fc = 1e-3, 1e5, 2.0
    law = Surface((Deadband(gap=gap, k=kc), Coulomb(fc=fc)))
    s0 = static_state(law, 0.0)
    assert s0.x0 == 0.0
    assert s0.band == pytest.approx((-(gap + fc / kc), gap + fc / kc), rel=1e-12)
    s1 = static_state(law, 50.0, rule="loaded")
    assert s1.x0 == pytest.approx(gap + (50.0 - fc) / kc, rel=1e-12)
    assert s1.band == pytest.approx((gap + 48.0 / kc, gap + 52.0 / kc), rel=1e-12)


def test_table_law_equilibrium():
    xc = np.linspace(-0.01, 0.01, 21)
    vc = np.linspace(-0.1, 0.1, 5)
    xx, vv = np.meshgrid(xc, vc, indexing="ij")
    t = Table.from_cells(xc, vc, 5e3 * xx + 1e8 * xx**3 + 10.0 * vv)
    boom = Boom((2.0, 1.0), (Link(t), Link(t)), g=10.0)
    eq = equilibrium(boom)
    for st, P in zip(eq.links, (30.0, 10.0), strict=True):
        assert st.load == pytest.approx(P, rel=1e-15)
        assert abs(float(t.force(st.x0, 0.0)) - P) <= STATICS_RESIDUAL_REL * P
        assert st.band == (st.x0, st.x0)
    with pytest.raises(InputError, match="link 1: static load 10000 N cannot be carried"):
        equilibrium(boom.replace(g=1e4 / 3.0))  # beyond what the table measured


def test_cannot_carry_and_free_base_rules():
    with pytest.raises(InputError, match="link 1: static load 5 N cannot be carried"):
        equilibrium(_chain([[Coulomb(fc=2.0)]], [5.0 / 9.81], g=9.81))
    free = _chain([[Linear(k=1e3)], [Linear(k=1e3)]], [1.0, 2.0], base="free", base_mass=10.0, g=9.81)
    eq = equilibrium(free)
    # held by the fixture: it carries the whole weight, base included
    assert eq.base_reaction == pytest.approx(-13.0 * 9.81, rel=1e-14)
    assert eq.d == pytest.approx([3.0 * 9.81 / 1e3, 2.0 * 9.81 / 1e3], rel=1e-12)
    with pytest.raises(InputError, match="no static state under a net external force"):
        equilibrium(free.in_orbit(), [1.0, 0.0])
    # a balanced pair of forces stretches link 2 only
    eq = equilibrium(free.in_orbit(), [-1.0, 1.0])
    assert eq.d == pytest.approx([0.0, 1e-3], abs=1e-15)
    with pytest.raises(InputError, match="f_ext must hold 2"):
        equilibrium(free, [1.0])
    with pytest.raises(InputError, match="state must be"):
        reference_state(free, "moon")
