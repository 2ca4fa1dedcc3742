"""Energy balance of simulated responses: work in = kinetic + stored + dissipated (+ tables)."""

from __future__ import annotations

import numpy as np
import pytest
from closeness import (
    ENERGY_POTENTIAL_REL,
    ENERGY_SMOOTH_REL,
    ENERGY_STICK_COEF,
    ENERGY_SWITCH_PER_STEP,
)
from sim_booms import linear_chain, nonsmooth_boom, smooth_boom

from joints.laws.surface import Surface
from joints.laws.terms import Coulomb, Linear
from structure.boom import Boom, Link
from structure.simulate import energy
from structure.simulate.integrate import simulate
from structure.simulate.loads import Sine


def _link_states(r):
    x = np.column_stack([r.base_x if r.base_x is not None else np.zeros(r.t.size), r.x])
    return np.diff(x, axis=1)


@pytest.mark.parametrize("method", ["compiled", "reference"])
@pytest.mark.parametrize("base", ["fixed", "free"])
def test_balance_closes_on_smooth_laws_at_the_default_step(method, base):
    boom = smooth_boom(base=base)
    t_end = 0.5 if method == "compiled" else 0.06
    r = simulate(boom, Sine(node=4, amp=30.0, freq=20.0), t_end, method=method)
    assert r.success
    e = r.energy
    assert np.max(np.abs(e.work_in)) > 0
    assert np.max(np.abs(e.residual)) <= ENERGY_SMOOTH_REL * np.max(np.abs(e.work_in))
    # every part takes a real share (the test does not close on zeros)
    for part in (e.kinetic, e.stored.sum(1), e.dissipated.sum(1), e.unsplit.sum(1)):
        assert np.max(np.abs(part)) > 1e-3 * np.max(np.abs(e.work_in))


def test_gravity_work_is_weight_times_drop():
    """From x = 0 in 1 g: W_grav = g sum m (x - x0), the potential of a uniform field."""
    boom = smooth_boom(g=9.81)
    r = simulate(boom, None, 0.3, state="earth", x0=np.zeros(4), dt=2e-4, output_interval=1e-3)
    e = r.energy
    want = 9.81 * (r.x @ np.array(boom.masses))
    np.testing.assert_allclose(e.work_gravity, want, rtol=0,
                               atol=ENERGY_SMOOTH_REL * np.max(np.abs(want)))
    assert np.max(np.abs(e.residual)) <= ENERGY_SMOOTH_REL * np.max(np.abs(e.work_in))
    np.testing.assert_array_equal(e.work_external, 0.0)


def test_stored_work_is_the_potential_change_of_the_conservative_terms():
    boom = smooth_boom()
    r = simulate(boom, Sine(node=2, amp=40.0, freq=12.0), 0.5, dt=2e-4, output_interval=1e-3)
    d = _link_states(r)
    e = r.energy
    for j, link in enumerate(boom.links):
        if not isinstance(link.law, Surface):
            assert not e.split_known[j]
            np.testing.assert_array_equal(e.stored[:, j], 0.0)
            continue
        assert e.split_known[j]
        du = energy.potential(link.law, d[:, j]) - energy.potential(link.law, d[0, j])
        np.testing.assert_allclose(e.stored[:, j], du, rtol=0,
                                   atol=ENERGY_POTENTIAL_REL * e.scale())


@pytest.mark.parametrize("base", ["fixed", "free"])
def test_link_displacements_are_the_differences_of_the_padded_positions(base):
    """The response forms the link states without a padded copy: the same numbers bit for
    bit as differencing the positions with the base (0 for a fixed one) in front."""
    from structure.simulate.integrate import _link_displacements

    rng = np.random.default_rng(3)
    nd, bf = (5, 0) if base == "fixed" else (6, 1)
    s = rng.standard_normal((40, 2 * nd + 3))
    s[::7, 0] = -0.0   # a signed zero at the base's link stays as the core forms it
    x = s[:, :nd] if bf else np.column_stack([np.zeros(s.shape[0]), s[:, :nd]])
    want = np.diff(x, axis=1)
    got = _link_displacements(s, nd, bf)
    assert got.shape == (40, 5)
    np.testing.assert_array_equal(got, want)
    assert np.array_equal(np.signbit(got), np.signbit(want))


@pytest.mark.parametrize("make", [smooth_boom, nonsmooth_boom])
def test_dissipated_work_never_decreases(make):
    """c w^2, fc |w|, c2 |w|^3 >= 0 at every RK4 stage, summed with positive weights."""
    r = simulate(make(), Sine(node=3, amp=30.0, freq=15.0), 0.4, dt=2e-4, output_interval=2e-4)
    d = r.energy.dissipated
    assert np.all(np.diff(d, axis=0) >= 0)
    assert np.all(d[-1, r.energy.split_known] > 0)


