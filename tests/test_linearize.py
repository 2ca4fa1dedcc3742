"""Tangent and secant linearization: closed forms, finite differences, tables, properties."""

import json
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from joints.errors import InputError, OutOfRangeError
from joints.laws.surface import Surface
from joints.laws.table import Table
from joints.laws.terms import Constant, Coulomb, Cubic, Deadband, Linear, QuadraticDamping
from joints.linearize.linearization import (
    Linearization,
    bilinear_weights,
    parse_sweep,
    secant,
    secant_sweep,
    tangent,
)
from tests.closeness import (
    LIN_FD_REL,
    LIN_LINEAR_REL,
    LIN_ODD_REL,
    LIN_PROP_REL,
    LIN_SECANT_CLOSED_REL,
    LIN_TABLE_ROUND_REL,
    LIN_TABLE_STD_RATIO,
)

K, C, K3, FC = 8291.0, 5.95, 4.5e9, 5.05   # the paper's Tables 1-3 and its cubic spring
W = 2 * math.pi * 20.0


def rel(a, b):
    return abs(a - b) / abs(b)


# -- secant against the classical closed forms --------------------------------------------
@pytest.mark.parametrize("x0", [0.0, 0.7e-3, -1.3e-3])
@pytest.mark.parametrize("A", [0.2e-3, 1.0e-3, 2.5e-3])
def test_secant_cubic_closed_form(x0, A):
    q = secant(Surface((Linear(k=K, c=C), Cubic(k3=K3))), x0, A, 20.0)
    assert rel(q.k, K + 3 * K3 * x0**2 + 0.75 * K3 * A**2) < LIN_SECANT_CLOSED_REL
    assert rel(q.c, C) < LIN_SECANT_CLOSED_REL
    # mean force of the cycle: k x0 + k3 (x0^3 + 3/2 x0 A^2)
    assert q.f0 == pytest.approx(K * x0 + K3 * (x0**3 + 1.5 * x0 * A**2), rel=1e-9, abs=1e-9)


@pytest.mark.parametrize("x0", [0.0, 0.4e-3, -2e-3])
@pytest.mark.parametrize("A", [0.05e-3, 1e-3])
def test_secant_coulomb_closed_form(x0, A):
    q = secant(Surface((Linear(k=K), Coulomb(fc=FC))), x0, A, 20.0)
    assert rel(q.c, 4 * FC / (math.pi * A * W)) < LIN_SECANT_CLOSED_REL
    assert rel(q.k, K) < LIN_SECANT_CLOSED_REL
    # the classical free-decay fact: Coulomb friction dissipates 4 fc A per cycle
    assert rel(q.energy_per_cycle, 4 * FC * A) < LIN_SECANT_CLOSED_REL
    assert rel(q.loss_factor, 4 * FC / (math.pi * K * A)) < LIN_SECANT_CLOSED_REL


@pytest.mark.parametrize("ratio", [0.05, 0.3, 0.7, 0.95])
def test_secant_deadband_closed_form(ratio):
    gap, kc, cc, A = 0.8e-3, 5.0e4, 12.0, 0.8e-3 / ratio
    q = secant(Surface((Deadband(gap=gap, k=kc, c=cc),)), 0.0, A, 20.0)
    r = gap / A
    assert rel(q.k, kc * (1 - (2 / math.pi) * (math.asin(r) + r * math.sqrt(1 - r * r)))) \
        < LIN_SECANT_CLOSED_REL
    # contact damping acts only while in contact: c_eq = (c / pi)(2 a - sin 2a), a = acos(g/A)
    a = math.acos(r)
    assert rel(q.c, cc / math.pi * (2 * a - math.sin(2 * a))) < LIN_SECANT_CLOSED_REL


def test_secant_deadband_inside_the_gap_is_zero():
    q = secant(Surface((Linear(k=K), Deadband(gap=1e-3, k=5e4))), 0.0, 0.9e-3, 20.0)
    assert rel(q.k, K) < LIN_SECANT_CLOSED_REL


