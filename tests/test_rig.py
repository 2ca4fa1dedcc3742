"""The virtual rig and its excitations against closed forms: it is the ground truth of the
identification, so its own accuracy is tested here (exact solutions, convergence)."""

from __future__ import annotations

import math

import closeness as tol
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.interpolate import CubicSpline

from joints.errors import InputError, NumericalError
from joints.laws.surface import Surface
from joints.laws.terms import Constant, Coulomb, Cubic, Deadband, Linear, QuadraticDamping
from joints.measure.instruments import Channel, Instruments, paper_instruments
from joints.rig import (
    PAPER_FN,
    PAPER_MASS,
    AirDashpot,
    Bumpers,
    CubicSpring,
    Flexure,
    Friction,
    LVTFriction,
    Rig,
    _scalar_force,
    calibration_run,
    run_rig,
    simulate,
)
from joints.rig.drives import BandLimitedRandom, Chirp, RampedSine, Sine

M, K = 2.0, 9553.0          # the paper's article: 2 kg, ~11 Hz


def _sdof(k: float, c: float, m: float = M) -> tuple[float, float, float]:
    wn = math.sqrt(k / m)
    zeta = c / (2.0 * math.sqrt(k * m))
    return wn, zeta, wn * math.sqrt(1.0 - zeta**2)


# --- the rig noun ---------------------------------------------------------------------
def test_default_rig_is_the_papers_article():
    rig = Rig()
    assert rig.mass == PAPER_MASS
    assert rig.natural_frequency == pytest.approx(PAPER_FN, rel=1e-12)
    heavier = Rig(mass=3.0)           # flexure retuned to 11 Hz for that mass
    assert heavier.natural_frequency == pytest.approx(PAPER_FN, rel=1e-12)
    assert Rig(elements=()).terms == ()


def test_truth_surface_combines_only_exact_sums():
    rig = Rig().attach(Flexure(k=100.0, c=1.0), Friction(fc=4.0, v_slip=0.05),
                       LVTFriction(fc=0.5, v_slip=0.01), CubicSpring(k3=1e9),
                       Bumpers(gap=1e-3, k=1e5, c=10.0), AirDashpot(k_air=2000.0, c=6.0))
    s = rig.surface
    assert s.types() == ["linear", "cubic", "coulomb", "coulomb", "deadband"]
    lin = s.terms[s.find("linear")[0]]
    assert lin.k == pytest.approx(M * (2 * math.pi * PAPER_FN) ** 2 + 100.0)
    assert lin.c == 1.0
    assert [t.fc for t in s.terms if isinstance(t, Coulomb)] == [4.0, 0.5]
    # equal ramps add into one Coulomb term; the dashpot is not in the surface
    same = Rig().attach(Friction(fc=4.0, v_slip=0.05), LVTFriction(fc=0.5, v_slip=0.05))
    assert same.surface.types() == ["linear", "coulomb"]
    assert rig.dashpots == (AirDashpot(k_air=2000.0, c=6.0),)


@pytest.mark.parametrize("make, word", [
    (lambda: Rig(mass=-1.0), "mass"),
    (lambda: Rig(elements=("spring",)), "element 0"),
    (lambda: Flexure(k=0.0), "k"),
    (lambda: Friction(fc=-1.0, v_slip=0.01), "fc"),
    (lambda: Bumpers(gap=-1e-3, k=1e5, c=1.0), "gap"),
    (lambda: AirDashpot(k_air=1000.0, c=0.0), "c"),
])
def test_bad_elements_name_the_argument(make, word):
    with pytest.raises(InputError, match=word):
        make()