def test_undamped_free_vibration_keeps_its_energy():
    boom = Boom((1.0, 2.0), (Link(Surface((Linear(k=1e4),))), Link(Surface((Linear(k=3e4),)))))
    r = simulate(boom, None, 1.0, x0=[0.01, -0.005], dt=2e-4, output_interval=1e-3)
    e = r.energy
    np.testing.assert_array_equal(e.dissipated, 0.0)
    d0 = _link_states(r)[0]
    u0 = sum(float(energy.potential(lk.law, d)) for lk, d in zip(boom.links, d0, strict=True))
    total = u0 + e.kinetic + e.stored.sum(1)   # stored counts from the initial state
    assert u0 > 0 and e.kinetic[0] == 0
    assert np.max(np.abs(total - u0)) <= ENERGY_SMOOTH_REL * u0
    assert np.max(np.abs(e.residual)) <= ENERGY_SMOOTH_REL * u0


def _stick_bound(boom, h, t):
    """0.4 h t sum_j fc_j^2 / mu_j over the Coulomb steps (v_slip = 0) of the links."""
    masses = [boom.base_mass if boom.base == "free" else np.inf] + list(boom.masses)
    total = 0.0
    for j, link in enumerate(boom.links, start=1):
        inv_mu = 1.0 / masses[j] + 1.0 / masses[j - 1]
        for term in getattr(link.law, "terms", ()):
            if term.type == "coulomb" and term.v_slip == 0.0:
                total += term.fc**2 * inv_mu
    return ENERGY_STICK_COEF * h * t * total


def test_sticking_friction_books_a_spurious_dissipation_first_order_in_the_step():
    boom = Boom((2.0,), (Link(Surface((Linear(k=1e4, c=1.0), Coulomb(fc=8.0)))),), g=9.81)
    res = []
    for h in (1e-4, 5e-5, 2.5e-5):
        # a small drive at the 1 g state: the joint stays stuck, chattering at step scale
        r = simulate(boom, Sine(1, 4.0, 5.0), 0.5, state="earth", dt=h, output_interval=1e-3)
        residual = np.abs(r.energy.residual)
        assert np.max(residual) <= _stick_bound(boom, h, r.t[-1])
        res.append(residual[-1])
    np.testing.assert_allclose(np.array(res[:-1]) / np.array(res[1:]), 2.0, rtol=0.05)


@pytest.mark.parametrize("amp", [5.0, 40.0])
def test_balance_on_non_smooth_laws_within_the_stated_bound(amp):
    boom = nonsmooth_boom()
    x0 = [0.004, 0.006, 0.003, 0.008]
    for h in (4e-4, 2e-4, 1e-4, 5e-5):
        r = simulate(boom, Sine(node=4, amp=amp, freq=15.0), 0.5, x0=x0, dt=h,
                     output_interval=2e-3)
        assert r.success
        e = r.energy
        bound = _stick_bound(boom, h, r.t[-1]) + ENERGY_SWITCH_PER_STEP * h * e.scale()
        assert np.max(np.abs(e.residual)) <= bound


def test_energy_terms_start_at_zero_and_summary_is_json_ready():
    import json

    r = simulate(linear_chain(2), Sine(node=2, amp=5.0, freq=10.0), 0.05, dt=1e-4,
                 output_interval=1e-3)
    e = r.energy
    for part in (e.work_external, e.work_gravity, e.stored, e.dissipated, e.unsplit):
        np.testing.assert_array_equal(part[0], 0.0)
    s = r.summary()
    json.dumps(s, allow_nan=False)
    assert s["energy"]["closure"] == e.closure()
    assert s["energy"]["work_external"] == pytest.approx(
        s["energy"]["kinetic_change"] + s["energy"]["stored"] + s["energy"]["dissipated"]
        + s["energy"]["unsplit"], rel=ENERGY_SMOOTH_REL)


def test_split_classifies_the_terms():
    from joints.laws.terms import Constant, Coulomb, Cubic, Deadband, QuadraticDamping

    law = Surface((Linear(k=1.0, c=2.0), Cubic(k3=3.0), Coulomb(fc=4.0),
                   Deadband(gap=0.1, k=5.0, c=6.0), QuadraticDamping(c2=7.0), Constant(f0=8.0)))
    cons, diss = energy.split(law)
    x, v = np.linspace(-1, 1, 7), np.linspace(2, -2, 7)
    np.testing.assert_allclose(cons.force(x, v) + diss.force(x, v), law.force(x, v), rtol=1e-15)
    np.testing.assert_array_equal(cons.dfdv(x, v), 0.0)    # no velocity in the stored part
    np.testing.assert_array_equal(diss.dfdx(x, v)[np.abs(x) != 0.1], 0.0)
    # the potential's slope is the conservative force
    h = 1e-6
    slope = (energy.potential(law, x + h) - energy.potential(law, x - h)) / (2 * h)
    np.testing.assert_allclose(slope, cons.force(x, 0.0), rtol=1e-6, atol=1e-6)
    assert energy.split(nonsmooth_boom().links[2].law) is None