@pytest.mark.parametrize("x0", [0.0, 1e-3])
@pytest.mark.parametrize("A", [0.1e-3, 2e-3])
def test_secant_quadratic_damping_closed_form(x0, A):
    c2 = 3.2
    q = secant(Surface((QuadraticDamping(c2=c2),)), x0, A, 20.0)
    assert rel(q.c, 8 * c2 * A * W / (3 * math.pi)) < LIN_SECANT_CLOSED_REL
    assert abs(q.k) < 1e-9 * q.c * W


@pytest.mark.parametrize("A", [0.3e-3, 1e-3, 3e-3])
def test_secant_microslip_is_the_saturation_describing_function(A):
    v_slip = 0.05  # the paper's ramp "over the first 50 mm/s"
    q = secant(Surface((Coulomb(fc=FC, v_slip=v_slip),)), 0.0, A, 20.0)
    V = A * W
    if V <= v_slip:
        want = FC / v_slip
    else:
        r = v_slip / V
        want = FC / v_slip * (2 / math.pi) * (math.asin(r) + r * math.sqrt(1 - r * r))
    assert rel(q.c, want) < LIN_SECANT_CLOSED_REL


def test_secant_constant_term_shifts_only_the_mean():
    base = Surface((Linear(k=K, c=C), Cubic(k3=K3)))
    q0 = secant(base, 1e-3, 1e-3, 20.0)
    q1 = secant(base + Constant(f0=7.5), 1e-3, 1e-3, 20.0)
    assert rel(q1.k, q0.k) < LIN_SECANT_CLOSED_REL and rel(q1.c, q0.c) < LIN_SECANT_CLOSED_REL
    assert q1.f0 - q0.f0 == pytest.approx(7.5, rel=1e-9)


def test_secant_combined_law_against_adaptive_quad():
    """A law of every kind of term, off-centre: against scipy's QUADPACK with break points."""
    from scipy.integrate import quad

    s = Surface((Linear(k=K, c=C), Cubic(k3=K3), Coulomb(fc=FC, v_slip=0.02),
                 Deadband(gap=0.6e-3, k=4e4, c=8.0), QuadraticDamping(c2=1.5)))
    x0, A = 0.25e-3, 1.1e-3
    q = secant(s, x0, A, 20.0)

    def f(th):
        return float(s.force(x0 + A * math.cos(th), -A * W * math.sin(th)))
    pts = [math.acos((g - x0) / A) for g in (0.6e-3, -0.6e-3)]
    pts += [2 * math.pi - p for p in pts] + [math.pi]
    vb = [math.asin(-0.02 / (A * W)) % (2 * math.pi), math.asin(0.02 / (A * W))]
    pts += vb + [math.pi - math.asin(-0.02 / (A * W)), math.pi - math.asin(0.02 / (A * W))]
    kq = quad(lambda t: f(t) * math.cos(t), 0, 2 * math.pi, points=sorted(pts), limit=200,
              epsabs=0, epsrel=1e-13)[0] / (math.pi * A)
    cq = -quad(lambda t: f(t) * math.sin(t), 0, 2 * math.pi, points=sorted(pts), limit=200,
               epsabs=0, epsrel=1e-13)[0] / (math.pi * A * W)
    assert rel(q.k, kq) < LIN_SECANT_CLOSED_REL
    assert rel(q.c, cq) < LIN_SECANT_CLOSED_REL


def test_secant_converges_for_an_unknown_kink():
    """A law whose break points the quadrature is not told converges by bisection."""
    class Clipped:
        # a hard stop at |f| = 20 N on a linear spring: kinks at x = +-20/K, not declared
        def force(self, x, v):
            return np.clip(K * np.asarray(x, float), -20.0, 20.0) + 0.0 * np.asarray(v, float)

        def dfdx(self, x, v):
            return np.where(np.abs(K * np.asarray(x, float)) < 20.0, K, 0.0)

        def dfdv(self, x, v):
            return np.zeros(np.broadcast(np.asarray(x), np.asarray(v)).shape)

    A = 2 * 20.0 / K
    q = secant(Clipped(), 0.0, A, 20.0)
    r = (20.0 / K) / A  # saturation describing function, linear up to r A
    want = K * (2 / math.pi) * (math.asin(r) + r * math.sqrt(1 - r * r))
    assert q.message == "" and rel(q.k, want) < LIN_SECANT_CLOSED_REL