def test_bad_run_arguments_name_the_argument():
    exc = Sine(1.0, 5.0)
    with pytest.raises(InputError, match="fs"):
        run_rig(Rig(), exc, None, fs=0.0, duration=1.0, seed=0)
    with pytest.raises(InputError, match="duration"):
        run_rig(Rig(), exc, None, fs=100.0, duration=-1.0, seed=0)
    with pytest.raises(InputError, match="oversample"):
        run_rig(Rig(), exc, None, fs=100.0, duration=1.0, seed=0, oversample=0)
    with pytest.raises(InputError, match="method"):
        run_rig(Rig(), exc, None, fs=100.0, duration=1.0, seed=0, method="euler")
    with pytest.raises(InputError, match="excitation"):
        run_rig(Rig(), lambda t: t, None, fs=100.0, duration=1.0, seed=0)
    with pytest.raises(InputError, match="rng"):       # noise without a seed
        run_rig(Rig(), exc, paper_instruments(seed=0), fs=1000.0, duration=1.0, seed=None)


def test_divergence_is_a_numerical_error():
    unstable = Rig(elements=(Linear(k=-1e6),))      # a negative spring: exponential runaway
    with pytest.raises(NumericalError, match="diverged"):
        simulate(unstable, Sine(1.0, 5.0), 10.0, 1e-3, x0=1e-3)


# --- closed forms ---------------------------------------------------------------------
@pytest.mark.parametrize("method", ["auto", "rk4"])
def test_linear_rig_under_sine_matches_closed_form(method):
    """x = x_p + transient from rest (damped SDOF, sine switched on at t = 0)."""
    c, amp, f = 6.0, 10.0, 20.0
    wn, zeta, wd = _sdof(K, c)
    w = 2 * math.pi * f
    X = amp / math.hypot(K - M * w**2, c * w)
    phi = math.atan2(c * w, K - M * w**2)
    rig = Rig(mass=M, elements=(Flexure(k=K, c=c),))
    run = run_rig(rig, Sine(amp, f), None, fs=5000.0, duration=5.0, seed=None, method=method)
    t = run.truth.t
    c1 = X * math.sin(phi)
    c2 = (zeta * wn * c1 - X * w * math.cos(phi)) / wd
    env = np.exp(-zeta * wn * t)
    x = X * np.sin(w * t - phi) + env * (c1 * np.cos(wd * t) + c2 * np.sin(wd * t))
    v = X * w * np.cos(w * t - phi) + env * ((wd * c2 - zeta * wn * c1) * np.cos(wd * t)
                                             - (wd * c1 + zeta * wn * c2) * np.sin(wd * t))
    assert run.truth.method == ("exact" if method == "auto" else "rk4")
    assert np.max(np.abs(run.truth.x - x)) <= tol.RIG_CLOSED_FORM_REL * np.max(np.abs(x))
    assert np.max(np.abs(run.truth.v - v)) <= tol.RIG_CLOSED_FORM_REL * np.max(np.abs(v))
    # ideal instruments: the record is the truth
    np.testing.assert_allclose(run.record.x, run.truth.x, rtol=0, atol=1e-15)
    np.testing.assert_array_equal(run.record.force, run.truth.force)


@pytest.mark.parametrize("method", ["auto", "rk4"])
def test_free_decay_of_linear_rig(method):
    c, x0 = 3.0, 1e-3
    wn, zeta, wd = _sdof(K, c)
    rig = Rig(mass=M, elements=(Flexure(k=K, c=c),))
    mo = simulate(rig, Sine(0.0, 1.0), 10.0, 2e-4, x0=x0, method=method)
    x = np.exp(-zeta * wn * mo.t) * (x0 * np.cos(wd * mo.t) + zeta * wn * x0 / wd * np.sin(wd * mo.t))
    assert np.max(np.abs(mo.x - x)) <= tol.RIG_CLOSED_FORM_REL * x0


