"""Harmonic balance of the boom: Duffing closed form, time integration, jumps, stability, Jacobian."""


import numpy as np
import pytest
from closeness import HB_DUFFING_CLOSED_REL, HB_ROUNDING_REL, HB_TIME_REL

from joints.errors import InputError
from joints.laws.surface import Surface
from joints.laws.terms import Coulomb, Cubic, Linear
from structure.boom import Boom, Link
from structure.harmonic import continuation as cont
from structure.harmonic import solve, stability, validate
from structure.harmonic.aft import basis

M, K, C, K3, F = 1.0, 1.0e4, 4.0, 5.0e8, 2.0


def duffing() -> Boom:
    return Boom((M,), (Link(Surface((Linear(k=K, c=C), Cubic(k3=K3)))),))


@pytest.fixture(scope="module")
def curve1():
    return cont.frequency_response(solve.problem(duffing(), "orbit", 1, 1), F, 10.0, 30.0)


@pytest.fixture(scope="module")
def curve7():
    return cont.frequency_response(solve.problem(duffing(), "orbit", 1, 7), F, 10.0, 30.0)


def test_basis_round_trip_and_derivative():
    b = basis(3, 32)
    q = np.array([0.3, 1.0, -0.5, 0.0, 0.2, 0.1, 0.0])
    assert np.allclose(b.P @ (b.E @ q), q, atol=1e-14)
    x = b.E @ q
    dx = -np.sin(b.tau) - 0.5 * np.cos(b.tau) + 0.4 * np.cos(2 * b.tau) - 0.3 * np.sin(3 * b.tau)
    assert np.allclose(b.E @ (b.D @ q), dx, atol=1e-13)
    assert x.shape == (32,)


def test_duffing_single_harmonic_matches_closed_form(curve1):
    A = curve1.h1()[:, 0]
    w = 2 * np.pi * curve1.frequency
    lhs = (K - M * w**2 + 0.75 * K3 * A**2) ** 2 * A**2 + (C * w * A) ** 2
    assert curve1.success and curve1.n_points > 30
    assert np.max(np.abs(lhs / F**2 - 1)) < HB_DUFFING_CLOSED_REL
    # the curve covers the band and folds twice (hardening: an overhanging peak)
    assert curve1.frequency[0] == 10.0 and curve1.frequency[-1] == pytest.approx(30.0, rel=1e-12)
    assert len(curve1.turning) == 2