def test_secant_sweep_follows_the_closed_form():
    amps = np.linspace(0.2e-3, 2e-3, 7)
    sw = secant_sweep(Surface((Linear(k=K), Cubic(k3=K3))), 0.5e-3, amps, 20.0)
    want = K + 3 * K3 * 0.5e-3**2 + 0.75 * K3 * amps**2
    assert np.max(np.abs(sw.k - want) / want) < LIN_SECANT_CLOSED_REL
    assert sw.amplitude.shape == sw.k.shape == sw.c.shape == (7,)
    json.dumps(sw.to_dict(), allow_nan=False)


# -- tangent ------------------------------------------------------------------------------
TERMS = [
    Linear(k=K, c=C),
    Cubic(k3=K3),
    Coulomb(fc=FC, v_slip=0.05),
    Coulomb(fc=FC),
    Deadband(gap=0.5e-3, k=5e4, c=10.0),
    QuadraticDamping(c2=2.5),
    Constant(f0=3.0),
]
STATES = [(0.0, 0.0123), (1.2e-3, -0.03), (-0.8e-3, 0.2), (2e-3, -0.11)]


def _fd(law, x0, v0):
    hx, hv = 1e-9, 1e-8  # 1e-6 of the state scales (1 mm, 10 mm/s)
    kx = (float(law.force(x0 + hx, v0)) - float(law.force(x0 - hx, v0))) / (2 * hx)
    cv = (float(law.force(x0, v0 + hv)) - float(law.force(x0, v0 - hv))) / (2 * hv)
    return kx, cv


@pytest.mark.parametrize("term", TERMS, ids=lambda t: t.type + str(getattr(t, "v_slip", "")))
@pytest.mark.parametrize("state", STATES)
def test_tangent_of_each_term_matches_finite_differences(term, state):
    s = Surface((term,))
    t = tangent(s, *state)
    kx, cv = _fd(s, *state)
    assert t.differentiable and t.kind == "tangent"
    # where a slope is zero, judge it against the joint's own stiffness and damping
    scale_k = max(abs(kx), 1e-3 * K)
    scale_c = max(abs(cv), 1e-3 * C)
    assert abs(t.k - kx) <= LIN_FD_REL * scale_k
    assert abs(t.c - cv) <= LIN_FD_REL * scale_c
    assert t.f0 == pytest.approx(float(s.force(*state)), rel=1e-15, abs=1e-15)


def test_tangent_of_a_sum_is_the_sum_of_slopes():
    s = Surface(tuple(TERMS))
    x0, v0 = 0.9e-3, 0.07
    t = tangent(s, x0, v0)
    kx, cv = _fd(s, x0, v0)
    assert rel(t.k, kx) < LIN_FD_REL and rel(t.c, cv) < LIN_FD_REL


def test_tangent_coulomb_step_is_flagged_not_a_number():
    t = tangent(Surface((Linear(k=K, c=C), Coulomb(fc=FC))), 1e-3, 0.0)
    assert not t.differentiable and not t.ok
    assert math.isnan(t.c) and t.k == K
    assert "coulomb" in t.message and "steps by" in t.message
    assert "2 * fc" not in t.message and f"{2 * FC:.6g}" in t.message
    json.dumps(t.to_dict(), allow_nan=False)  # NaN goes out as null
    assert t.to_dict()["c"] is None


@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_tangent_deadband_edge_gives_both_sides(sign):
    gap, kc = 0.5e-3, 5e4
    t = tangent(Surface((Linear(k=K), Deadband(gap=gap, k=kc))), sign * gap, 0.0)
    assert not t.differentiable and math.isnan(t.k) and t.c == 0.0
    below, above = t.k_sides
    assert (below, above) == ((K, K + kc) if sign > 0 else (K + kc, K))
    assert "deadband" in t.message and "corner" in t.message


def test_tangent_microslip_corner_and_inside_the_ramp():
    law = Surface((Coulomb(fc=FC, v_slip=0.05),))
    edge = tangent(law, 0.0, 0.05)
    assert not edge.differentiable and edge.c_sides == (FC / 0.05, 0.0)
    inside = tangent(law, 0.0, 0.0)  # microslip: the law is smooth through v = 0
    assert inside.differentiable and inside.c == pytest.approx(FC / 0.05, rel=1e-15)