def test_coulomb_free_decay_loses_4fc_over_k_per_cycle():
    fc = 2.0
    rig = Rig(mass=M, elements=(Flexure(k=K), Friction(fc=fc, v_slip=1e-3)))
    mo = simulate(rig, Sine(0.0, 1.0), 0.8, 2e-5, x0=5e-3)
    up = np.nonzero((mo.v[:-1] > 0) & (mo.v[1:] <= 0))[0]       # maxima of x
    peaks = np.array([mo.x[j - 2:j + 3].max() for j in up])
    assert peaks.size >= 4
    loss = -np.diff(peaks)
    np.testing.assert_allclose(loss, 4 * fc / K, rtol=tol.RIG_COULOMB_DECAY_REL)
    # it stops inside the band where the spring cannot beat friction
    assert abs(mo.x[-1]) <= fc / K * (1 + 1e-6)


@pytest.mark.parametrize("f", [5.0, 20.0, 50.0])
def test_air_dashpot_equivalent_stiffness_and_damping(f):
    """Steady state at f: the dashpot force is k_eff x + c_eff v with the closed form."""
    d = AirDashpot(k_air=2000.0, c=6.0)
    rig = Rig(mass=M, elements=(Flexure(k=K, c=2.0), d))
    run = run_rig(rig, Sine(10.0, f), None, fs=5000.0, duration=20.0, seed=None)
    tr = run.truth
    n_per = int(round(5000.0 / f))
    tail = slice(tr.t.size - 20 * n_per, None)                   # 20 whole periods
    A = np.column_stack([tr.x[tail], tr.v[tail]])
    (k_fit, c_fit), *_ = np.linalg.lstsq(A, tr.dashpot_force[tail], rcond=None)
    wt2 = (2 * math.pi * f * d.tau) ** 2
    k_eff, c_eff = d.k_air * wt2 / (1 + wt2), d.c / (1 + wt2)
    assert d.equivalent(f) == pytest.approx((k_eff, c_eff), rel=1e-14)
    assert k_fit == pytest.approx(k_eff, rel=tol.RIG_DASHPOT_EQ_REL)
    assert c_fit == pytest.approx(c_eff, rel=tol.RIG_DASHPOT_EQ_REL)
    # the truth's equivalent surface is what a planar fit at f should see
    eq = tr.dashpot_equivalent()
    assert (eq.k, eq.c) == pytest.approx((k_eff, c_eff), rel=1e-14)
    lin = tr.effective_surface.terms[0]
    assert (lin.k, lin.c) == pytest.approx((K + k_eff, 2.0 + c_eff), rel=1e-14)


def test_stiffness_rises_with_frequency_like_table_2():
    d = AirDashpot(k_air=2000.0, c=6.0)
    ks, cs = zip(*(d.equivalent(f) for f in (5.0, 20.0, 50.0)), strict=True)
    assert ks[0] < ks[1] < ks[2] < d.k_air
    assert cs[0] > cs[1] > cs[2]
    assert d.equivalent(0.0) == (0.0, d.c)


# --- integration accuracy -------------------------------------------------------------
NONLINEAR = Rig().attach(Friction(fc=5.0, v_slip=0.02), Bumpers(gap=1.5e-3, k=1e5, c=20.0),
                         CubicSpring(k3=2e9), AirDashpot(k_air=2000.0, c=6.0),
                         LVTFriction(fc=0.5, v_slip=5e-3))


