"""Time integration against exact answers: matrix exponential, Coulomb decay, convergence."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg
from closeness import (
    COULOMB_LOSS_REL,
    NONSMOOTH_ERR_AT_H,
    NONSMOOTH_ORDER_MIN,
    SIM_EXPM_OVER,
    SIM_EXPM_RTOL,
)
from sim_booms import linear_chain, nonsmooth_boom, smooth_boom

from joints.errors import InputError
from joints.laws.surface import Surface
from joints.laws.terms import Coulomb, Cubic, Linear
from structure.boom import Boom, Link
from structure.simulate.integrate import simulate, suggest_dt
from structure.simulate.loads import Impulse, Sampled, Sine


def _matrices(boom: Boom):
    """M, K, C of a linear chain (every law a single linear term)."""
    bf = int(boom.base == "free")
    nd = boom.n_nodes + bf
    masses = ([boom.base_mass] if bf else []) + list(boom.masses)
    K, C = np.zeros((nd, nd)), np.zeros((nd, nd))
    for j, link in enumerate(boom.links, start=1):
        (term,) = link.law.terms
        outer = bf + j - 1
        inner = outer - 1 if (j > 1 or bf) else None
        for mat, val in ((K, term.k), (C, term.c)):
            mat[outer, outer] += val
            if inner is not None:
                mat[inner, inner] += val
                mat[inner, outer] -= val
                mat[outer, inner] -= val
    return np.diag(masses), K, C


def _exact(boom: Boom, knots, values, nodes, y0):
    """State at the knots for a force linear between them: expm of the augmented system
    d/dt [y, u, s] = [[A, B, 0], [0, 0, I], [0, 0, 0]] [y, u, s]."""
    M, K, C = _matrices(boom)
    nd = M.shape[0]
    bf = int(boom.base == "free")
    Minv = np.linalg.inv(M)
    A = np.block([[np.zeros((nd, nd)), np.eye(nd)], [-Minv @ K, -Minv @ C]])
    B = np.zeros((2 * nd, len(nodes)))
    for c, n in enumerate(nodes):
        B[nd + bf + n - 1, c] = Minv[bf + n - 1, bf + n - 1]
    nu, ns = len(nodes), 2 * nd
    out = [np.asarray(y0, float)]
    for k in range(len(knots) - 1):
        h = knots[k + 1] - knots[k]
        aug = np.zeros((ns + 2 * nu, ns + 2 * nu))
        aug[:ns, :ns] = A
        aug[:ns, ns:ns + nu] = B
        aug[ns:ns + nu, ns + nu:] = np.eye(nu)
        z = np.concatenate([out[-1], values[k], (values[k + 1] - values[k]) / h])
        out.append((scipy.linalg.expm(aug * h) @ z)[:ns])
    return np.array(out)


@pytest.mark.parametrize("base", ["fixed", "free"])
def test_linear_boom_matches_the_matrix_exponential_within_rtol(base, rng):
    boom = linear_chain(3, base=base)
    knots = np.arange(0.0, 0.2 + 1e-12, 0.005)
    values = rng.normal(0.0, 20.0, (knots.size, 2))
    load = Sampled(knots, values, (2, 3))
    nd = boom.n_nodes + (base == "free")
    x0 = np.linspace(1e-3, -1e-3, nd)
    r = simulate(boom, load, 0.2, x0=x0, output_interval=0.005, rtol=SIM_EXPM_RTOL)
    assert r.success, r.message
    exact = _exact(boom, knots, values, (2, 3), np.concatenate([x0, np.zeros(nd)]))
    bf = int(base == "free")
    x_ex, v_ex = exact[:, bf:nd], exact[:, nd + bf:]
    err = max(np.max(np.abs(r.x - x_ex)) / np.max(np.abs(x_ex)),
              np.max(np.abs(r.v - v_ex)) / np.max(np.abs(v_ex)))
    assert r.error_estimate is not None and r.error_estimate <= SIM_EXPM_RTOL
    assert err <= SIM_EXPM_OVER * SIM_EXPM_RTOL
    # and the step was actually refined to get there (not met by luck at the first step)
    assert r.dt < suggest_dt(boom, x0=x0, load=load)
    if base == "free":
        np.testing.assert_allclose(r.base_x, exact[:, 0], atol=SIM_EXPM_OVER * SIM_EXPM_RTOL
                                   * np.max(np.abs(x_ex)))


def test_rk4_global_error_is_fourth_order_on_a_linear_boom():
    boom = linear_chain(3)
    x0 = [1e-3, 0.0, -1e-3]
    exact = _exact(boom, np.arange(0, 0.1 + 1e-12, 0.01), np.zeros((11, 1)), (1,),
                   np.concatenate([x0, np.zeros(3)]))
    errs = []
    for h in (1e-3, 5e-4, 2.5e-4):
        r = simulate(boom, None, 0.1, x0=x0, dt=h, output_interval=0.01)
        errs.append(np.max(np.abs(r.x - exact[:, :3])))
    order = np.log2(np.array(errs[:-1]) / np.array(errs[1:]))
    np.testing.assert_allclose(order, 4.0, atol=0.1)


def _peaks(t, x, v):
    """|x| at the velocity reversals, by a parabola through three samples."""
    out = []
    for i in np.flatnonzero(np.sign(v[1:-1]) != np.sign(v[2:])) + 1:
        y0, y1, y2 = x[i - 1], x[i], x[i + 1]
        den = y0 - 2 * y1 + y2
        out.append(abs(y1 - 0.25 * (y0 - y2) ** 2 / den if den != 0 else y1))
    return np.array(out)


def test_coulomb_free_decay_loses_4_fc_over_k_per_cycle():
    m, k, fc = 1.0, 1.0e4, 10.0
    boom = Boom((m,), (Link(Surface((Linear(k=k), Coulomb(fc=fc)))),))
    period = 2 * np.pi / np.sqrt(k / m)
    a0 = 0.0205
    r = simulate(boom, None, 6 * period, x0=[a0], dt=period / 2000, output_interval=period / 2000)
    assert r.success
    x, v = r.x[:, 0], r.v[:, 0]
    # the motion stops once |x| < fc / k: keep the reversals of the sliding phase only
    peaks = _peaks(r.t, x, v)
    peaks = peaks[peaks > fc / k]
    assert peaks.size >= 8
    expected = a0 - 2 * fc / k * np.arange(1, peaks.size + 1)
    np.testing.assert_allclose(peaks, expected, atol=COULOMB_LOSS_REL * 2 * fc / k)
    per_cycle = -np.diff(peaks[::2])
    np.testing.assert_allclose(per_cycle, 4 * fc / k, rtol=COULOMB_LOSS_REL)
    # after ten half cycles |x| = 0.5 mm < fc / k: it sticks, the velocity chattering only at
    # step scale
    late = r.t > 5.2 * period
    assert np.all(np.abs(x[late]) < fc / k)
    assert np.max(np.abs(v[late])) < 1e-3 * np.sqrt(k / m) * a0


def _rel_err(r, ref):
    return max(np.max(np.abs(r.x - ref.x)) / np.max(np.abs(ref.x)),
               np.max(np.abs(r.v - ref.v)) / np.max(np.abs(ref.v)))


def test_convergence_study_on_non_smooth_laws():
    """Coulomb steps, deadband contacts and a table: the fixed-step scheme converges, first order."""
    boom = nonsmooth_boom()
    x0 = [0.004, 0.006, 0.003, 0.008]
    oi = 1e-3
    ref = simulate(boom, None, 0.5, x0=x0, dt=oi / 1024, output_interval=oi)
    steps = [oi / 2**k for k in range(1, 7)]
    errs = [_rel_err(simulate(boom, None, 0.5, x0=x0, dt=h, output_interval=oi), ref)
            for h in steps]
    order = np.polyfit(np.log(steps), np.log(errs), 1)[0]
    assert order >= NONSMOOTH_ORDER_MIN
    assert errs[2] <= NONSMOOTH_ERR_AT_H  # h = 1.25e-4 s
    # the contacts and the friction really switched during the run (the study is not vacuous)
    d = np.diff(np.column_stack([np.zeros(len(ref.t)), ref.x]), axis=1)
    assert np.any(np.abs(d[:, 1]) > 1e-3) and np.any(np.abs(d[:, 1]) < 1e-3)
    w1 = ref.v[:, 0]
    assert np.any(w1 > 0) and np.any(w1 < 0)


def test_earth_state_starts_at_the_1g_equilibrium_and_stays():
    boom = Boom((2.0, 1.0, 0.5), tuple(Link(Surface((Linear(k=2e4, c=3.0), Cubic(k3=5e8))))
                                      for _ in range(3)), g=9.81)
    from structure.statics import equilibrium

    eq = equilibrium(boom)
    r = simulate(boom, None, 0.2, state="earth", dt=1e-4, output_interval=1e-2)
    assert r.success and r.state == "earth"
    np.testing.assert_allclose(r.x[0], eq.x, rtol=0, atol=0)
    np.testing.assert_allclose(r.x, np.tile(eq.x, (r.t.size, 1)), rtol=1e-9)
    # the same boom in orbit from rest does not move either; from the 1 g state it springs back
    orbit = simulate(boom, None, 0.2, dt=1e-4, output_interval=1e-2)
    np.testing.assert_array_equal(orbit.x, 0.0)
    released = simulate(boom, None, 0.2, x0=eq.x, dt=1e-4, output_interval=1e-2)
    assert np.min(released.x[:, -1]) < 0.5 * eq.x[-1]


def test_earth_state_with_a_free_base_is_held_by_the_fixture():
    boom = linear_chain(3, base="free", g=9.81)
    r = simulate(boom, None, 0.1, state="earth", dt=1e-4, output_interval=1e-2)
    assert r.success and "fixture" in r.message
    # the fixture carries the weight: nothing accelerates, the preload stays
    np.testing.assert_allclose(r.x, np.tile(r.x[0], (r.t.size, 1)), rtol=1e-9)
    np.testing.assert_allclose(r.base_x, 0.0, atol=1e-12)
    assert np.all(r.x[0] > 0)


def test_output_grid_and_step_adjustment():
    boom = linear_chain(2)
    r = simulate(boom, Sine(1, 1.0, 5.0), 0.0105, dt=3e-4, output_interval=1e-3)
    assert r.dt == pytest.approx(2.5e-4)
    np.testing.assert_allclose(r.t, np.arange(11) * 1e-3, rtol=1e-14)
    assert "stops at t = 0.01 s" in r.message
    assert r.n_steps == 40
    with pytest.raises(InputError, match="shorter than the output interval"):
        simulate(boom, None, 1e-4, output_interval=1e-3)


def test_load_is_sampled_at_the_step_ends_and_interpolated_linearly():
    """A force held constant over the steps gives the same answer as a sampled constant."""
    boom = linear_chain(2)
    a = simulate(boom, Sampled([0.0, 1.0], [[5.0], [5.0]], (2,)), 0.05, dt=1e-4,
                 output_interval=1e-3)
    b = simulate(boom, Sine(2, 5.0, 1e-9, phase=np.pi / 2), 0.05, dt=1e-4, output_interval=1e-3)
    np.testing.assert_allclose(a.x, b.x, rtol=1e-12, atol=1e-18)


def test_suggested_step_follows_the_stiffest_link():
    soft = linear_chain(3)
    hard = Boom(soft.masses, soft.links[:2] + (Link(Surface((Linear(k=4e6),)), kind="linear"),))
    assert suggest_dt(hard) < suggest_dt(soft)
    # a pulse shorter than that asks for a still smaller step
    assert suggest_dt(soft, load=Impulse(1, 1.0, 0.0, 1e-5)) == pytest.approx(2.5e-7)
    with pytest.raises(InputError, match="give dt"):
        suggest_dt(Boom((1.0,), (Link(Surface((Coulomb(fc=1.0),))),)))


def test_table_out_of_range_gives_success_false_naming_the_link():
    boom = nonsmooth_boom(table_extrapolation="error")
    load = Sampled([0.0, 1.0], [[5e3], [5e3]], (3,))
    for method in ("compiled", "reference"):
        r = simulate(boom, load, 0.02, dt=1e-4, output_interval=1e-3, method=method)
        assert not r.success
        assert r.message.startswith("link 3: its state left the table's measured range")
        assert r.status == "out_of_range"
        assert 0 < r.t.size < 21 and np.all(np.isfinite(r.x))


def test_divergence_is_reported_not_returned_as_nan():
    boom = smooth_boom()
    for method in ("compiled", "reference"):
        r = simulate(boom, None, 0.05, x0=[0.01, 0, 0, 0], dt=2e-2, output_interval=2e-2,
                     method=method)
        if r.success:  # a 2.5-step run may not blow up yet; make it longer
            r = simulate(boom, None, 2.0, x0=[0.01, 0, 0, 0], dt=2e-2, output_interval=2e-2,
                         method=method)
        assert not r.success and "non-finite" in r.message and "smaller dt" in r.message
        assert r.status == "nonfinite"
        assert np.all(np.isfinite(r.x))


def test_compiled_falls_back_to_the_reference_without_a_compiler(monkeypatch, tmp_path):
    monkeypatch.setenv("CC", str(tmp_path / "no-such-cc"))
    monkeypatch.setenv("FORCESTATE_CACHE", str(tmp_path))
    boom = linear_chain(2)
    r = simulate(boom, None, 0.01, x0=[1e-3, 0.0], dt=1e-4, output_interval=1e-3)
    assert r.success and r.method == "reference"
    assert "compiled path unavailable" in r.message


@pytest.mark.parametrize("kwargs, match", [
    ({"state": "moon"}, "state must be"),
    ({"method": "fast"}, "method must be"),
    ({"x0": [1.0]}, "x0: expected 2 values"),
    ({"dt": -1.0}, "dt must be a finite time"),
    ({"rtol": 0.0}, "rtol must be"),
    ({"state": "earth"}, "needs gravity"),
])
def test_bad_arguments_name_themselves(kwargs, match):
    with pytest.raises(InputError, match=match):
        simulate(linear_chain(2), None, 0.01, **{"dt": 1e-4, **kwargs})


def test_bad_loads_are_refused():
    boom = linear_chain(2)
    with pytest.raises(InputError, match="node 5 does not exist"):
        simulate(boom, Sine(5, 1.0, 1.0), 0.01, dt=1e-4)
    with pytest.raises(InputError, match="node 0 .* free base"):
        simulate(boom, Sine(0, 1.0, 1.0), 0.01, dt=1e-4)
    with pytest.raises(InputError, match=r"cover t in \[0, 0.005\]"):
        simulate(boom, Sampled([0.0, 0.005], [[1.0], [1.0]], (1,)), 0.01, dt=1e-4)
    with pytest.raises(InputError, match="t_end must be"):
        simulate(boom, None, float("nan"), dt=1e-4)