def test_tangent_uncertainty_from_parameter_std():
    s = Surface((Linear(k=K, c=C, std={"k": 25.0, "c": 0.2}), Cubic(k3=K3, std={"k3": 1e8}),
                 Coulomb(fc=FC, v_slip=0.05, std={"fc": 0.1, "v_slip": 0.004})))
    x0, v0 = 1.1e-3, 0.01
    t = tangent(s, x0, v0)
    assert rel(t.k_std, math.hypot(25.0, 3 * x0**2 * 1e8)) < LIN_PROP_REL
    # c = C + fc / v_slip: d/dfc = 1 / v_slip, d/dv_slip = -fc / v_slip^2
    want_c = math.sqrt(0.2**2 + (0.1 / 0.05) ** 2 + (FC / 0.05**2 * 0.004) ** 2)
    assert rel(t.c_std, want_c) < 1e-5  # v_slip by finite differences over 1e-3 of its std


def test_secant_uncertainty_from_parameter_std():
    s = Surface((Linear(k=K, c=C, std={"k": 25.0, "c": 0.2}), Cubic(k3=K3, std={"k3": 1e8}),
                 Coulomb(fc=FC, std={"fc": 0.1})))
    x0, A = 0.4e-3, 1e-3
    q = secant(s, x0, A, 20.0)
    assert rel(q.k_std, math.hypot(25.0, (3 * x0**2 + 0.75 * A**2) * 1e8)) < LIN_PROP_REL
    assert rel(q.c_std, math.hypot(0.2, 4 * 0.1 / (math.pi * A * W))) < LIN_PROP_REL
    assert q.energy_std == pytest.approx(math.pi * W * A**2 * q.c_std, rel=1e-12)


def test_secant_uncertainty_of_a_gap_by_finite_differences():
    gap, kc, A, sg = 0.6e-3, 5e4, 1e-3, 2e-5
    q = secant(Surface((Deadband(gap=gap, k=kc, std={"gap": sg}),)), 0.0, A, 20.0)
    r = gap / A
    # d k_eq / d gap = -k (2/pi) 2 sqrt(1 - r^2) / A
    assert rel(q.k_std, kc * (4 / math.pi) * math.sqrt(1 - r * r) / A * sg) < 1e-5


# -- properties ---------------------------------------------------------------------------
finite_k = st.floats(-1e6, 1e6, allow_nan=False)
finite_c = st.floats(-1e3, 1e3, allow_nan=False)
state_x = st.floats(-0.01, 0.01, allow_nan=False)
state_v = st.floats(-1.0, 1.0, allow_nan=False)
amps = st.floats(1e-6, 1e-2, allow_nan=False)
freqs = st.floats(0.1, 500.0, allow_nan=False)


@settings(max_examples=60, deadline=None)
@given(k=finite_k, c=finite_c, x0=state_x, v0=state_v, A=amps, f=freqs)
def test_linear_law_tangent_equals_secant_equals_k_c(k, c, x0, v0, A, f):
    s = Surface((Linear(k=k, c=c),))
    t = tangent(s, x0, v0)
    assert (t.k, t.c) == (k, c) and t.differentiable
    q = secant(s, x0, A, f)
    w = 2 * math.pi * f
    scale = abs(k) + abs(c) * w + 1e-300  # |f| of the orbit per unit amplitude
    assert abs(q.k - k) <= LIN_LINEAR_REL * scale
    assert abs(q.c - c) * w <= LIN_LINEAR_REL * scale
    assert abs(q.energy_per_cycle - math.pi * c * w * A**2) <= LIN_LINEAR_REL * scale * math.pi * A**2