def test_branch_between_turning_points_is_unstable(curve1, curve7):
    for br in (curve1, curve7):
        i1, i2 = (tp["index"] for tp in br.turning)
        assert not br.stable[i1 + 1:i2 + 1].any()
        assert br.stable[:i1 - 1].all() and br.stable[i2 + 2:].all()
        # the middle branch has one real Floquet exponent > 0 (a saddle)
        s = br.exponents[(i1 + i2) // 2]
        assert np.sum(s.real > 0) == 1


def test_hill_and_floquet_agree(curve7):
    pb = curve7.problem
    folds = [tp["index"] for tp in curve7.turning]
    for i in range(0, curve7.n_points, 3):
        if min(abs(i - f) for f in folds) <= 1:
            continue   # at a fold the exponent is ~0 for both, its sign a matter of rounding
        w = 2 * np.pi * curve7.frequency[i]
        st_h, _ = stability.stability(pb, curve7.Q[i], w, F, "hill")
        st_f, _ = stability.stability(pb, curve7.Q[i], w, F, "floquet")
        assert st_h == st_f == curve7.stable[i]


def test_jacobian_matches_finite_differences():
    law = Surface((Linear(k=K, c=C), Cubic(k3=K3), Coulomb(fc=1.0, v_slip=0.05)))
    boom = Boom((1.0, 2.0), (Link(law), Link(Surface((Linear(k=5e3, c=1.0),)))), base="free",
                base_mass=10.0, g=9.81)
    pb = solve.problem(boom, "earth", 2, 3)
    rng = np.random.default_rng(3)
    Q = rng.normal(size=(pb.n_dof, pb.basis.n_coeff)) * 1e-3
    w, h = 2 * np.pi * 12.0, 1e-9
    ev = solve.evaluate_point(pb, Q, w, F)
    Jn = np.zeros_like(ev.J)
    for i in range(Q.size):
        dq = np.zeros(Q.size)
        dq[i] = h
        Jn[:, i] = (solve.evaluate_point(pb, Q + dq.reshape(Q.shape), w, F).R
                    - solve.evaluate_point(pb, Q - dq.reshape(Q.shape), w, F).R) / (2 * h)
    assert np.max(np.abs(Jn - ev.J)) < 1e-5 * np.max(np.abs(ev.J))
    dw = (solve.evaluate_point(pb, Q, w + 1e-4, F).R - solve.evaluate_point(pb, Q, w - 1e-4, F).R) / 2e-4
    assert np.max(np.abs(dw - ev.dw)) < 1e-5 * np.max(np.abs(ev.dw))


def _chain(base: str, n: int = 3) -> Boom:
    law = Surface((Linear(k=K, c=C), Cubic(k3=K3), Coulomb(fc=1.0, v_slip=0.05)))
    tube = Surface((Linear(k=5e3, c=1.0),))
    links = tuple(Link(law if j % 2 == 0 else tube) for j in range(n))
    return Boom(tuple(1.0 + 0.5 * j for j in range(n)), links, base=base, base_mass=10.0, g=9.81)


@pytest.mark.parametrize("base", ["fixed", "free"])
def test_evaluation_matches_the_full_form(base):
    # linear terms by their coefficients, slope blocks by FFT moments, the Jacobian as blocks;
    # against the full (Nt, Nt)-capable form that memory laws take
    pb = solve.problem(_chain(base), "earth", 2, 4)
    # surfaces without internal states take the banded form (every Surface has the
    # periodic_force method; only one with a memory term uses it)
    assert not pb.memory
    Q = np.random.default_rng(5).normal(size=(pb.n_dof, pb.basis.n_coeff)) * 1e-3
    w = 2 * np.pi * 9.0
    a = solve.evaluate_point(pb, Q, w, F)
    b = solve._evaluate_dense(pb, Q, w, F, hill=False)
    for x, y in ((a.R, b.R), (a.J, b.J), (a.dw, b.dw)):
        assert np.max(np.abs(x - y)) <= HB_ROUNDING_REL * np.max(np.abs(y))
    assert a.scale == pytest.approx(b.scale, rel=HB_ROUNDING_REL)


@pytest.mark.parametrize("band_max", [10**6, 1])
@pytest.mark.parametrize("n", [1, 4])
def test_block_tridiagonal_solves_match_dense(band_max, n, monkeypatch):
    monkeypatch.setattr(solve, "BAND_MAX_COEFF", band_max)   # band LU, or block LU
    base = "fixed" if n == 1 else "free"
    pb = solve.problem(_chain(base, n), "earth", n, 3)
    rng = np.random.default_rng(n)
    Q = rng.normal(size=(pb.n_dof, pb.basis.n_coeff)) * 1e-3
    ev = solve.evaluate_point(pb, Q, 2 * np.pi * 7.0, F)
    J = ev.J
    r = rng.normal(size=J.shape[0])
    lu = ev.bands.factor()
    x = np.linalg.solve(J, r)
    assert np.max(np.abs(lu.solve(r) - x)) <= HB_ROUNDING_REL * np.max(np.abs(x))
    assert np.max(np.abs(ev.bands.matvec(x) - J @ x)) <= HB_ROUNDING_REL * np.max(np.abs(r))
    c, t, s, g = rng.normal(size=J.shape[0]), rng.normal(size=J.shape[0]), 0.3, 0.7
    M = np.block([[J, c[:, None]], [t[None, :], np.array([[s]])]])
    z = np.linalg.solve(M, np.concatenate([r, [g]]))
    xb, yb = lu.bordered(c, t, s, r, g)
    assert np.max(np.abs(np.concatenate([xb, [yb]]) - z)) <= HB_ROUNDING_REL * np.max(np.abs(z))


@pytest.mark.parametrize(("H", "nt"), [(1, 4), (3, 7), (5, 64), (12, 128)])
def test_slope_blocks_match_the_product(H, nt):
    b = basis(H, nt)
    s = np.random.default_rng(H).normal(size=(3, nt))
    want = (s @ b.PE).reshape(-1, b.n_coeff, b.n_coeff)
    got = b.slope_blocks(s, method="fft")
    assert np.max(np.abs(got - want)) <= HB_ROUNDING_REL * np.max(np.abs(want))


def test_multi_harmonic_matches_steady_state_time_integration(curve7):
    br = curve7
    i1, i2 = (tp["index"] for tp in br.turning)
    # stable points away from the folds (critical slowing down there), both branches
    picks = [5, i1 - 6, (i1 + i2) // 2 + 0, i2 + 6, br.n_points - 5]
    for i in picks:
        if not br.stable[i]:
            continue
        w = 2 * np.pi * br.frequency[i]
        x0, v0 = validate.start_from(br.Q[i], w)
        p = validate.steady_state(duffing(), "orbit", 1, F, br.frequency[i], x0=x0, v0=v0,
                                  dt=1e-4, tol=1e-8)
        assert p.converged
        assert p.h1()[0] == pytest.approx(br.h1()[i, 0], rel=HB_TIME_REL)
        assert p.amplitude()[0] == pytest.approx(br.amplitude()[i, 0], rel=HB_TIME_REL)


def test_unstable_point_leaves_for_another_branch(curve7):
    br = curve7
    i1, i2 = (tp["index"] for tp in br.turning)
    i = (i1 + i2) // 2
    w = 2 * np.pi * br.frequency[i]
    x0, v0 = validate.start_from(br.Q[i], w)
    p = validate.steady_state(duffing(), "orbit", 1, F, br.frequency[i], x0=x0, v0=v0, dt=1e-4,
                              tol=1e-8)
    assert abs(p.amplitude()[0] / br.amplitude()[i, 0] - 1) > 0.05


def test_jump_frequencies_match_up_and_down_sweeps(curve7):
    (up_tp, down_tp) = (tp["frequency"] for tp in curve7.turning)
    step = 0.1
    up = np.round(np.arange(16.0, 21.0 + 1e-9, step), 10)
    down = up[::-1]
    kw = {"dt": 2e-4, "tol": 1e-6, "max_periods": 1500, "samples": 64}
    amp_up = np.array([p.amplitude()[0] for p in validate.stepped_sine(duffing(), "orbit", 1, F, up, **kw)])
    amp_dn = np.array([p.amplitude()[0] for p in validate.stepped_sine(duffing(), "orbit", 1, F, down, **kw)])
    j_up = int(np.argmin(np.diff(amp_up)))          # the largest drop going up
    j_dn = int(np.argmax(np.diff(amp_dn)))          # the largest rise going down
    assert up[j_up] - step / 2 <= up_tp <= up[j_up + 1] + step / 2
    assert down[j_dn + 1] - step / 2 <= down_tp <= down[j_dn] + step / 2


def test_force_continuation_and_free_base_earth_state():
    boom = Boom((1.0, 1.0), (Link(Surface((Linear(k=2e4, c=3.0), Cubic(k3=1e9)))),
                             Link(Surface((Linear(k=1e4, c=1.0),)))),
                base="free", base_mass=50.0, g=9.81)
    pb = solve.problem(boom, "earth", 2, 3)
    br = cont.force_response(pb, 12.0, 0.5, 5.0, points=30)
    assert br.success and br.force[0] == 0.5 and br.force[-1] == pytest.approx(5.0)
    # the constant term carries the 1 g static deflection of the links
    d1 = br.Q[0, 1, 0] - br.Q[0, 0, 0]
    assert d1 == pytest.approx(pb.x_static[1], rel=1e-2)
    i = br.n_points // 2
    w = 2 * np.pi * 12.0
    x0, v0 = validate.start_from(br.Q[i], w)
    p = validate.steady_state(boom, "earth", 2, float(br.force[i]), 12.0, x0=x0, v0=v0, dt=1e-4,
                              tol=1e-9)
    assert p.converged
    assert p.amplitude() == pytest.approx(br.amplitude()[i], rel=HB_TIME_REL)


def test_bad_input():
    with pytest.raises(InputError, match="node 3 does not exist"):
        solve.problem(duffing(), "orbit", 3, 3)
    ideal = Boom((1.0,), (Link(Surface((Linear(k=K), Coulomb(fc=1.0)))),))
    with pytest.raises(InputError, match="v_slip"):
        solve.problem(ideal, "orbit", 1, 3)
    reg = solve.regularize(ideal, 0.01)
    assert reg.links[0].law.terms[1].v_slip == 0.01 and solve.ideal_steps(reg) == []
    pb = solve.problem(duffing(), "orbit", 1, 3)
    with pytest.raises(InputError, match="force"):
        cont.frequency_response(pb, 0.0, 10, 20)
    with pytest.raises(InputError, match="band"):
        cont.frequency_response(pb, 1.0, 20, 10)