def test_rk4_with_event_location_converges_at_fourth_order():
    exc = RampedSine(40.0, 20.0, ramp_period=1.0)
    h = 1e-4
    ref = simulate(NONLINEAR, exc, 1.5, h / 16)
    errs = []
    for n in (1, 2, 4):
        mo = simulate(NONLINEAR, exc, 1.5, h / n)
        errs.append(np.max(np.abs(mo.x - ref.x[:: 16 // n])) / np.max(np.abs(ref.x)))
    assert np.max(np.abs(ref.x)) > 1.6e-3                       # the bumpers were hit
    assert errs[0] <= tol.RIG_RK4_ERR_AT_1E4
    assert errs[0] / errs[1] >= tol.RIG_RK4_MIN_GAIN_2X
    assert errs[1] / errs[2] >= tol.RIG_RK4_MIN_GAIN_2X


def test_exact_linear_path_agrees_with_rk4():
    rig = Rig().attach(AirDashpot(k_air=2000.0, c=6.0), Constant(f0=1.5))
    exc = RampedSine(40.0, 20.0)
    a = simulate(rig, exc, 3.0, 2e-4)
    b = simulate(rig, exc, 3.0, 2e-4, method="rk4")
    assert (a.method, b.method) == ("exact", "rk4")
    assert np.max(np.abs(a.x - b.x)) <= tol.RIG_EXACT_VS_RK4_REL * np.max(np.abs(a.x))
    free = Rig(mass=1.0, elements=())
    noise = BandLimitedRandom(5.0, 2.0, 200.0, 4.0, seed=3)
    c = simulate(free, noise, 4.0, 1e-4, v0=0.01)
    d = simulate(free, noise, 4.0, 1e-4, v0=0.01, method="rk4")
    assert c.method == "exact"
    assert np.max(np.abs(c.x - d.x)) <= tol.RIG_EXACT_VS_RK4_REL * np.max(np.abs(c.x))


def test_step_is_refined_when_the_trajectory_needs_it():
    stiff = Rig().attach(CubicSpring(k3=4e10))      # stiffness grows with amplitude
    run = run_rig(stiff, RampedSine(200.0, 20.0), None, fs=1000.0, duration=1.0, seed=None)
    assert run.truth.oversample > 1
    assert run.truth.step_rate <= tol.RIG_STEP_RATE_MAX


@settings(max_examples=200, deadline=None)
@given(x=st.floats(-5e-3, 5e-3), v=st.floats(-0.5, 0.5))
def test_scalar_force_of_the_integrator_is_the_terms_force(x, v):
    terms = (Linear(k=9553.0, c=1.5), Cubic(k3=2e9), Coulomb(fc=5.0, v_slip=0.02),
             Coulomb(fc=0.5, v_slip=0.0), Deadband(gap=1e-3, k=1e5, c=20.0),
             QuadraticDamping(c2=3.0), Constant(f0=0.7))
    force, force_at = _scalar_force(terms)
    ref = float(Surface(terms).force(x, v))
    assert force(x, v) == pytest.approx(ref, rel=tol.RIG_SCALAR_FORCE_REL, abs=1e-12)
    assert force_at(x, v, x, v) == pytest.approx(ref, rel=tol.RIG_SCALAR_FORCE_REL, abs=1e-12)


# --- outputs --------------------------------------------------------------------------
def test_truth_is_consistent():
    run = run_rig(NONLINEAR, RampedSine(40.0, 20.0), paper_instruments(seed=1), fs=2000.0,
                  duration=3.0, seed=5)
    tr, rec = run.truth, run.record
    np.testing.assert_allclose(tr.joint_force, tr.force - tr.mass * tr.a, rtol=0, atol=1e-9)
    np.testing.assert_allclose(tr.joint_force, tr.surface.force(tr.x, tr.v) + tr.dashpot_force,
                               rtol=0, atol=1e-9)
    assert tr.fc_total == 5.5
    assert rec.meta["drive_frequency"] == 20.0 and rec.meta["fs"] == 2000.0
    assert rec.meta["kind"] == "test" and rec.meta["excitation"]["type"] == "ramped_sine"
    assert tr.delays == paper_instruments(seed=1).total_delays
    assert tr.gains["x"] == 1.0 and set(tr.drift) == {"a"}
    assert rec.n == tr.t.size == 6000
    np.testing.assert_array_equal(rec.t, np.arange(6000) / 2000.0)


def test_measured_channels_are_the_truth_delayed():
    """Through delays and Bessel filters (no noise): record(t) = truth(t - total delay)."""
    inst = paper_instruments(seed=2, noise_rel=0.0, accel_drift=None, gain_error=0.0)
    run = run_rig(Rig(), RampedSine(20.0, 5.0), inst, fs=5000.0, duration=4.0, seed=None)
    tr = run.truth
    inner = slice(100, -100)
    for name in ("force", "x", "v", "a"):
        true = getattr(tr, name)
        delayed = CubicSpline(tr.t, true)(tr.t[inner] - tr.delays[name])
        err = np.max(np.abs(getattr(run.record, name)[inner] - delayed))
        assert err <= tol.RIG_CHAIN_5HZ_REL * np.max(np.abs(true)), name


def test_seeds_reproduce_and_differ():
    inst = paper_instruments(seed=4)
    exc = RampedSine(20.0, 20.0)
    a = run_rig(Rig(), exc, inst, fs=1000.0, duration=1.0, seed=11)
    b = run_rig(Rig(), exc, inst, fs=1000.0, duration=1.0, seed=11)
    c = run_rig(Rig(), exc, inst, fs=1000.0, duration=1.0, seed=12)
    np.testing.assert_array_equal(a.record.a, b.record.a)
    assert not np.array_equal(a.record.a, c.record.a)
    np.testing.assert_array_equal(a.truth.x, c.truth.x)           # noise only


def test_calibration_run_shares_the_instruments():
    inst = paper_instruments(seed=6)
    cal = calibration_run(inst, fs=2000.0, duration=4.0, seed=3)
    run = run_rig(Rig(), RampedSine(20.0, 20.0), inst, fs=2000.0, duration=1.0, seed=3)
    tr = cal.truth
    assert tr.delays == run.truth.delays and tr.gains == run.truth.gains
    assert cal.record.meta["kind"] == "calibration" and cal.record.meta["proof_mass"] == 1.0
    np.testing.assert_allclose(tr.force, 1.0 * tr.a, rtol=0, atol=1e-9)   # F = M0 a, free
    # the free mass stays put: zero mean velocity and position over the record
    assert abs(np.mean(tr.v)) <= 1e-9 and abs(np.mean(tr.x)) <= 1e-9
    assert np.max(np.abs(tr.x)) < 0.05
    soft = calibration_run(None, fs=1000.0, duration=2.0, seed=3, proof_mass=0.5,
                           suspension_hz=1.0)
    k_s = 0.5 * (2 * math.pi) ** 2
    np.testing.assert_allclose(soft.truth.force, 0.5 * soft.truth.a + k_s * soft.truth.x,
                               rtol=0, atol=1e-9)


# --- excitations ----------------------------------------------------------------------
def test_ramped_sine_spirals_and_fills_the_state_plane():
    exc = RampedSine(20.0, 5.0)
    assert exc.ramp_period * exc.frequency % 1 == pytest.approx(0.618, abs=1e-3)
    t = np.linspace(0, 3 * exc.ramp_period, 10001)
    e = exc.envelope_at(t)
    assert e.min() == 0.0 and e.max() == pytest.approx(1.0, abs=1e-6)
    assert np.all(np.abs(exc(t)) <= 20.0 * e + 1e-12)
    assert float(exc(-1.0)) == 0.0
    run = run_rig(Rig(), exc, None, fs=1000.0, duration=20.0, seed=None)
    x, v = run.truth.x, run.truth.v
    X, V = np.abs(x).max(), np.abs(v).max()
    edges_x, edges_v = np.linspace(-X, X, 21), np.linspace(-V, V, 21)
    counts, _, _ = np.histogram2d(x, v, [edges_x, edges_v])
    cx, cv = 0.5 * (edges_x[1:] + edges_x[:-1]), 0.5 * (edges_v[1:] + edges_v[:-1])
    inside = (cx[:, None] / X) ** 2 + (cv[None, :] / V) ** 2 < 0.9
    assert np.mean(counts[inside] > 0) >= tol.RIG_COVERAGE_MIN


def test_triangle_envelope_ramps_linearly():
    exc = RampedSine(1.0, 10.0, ramp_period=2.0, envelope="triangle")
    np.testing.assert_allclose(exc.envelope_at([0.0, 0.5, 1.0, 1.5, 2.0]),
                               [0.0, 0.5, 1.0, 0.5, 0.0], atol=1e-12)
    with pytest.raises(InputError, match="envelope"):
        RampedSine(1.0, 10.0, envelope="box")
    with pytest.raises(InputError, match="ramp_period"):
        RampedSine(1.0, 10.0, ramp_period=0.1)


def test_chirp_sweeps_between_its_frequencies():
    exc = Chirp(2.0, 5.0, 50.0, 10.0, taper=0.5)
    t, f = exc.sample(fs=10000.0, duration=12.0)
    assert np.all(f[t > 10.0] == 0.0) and f[0] == 0.0
    assert np.max(np.abs(f)) <= 2.0
    up = np.nonzero((f[:-1] <= 0) & (f[1:] > 0) & (t[:-1] > 1.0) & (t[:-1] < 9.0))[0]
    tz = t[up]
    f_meas = 1.0 / np.diff(tz)
    f_true = exc.instantaneous_frequency(0.5 * (tz[1:] + tz[:-1]))
    np.testing.assert_allclose(f_meas, f_true, rtol=0.01)
    log = Chirp(1.0, 1.0, 100.0, 4.0, method="logarithmic")
    assert log.instantaneous_frequency(2.0) == pytest.approx(10.0)
    assert log.max_frequency == 100.0


def test_band_limited_random_is_seeded_band_limited_and_periodic():
    exc = BandLimitedRandom(rms=3.0, f_lo=10.0, f_hi=100.0, duration=4.0, seed=9)
    t, f = exc.sample(fs=1000.0, duration=4.0)
    assert np.sqrt(np.mean(f**2)) == pytest.approx(3.0, rel=1e-4)
    spec = np.abs(np.fft.rfft(f)) ** 2
    freq = np.fft.rfftfreq(f.size, 1e-3)
    out = (freq < 10.0) | (freq > 100.0)
    assert np.sum(spec[out]) <= 1e-8 * np.sum(spec)
    np.testing.assert_allclose(exc(t + 4.0), f, rtol=0, atol=1e-9)   # periodic
    np.testing.assert_array_equal(BandLimitedRandom(3.0, 10.0, 100.0, 4.0, seed=9)(t), f)
    assert not np.allclose(BandLimitedRandom(3.0, 10.0, 100.0, 4.0, seed=10)(t), f)
    with pytest.raises(InputError, match="f_lo < f_hi"):
        BandLimitedRandom(1.0, 100.0, 10.0, 4.0, seed=1)
    with pytest.raises(InputError, match="seed"):
        BandLimitedRandom(1.0, 1.0, 10.0, 4.0, seed=1.5)


def test_ideal_and_channel_instruments_in_a_run():
    """A pure delay on x alone shifts x only (the rig's motion seen at t - delay)."""
    inst = Instruments(x=Channel(delay=3.3e-4))
    run = run_rig(Rig(), Sine(10.0, 5.0), inst, fs=1000.0, duration=2.0, seed=None)
    tr = run.truth
    assert tr.pre_roll >= 3.3e-4
    ref = simulate(Rig(), Sine(10.0, 5.0), 2.0, 1e-5)
    x_late = CubicSpline(ref.t, ref.x)(np.maximum(tr.t - 3.3e-4, 0.0))
    np.testing.assert_allclose(run.record.x, x_late, rtol=0,
                               atol=tol.RIG_BETWEEN_STEPS_REL * np.abs(tr.x).max())
    np.testing.assert_allclose(run.record.v, tr.v, rtol=0, atol=1e-12 * np.abs(tr.v).max())