odd_terms = st.lists(st.one_of(
    st.builds(Linear, k=st.floats(0, 1e5), c=st.floats(0, 50)),
    st.builds(Cubic, k3=st.floats(-1e9, 1e10)),
    st.builds(Coulomb, fc=st.floats(0, 20), v_slip=st.sampled_from([0.0, 0.01, 0.1])),
    st.builds(Deadband, gap=st.floats(0, 2e-3), k=st.floats(0, 1e5), c=st.floats(0, 20)),
    st.builds(QuadraticDamping, c2=st.floats(0, 10)),
), min_size=1, max_size=4)


@settings(max_examples=60, deadline=None)
@given(terms=odd_terms, x0=st.floats(0, 3e-3), A=st.floats(1e-5, 3e-3), f=st.floats(1, 100))
def test_odd_laws_have_the_same_secant_at_plus_and_minus_x0(terms, x0, A, f):
    s = Surface(tuple(terms))
    assert s.is_odd
    qp, qm = secant(s, x0, A, f), secant(s, -x0, A, f)
    w = 2 * math.pi * f
    # scale: the first-harmonic amplitude per unit amplitude the law can give on the orbit
    scale = (float(np.max(np.abs(s.force(np.linspace(x0 - A, x0 + A, 64), A * w)))) +
             float(np.max(np.abs(s.force(np.linspace(-x0 - A, -x0 + A, 64), -A * w))))) / A + 1e-300
    assert abs(qp.k - qm.k) <= LIN_ODD_REL * scale
    assert abs(qp.c - qm.c) * w <= LIN_ODD_REL * scale
    assert abs(qp.f0 + qm.f0) <= LIN_ODD_REL * scale * A  # the mean force flips sign


# -- tables built from a surface ----------------------------------------------------------
def _table(surface, nx, nv, xr=(-4e-3, 4e-3), vr=(-0.6, 0.6), **kw):
    xe, ve = np.linspace(*xr, nx + 1), np.linspace(*vr, nv + 1)
    xc, vc = (xe[1:] + xe[:-1]) / 2, (ve[1:] + ve[:-1]) / 2
    X, V = np.meshgrid(xc, vc, indexing="ij")
    return Table.from_cells(xc, vc, surface.force(X, V), x_range=xr, v_range=vr, **kw), xc, vc


SMOOTH = Surface((Linear(k=K, c=C), Cubic(k3=K3)))


@pytest.mark.parametrize("state", [(0.0, 0.0), (1.23e-3, 0.21), (-2.9e-3, -0.37), (3.8e-3, 0.55)])
def test_table_tangent_within_the_grid_error(state):
    """Bound: the local quadratic fit of a cubic k3 x^3 errs in the slope by
    k3 |psi'(x0)| with psi(x) = prod (x - x_i) over the three stencil centres, i.e.
    <= k3 hx^2 inside, <= 2 k3 hx^2 at an edge centre, <= 5.75 k3 hx^2 in the outer half
    cells (derivative of the quadratic interpolation error f''' psi / 6); v enters linearly: exact."""
    t, xc, _ = _table(SMOOTH, 20, 20)
    hx = xc[1] - xc[0]
    x0, v0 = state
    a, b = tangent(SMOOTH, x0, v0), tangent(t, x0, v0)
    i = int(np.clip(np.argmin(np.abs(xc - x0)) - 1, 0, xc.size - 3))
    nodes = xc[i:i + 3]
    psi_d = sum(np.prod([x0 - nodes[m] for m in range(3) if m != j]) for j in range(3))
    bound = K3 * abs(psi_d)
    assert abs(b.k - a.k) <= bound * (1 + 1e-9) + LIN_TABLE_ROUND_REL * a.k
    assert bound <= 5.75 * K3 * hx**2
    assert abs(b.c - a.c) <= LIN_TABLE_ROUND_REL * (a.k * hx / 0.06 + abs(a.c))


def test_table_tangent_error_falls_as_the_square_of_the_cell():
    x0 = 1.0e-3  # a cell centre for both grids: error k3 hx^2 exactly
    errs = []
    for n in (20, 60):
        t, xc, _ = _table(SMOOTH, n, 10)
        errs.append(tangent(t, x0, 0.0).k - tangent(SMOOTH, x0, 0.0).k)
        assert errs[-1] == pytest.approx(K3 * (xc[1] - xc[0]) ** 2, rel=1e-6)
    assert errs[0] / errs[1] == pytest.approx(9.0, rel=1e-6)


@pytest.mark.parametrize("x0,A", [(0.0, 2e-3), (1.1e-3, 1.5e-3), (-0.5e-3, 0.3e-3)])
def test_table_secant_within_the_interpolation_error(x0, A):
    """Bound: bilinear interpolation errs by at most E = hx^2/8 max|f_xx| + hv^2/8 max|f_vv|,
    and |dk_eq| = |int df cos| / (pi A) <= 4 E / (pi A), |dc_eq| <= 4 E / (pi A w)."""
    law = SMOOTH + QuadraticDamping(c2=2.0)
    t, xc, vc = _table(law, 40, 24)
    hx, hv = xc[1] - xc[0], vc[1] - vc[0]
    a, b = secant(law, x0, A, 20.0), secant(t, x0, A, 20.0)
    E = hx**2 / 8 * 6 * K3 * (abs(x0) + A) + hv**2 / 8 * 2 * 2.0
    assert abs(b.k - a.k) <= 4 * E / (math.pi * A) * (1 + 1e-9)
    assert abs(b.c - a.c) <= 4 * E / (math.pi * A * W) * (1 + 1e-9)
    assert 4 * E / (math.pi * A) < 0.1 * a.k  # the bound is tight enough to mean something


def test_table_tangent_uncertainty_matches_the_scatter_of_noisy_tables(rng):
    sigma, n = 0.4, 16.0  # per-sample std [N] and samples per cell
    t0, xc, vc = _table(SMOOTH, 16, 16)
    X, V = np.meshgrid(xc, vc, indexing="ij")
    clean = SMOOTH.force(X, V)
    cnt, sd = np.full(X.shape, n), np.full(X.shape, sigma)
    ks, cs, qk = [], [], []
    for _ in range(400):
        t = Table.from_cells(xc, vc, clean + rng.normal(0, sigma / math.sqrt(n), X.shape),
                             count=cnt, std=sd, x_range=t0.x_range, v_range=t0.v_range)
        lin = tangent(t, 0.7e-3, 0.1)
        ks.append(lin.k)
        cs.append(lin.c)
        qk.append(secant(t, 0.3e-3, 1.5e-3, 20.0).k)
    q = secant(t, 0.3e-3, 1.5e-3, 20.0)
    assert abs(np.std(ks, ddof=1) / lin.k_std - 1) < LIN_TABLE_STD_RATIO
    assert abs(np.std(cs, ddof=1) / lin.c_std - 1) < LIN_TABLE_STD_RATIO
    assert abs(np.std(qk, ddof=1) / q.k_std - 1) < LIN_TABLE_STD_RATIO


def test_table_uncertainty_from_residuals_when_the_std_is_unknown(rng):
    sigma = 0.1
    t0, xc, vc = _table(SMOOTH, 16, 16)
    X, V = np.meshgrid(xc, vc, indexing="ij")
    ks, stds = [], []
    for _ in range(300):
        t = Table.from_cells(xc, vc, SMOOTH.force(X, V) + rng.normal(0, sigma, X.shape))
        lin = tangent(t, 0.7e-3, 0.1)
        ks.append(lin.k)
        stds.append(lin.k_std)
    assert "residuals" in lin.message
    # 3 residual degrees of freedom: the estimate scatters, its rms matches the scatter of k
    assert abs(math.sqrt(np.mean(np.square(stds))) / np.std(ks, ddof=1) - 1) < 2 * LIN_TABLE_STD_RATIO


def test_table_tangent_outside_the_range_follows_the_policy():
    t, _, _ = _table(SMOOTH, 10, 10)
    out = tangent(t, 5e-3, 0.0)
    assert not out.in_range and out.k == 0.0 and "clamped" in out.message
    assert float(t.dfdx(5e-3, 0.0)) == 0.0  # what a simulation with the table feels
    lin = tangent(t.replace(extrapolation="linear"), 5e-3, 0.0)
    assert lin.k > 0.0 and "extrapolated" in lin.message
    with pytest.raises(OutOfRangeError, match="outside the measured range"):
        tangent(t.replace(extrapolation="error"), 5e-3, 0.0)
    with pytest.raises(OutOfRangeError):
        secant(t.replace(extrapolation="error"), 3e-3, 2e-3, 20.0)


def test_table_masked_cells_are_left_out_of_the_fit():
    """A column of unmeasured cells through the state: the fit widens to the 5 x 5 block and
    uses the measured columns at -2h, -h, +h, +2h only; the least-squares quadratic through a
    cubic's k3 u^3 there errs in the slope by k3 sum u^4 / sum u^2 = 3.4 k3 h^2."""
    t, xc, vc = _table(SMOOTH, 40, 12)
    valid = np.ones(t.force_grid.shape, bool)
    i = int(np.argmin(np.abs(xc - 1e-3)))
    valid[i, :] = False
    tm = Table.from_cells(xc, vc, np.where(valid, t.force_grid, np.nan), x_range=t.x_range,
                          v_range=t.v_range)
    lin = tangent(tm, xc[i], 0.05)
    h = xc[1] - xc[0]
    assert abs(lin.k - tangent(SMOOTH, xc[i], 0.05).k) <= 3.4 * K3 * h**2 * (1 + 1e-9)
    assert "5 x 5" in lin.message
    assert "filled" in secant(tm, 0.0, 2e-3, 20.0).message


def test_bilinear_weights_reproduce_the_table_force(rng):
    t, _, _ = _table(SMOOTH, 9, 7)
    x = rng.uniform(-5e-3, 5e-3, 200)
    v = rng.uniform(-0.8, 0.8, 200)
    for tab in (t, t.replace(extrapolation="linear")):
        I, J, Wt = bilinear_weights(tab, x, v)
        assert np.allclose(np.sum(Wt * tab.force_grid[I, J], axis=1), tab.force(x, v), rtol=1e-13,
                           atol=1e-12)


# -- arguments and flags ------------------------------------------------------------------
@pytest.mark.parametrize("kw,match", [
    ({"amplitude": -1e-3}, "amplitude must be > 0"),
    ({"amplitude": 0.0}, "amplitude must be > 0"),
    ({"frequency": 0.0}, "frequency must be > 0"),
    ({"frequency": float("nan")}, "frequency must be finite"),
    ({"x0": float("inf")}, "x0 must be finite"),
    ({"x0": "a"}, "x0 must be a number"),
])
def test_secant_bad_arguments(kw, match):
    args = {"x0": 0.0, "amplitude": 1e-3, "frequency": 20.0} | kw
    with pytest.raises(InputError, match=match):
        secant(SMOOTH, **args)


def test_bad_law_and_state():
    with pytest.raises(InputError, match="law must be"):
        tangent(object(), 0.0, 0.0)
    with pytest.raises(InputError, match="v0 must be finite"):
        tangent(SMOOTH, 0.0, float("nan"))


def test_orbit_outside_the_valid_range_is_flagged():
    s = Surface(SMOOTH.terms, valid=((-2e-3, 2e-3), (-0.3, 0.3)))
    q = secant(s, 1e-3, 1.5e-3, 20.0)
    assert not q.in_range and "leaves the valid range" in q.message
    assert secant(s, 0.0, 1e-3, 20.0).in_range
    assert not tangent(s, 3e-3, 0.0).in_range


def test_pure_friction_has_no_loss_factor():
    q = secant(Surface((Coulomb(fc=FC),)), 0.0, 1e-3, 20.0)
    assert math.isnan(q.loss_factor) and "loss factor undefined" in q.message
    assert q.to_dict()["loss_factor"] is None


@pytest.mark.parametrize("spec", ["1:2", "0:1e-3:3", "2e-3:1e-3:3", "1e-3:2e-3:1", "a:b:c", "1e-3:2e-3:2.5"])
def test_parse_sweep_rejects(spec):
    with pytest.raises(InputError, match="sweep"):
        parse_sweep(spec)


def test_linearization_is_frozen_and_replaceable():
    t = tangent(SMOOTH, 0.0, 0.0)
    assert isinstance(t, Linearization)
    with pytest.raises(AttributeError):
        t.k = 1.0  # type: ignore[misc]
    assert t.replace(k=1.0).k == 1.0 and t.k == K
