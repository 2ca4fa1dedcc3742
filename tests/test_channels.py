"""Derived channels: zero-phase derivatives, drift-free integrals, accelerometer drift removal."""

from __future__ import annotations

import numpy as np
import pytest
from closeness import (
    CHAN_DERIV_PHASE_RAD,
    CHAN_DRIFT_EDGE_REL,
    CHAN_DRIFT_INSIDE_REL,
    CHAN_INT_DRIFT_V_REL,
    CHAN_INT_DRIFT_X_REL,
    CHAN_INT_V_REL,
    CHAN_INT_X_REL,
    CHAN_PERIODIC_REL,
    CHAN_POLY_EXACT_REL,
)
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.signal import savgol_coeffs

from joints.errors import InputError
from joints.io.record import BoomRecord, Record
from joints.measure.channels import (
    _savgol_centre,
    complete,
    differentiate,
    dominant_frequency,
    estimate_drift,
    integrate,
    integration_margin,
    remove_drift,
    savgol_design,
    uniform_dt,
)

FS = 5000.0
DT = 1.0 / FS


def _phase_of(y: np.ndarray, t: np.ndarray, w: float, phase: float) -> float:
    """Phase of y relative to cos(w t + phase), by least squares on [cos, sin]."""
    basis = np.column_stack([np.cos(w * t + phase), -np.sin(w * t + phase)])
    c, *_ = np.linalg.lstsq(basis, y, rcond=None)
    return float(np.arctan2(c[1], c[0]))


# ----------------------------------------------------------------------------- derivatives

@pytest.mark.parametrize("f0", [5.0, 50.0, 400.0])
def test_derivative_of_sine_within_design_error_and_zero_phase(f0):
    t = np.arange(20000) * DT
    w = 2 * np.pi * f0
    x = np.sin(w * t + 0.3)
    f_max = 500.0
    tol = 1e-3
    stencil = savgol_design(DT, f_max, 1, tol)
    v = differentiate(x, DT, f_max=f_max, tol=tol)
    a = differentiate(x, DT, 2, f_max=f_max, tol=tol)
    m = stencil.window
    err_v = np.abs(v - w * np.cos(w * t + 0.3))[m:-m].max() / w
    err_a = np.abs(a + w ** 2 * x)[m:-m].max() / w ** 2
    assert err_v <= tol and err_a <= tol
    inside = slice(m, -m)
    assert abs(_phase_of(v[inside], t[inside], w, 0.3)) < CHAN_DERIV_PHASE_RAD
    assert abs(_phase_of(-a[inside], t[inside], w, 0.3 - np.pi / 2)) < CHAN_DERIV_PHASE_RAD


def test_derivative_stencil_error_matches_a_sine_at_f_max():
    # the reported design error is what a sine at f_max actually suffers inside the record
    f_max = 300.0
    s = savgol_design(DT, f_max, 1, 1e-4)
    t = np.arange(10000) * DT
    w = 2 * np.pi * f_max
    v = differentiate(np.sin(w * t), DT, f_max=f_max, tol=1e-4)
    m = s.window
    amp = np.abs(v[m:-m] / w).max()
    assert abs(amp - 1) <= s.error * 1.001 + 1e-9
    assert s.error <= 1e-4


@given(f_rel=st.floats(0.002, 0.1), tol=st.sampled_from([1e-2, 1e-3, 1e-4]),
       deriv=st.sampled_from([1, 2]))
@settings(max_examples=25, deadline=None)
def test_savgol_design_meets_its_tolerance(f_rel, tol, deriv):
    s = savgol_design(DT, f_rel * FS, deriv, tol)
    assert s.error <= tol and s.window % 2 == 1 and s.window > s.polyorder
    # a one-step wider window of the same order must break the tolerance (else it was wider)
    from joints.measure.channels import SAVGOL_MAX_WINDOW, _stencil_error
    if s.window + 2 <= SAVGOL_MAX_WINDOW:
        assert _stencil_error(s.window + 2, s.polyorder, deriv, DT, s.f_max) > tol


def test_savgol_design_says_when_the_bandwidth_cannot_be_met():
    with pytest.raises(InputError, match="too close to fs/2"):
        savgol_design(DT, 0.2 * FS, 1, 1e-4)


@pytest.mark.parametrize("window,order,deriv", [(5, 2, 1), (11, 4, 1), (13, 8, 2), (21, 4, 2)])
def test_centre_stencil_equals_scipy_where_scipy_is_accurate(window, order, deriv):
    np.testing.assert_allclose(_savgol_centre(window, order, deriv, 1e-3),
                               savgol_coeffs(window, order, deriv=deriv, delta=1e-3, use="dot"),
                               rtol=1e-9, atol=1e-9 * np.abs(savgol_coeffs(
                                   window, order, deriv=deriv, delta=1e-3)).max())


@pytest.mark.parametrize("f_max", [500.0, 20.0])
def test_derivative_of_polynomial_is_exact_to_the_ends(f_max):
    # a Savitzky-Golay stencil differentiates polynomials up to its order exactly, and so do
    # the end-window fits: no end error on a quadratic
    t = np.arange(3000) * DT
    x = 0.3 - 2.0 * t + 5.0 * t ** 2
    v = differentiate(x, DT, f_max=f_max)
    a = differentiate(x, DT, 2, f_max=f_max)
    np.testing.assert_allclose(v, -2.0 + 10.0 * t, rtol=0, atol=CHAN_POLY_EXACT_REL * 10)
    np.testing.assert_allclose(a, 10.0, rtol=CHAN_POLY_EXACT_REL)


def test_derivative_of_columns_is_per_column():
    t = np.arange(2000) * DT
    y = np.column_stack([np.sin(30 * t), 3 * np.cos(50 * t)])
    d = differentiate(y, DT)
    # FFT-based convolution: equal to rounding of the largest value (~150)
    np.testing.assert_allclose(d[:, 0], differentiate(y[:, 0], DT), rtol=0, atol=1e-9)
    np.testing.assert_allclose(d[:, 1], differentiate(y[:, 1], DT), rtol=0, atol=1e-9)


def test_periodic_method_is_exact_on_whole_periods():
    n = 4096
    t = np.arange(n) * DT
    period = n * DT
    w1, w3 = 2 * np.pi * 7 / period, 2 * np.pi * 31 / period
    x = np.sin(w1 * t) + 0.2 * np.cos(w3 * t)
    v = w1 * np.cos(w1 * t) - 0.2 * w3 * np.sin(w3 * t)
    np.testing.assert_allclose(differentiate(x, DT, method="periodic"), v,
                               atol=CHAN_PERIODIC_REL * w3)
    np.testing.assert_allclose(integrate(v, DT, method="periodic"), x, atol=CHAN_PERIODIC_REL)


# ----------------------------------------------------------------------------- integrals

def _sine_record(f0: float, cycles: float):
    n = int(round(cycles / f0 * FS))
    t = np.arange(n) * DT
    w = 2 * np.pi * f0
    a = np.sin(w * t + 0.3)
    return t, w, a, -np.cos(w * t + 0.3) / w, -np.sin(w * t + 0.3) / w ** 2


@pytest.mark.parametrize("cycles", [60.2, 200.7])
def test_integral_of_sine(cycles):
    t, w, a, v, x = _sine_record(20.0, cycles)
    f_low = 5.0
    m = integration_margin(f_low, DT)
    vi = integrate(a, DT, f_low=f_low)
    xi = integrate(a, DT, 2, f_low=f_low)
    assert np.abs(vi - v)[m:-m].max() * w < CHAN_INT_V_REL
    assert np.abs(xi - x)[m:-m].max() * w ** 2 < CHAN_INT_X_REL
    inside = slice(m, -m)
    assert abs(_phase_of(-vi[inside], t[inside], w, 0.3)) < 10 * CHAN_INT_V_REL


def test_integral_of_drifting_acceleration_does_not_drift():
    t, w, a, v, x = _sine_record(20.0, 60.2)
    drift = 0.01 * (1 + 0.5 * t + 2 * (1 - np.exp(-t / 0.3)))  # of an amplitude of 1
    f_low = 5.0
    m = integration_margin(f_low, DT)
    vi = integrate(a + drift, DT, f_low=f_low)
    xi = integrate(a + drift, DT, 2, f_low=f_low)
    assert np.abs(vi - v)[m:-m].max() * w < CHAN_INT_DRIFT_V_REL
    assert np.abs(xi - x)[m:-m].max() * w ** 2 < CHAN_INT_DRIFT_X_REL
    # the naive integral of the same signal runs away: the drift handling is what works
    naive = np.cumsum(a + drift) * DT
    assert np.abs(naive - naive.mean() - v).max() * w > 100 * CHAN_INT_DRIFT_V_REL


def test_integrate_needs_f_low_and_a_long_enough_record():
    a = np.sin(np.arange(1000) * DT * 100)
    with pytest.raises(InputError, match="f_low"):
        integrate(a, DT)
    with pytest.raises(InputError, match="too low"):
        integrate(a, DT, f_low=1.0)  # 0.2 s of record


# ----------------------------------------------------------------------------- drift

def _drifting_rig(rng, f0=11.0, seconds=30.0, fs=2000.0):
    dt = 1 / fs
    t = np.arange(int(seconds * fs)) * dt
    w = 2 * np.pi * f0
    x = 0.002 * np.sin(w * t + 0.7)
    v = 0.002 * w * np.cos(w * t + 0.7)
    a = -w * w * x
    drift = 0.05 * (1 + 0.02 * t) + 0.1 * (1 - np.exp(-t / 4.0))
    noisy = {name: sig + 0.005 * np.std(sig) * rng.standard_normal(t.size)
             for name, sig in (("x", x), ("v", v), ("a", a + drift))}
    return t, dt, x, v, a, drift, noisy


@pytest.mark.parametrize("ref", ["x", "v"])
def test_remove_drift_recovers_offset_slope_and_warm_up(rng, ref):
    t, dt, x, v, a, drift, m = _drifting_rig(rng)
    rec = Record(t=t, force=np.zeros_like(t), a=m["a"], **{ref: m[ref]})
    out = remove_drift(rec)
    est = m["a"] - out.a
    amp = np.abs(a).max()
    assert out.meta["drift"]["reference"] == ref
    assert np.abs(est - drift).max() < CHAN_DRIFT_EDGE_REL * amp
    inside = slice(int(2 / dt), -int(2 / dt))
    assert np.abs(est - drift)[inside].max() < CHAN_DRIFT_INSIDE_REL * amp
    # the drift really was large against the tolerance: the test can fail
    assert np.abs(drift).max() > 10 * CHAN_DRIFT_INSIDE_REL * amp


def test_estimate_drift_without_reference_is_the_slow_part(rng):
    t, dt, x, v, a, drift, m = _drifting_rig(rng)
    est = estimate_drift(m["a"], dt, f_cut=11.0 / 4)
    inside = slice(int(2 / dt), -int(2 / dt))
    assert np.abs(est - drift)[inside].max() < CHAN_DRIFT_INSIDE_REL * np.abs(a).max()


def test_remove_drift_on_boom_record_per_node(rng):
    t, dt, x, v, a, drift, m = _drifting_rig(rng, seconds=10.0)
    rec = BoomRecord(t=t, x=np.column_stack([m["x"], 2 * m["x"]]),
                     a=np.column_stack([m["a"], 2 * m["a"]]))
    out = remove_drift(rec)
    est = rec.a - out.a
    inside = slice(int(2 / dt), -int(2 / dt))
    amp = np.abs(a).max()
    assert np.abs(est[:, 0] - drift)[inside].max() < CHAN_DRIFT_INSIDE_REL * amp
    assert np.abs(est[:, 1] - 2 * drift)[inside].max() < 2 * CHAN_DRIFT_INSIDE_REL * amp


def test_remove_drift_needs_acceleration():
    t = np.arange(100) * DT
    with pytest.raises(InputError, match="no acceleration"):
        remove_drift(Record(t=t, force=t, x=t))


# ----------------------------------------------------------------------------- complete

@pytest.mark.parametrize("given_", [("x",), ("v",), ("a",), ("x", "a"), ("v", "a"), ("x", "v")])
def test_complete_fills_missing_channels(given_):
    f0, cycles = 20.0, 80.3
    t, w, a, v, x = _sine_record(f0, cycles)
    truth = {"x": x, "v": v, "a": a}
    rec = Record(t=t, force=np.zeros_like(t), **{c: truth[c] for c in given_})
    out = complete(rec, f_low=5.0)
    start = out.meta.get("trimmed_samples", [0, 0])[0]
    idx = np.arange(out.n) + start
    integrated = any("integral" in s for s in out.meta["derived"].values())
    assert set(out.meta["derived"]) == {"x", "v", "a"} - set(given_)
    assert integrated == (start > 0)
    for c in ("x", "v", "a"):
        scale = np.abs(truth[c]).max()
        tol = (CHAN_INT_X_REL if integrated else 1e-3)
        assert np.abs(getattr(out, c) - truth[c][idx]).max() < tol * scale, c
        if c in given_:
            np.testing.assert_array_equal(getattr(out, c), truth[c][idx])
    np.testing.assert_array_equal(out.t, t[idx])


def test_complete_keeps_a_full_record_and_works_on_booms():
    t, w, a, v, x = _sine_record(20.0, 20.0)
    full = Record(t=t, force=t, x=x, v=v, a=a)
    assert complete(full) is full
    boom = complete(BoomRecord(t=t, x=np.column_stack([x, -x])))
    np.testing.assert_allclose(boom.v[:, 1], -v, atol=1e-3 * np.abs(v).max())
    assert boom.a.shape == (t.size, 2)


def test_uniform_dt_names_the_bad_row():
    t = np.arange(20) * 0.01
    t[7] += 0.004
    with pytest.raises(InputError, match="row 8"):
        uniform_dt(t, "r.csv")
    assert uniform_dt(np.arange(5) * 0.5) == 0.5


def test_dominant_frequency():
    t = np.arange(20000) * DT
    y = np.sin(2 * np.pi * 13.3 * t) + 0.3 * np.sin(2 * np.pi * 40 * t) + 0.5 + t
    assert abs(dominant_frequency(y, DT) - 13.3) < 0.05


def test_bad_arguments():
    y = np.sin(np.arange(100) * 0.1)
    with pytest.raises(InputError, match="dt"):
        differentiate(y, -1.0)
    with pytest.raises(InputError, match="order"):
        differentiate(y, DT, 3)
    with pytest.raises(InputError, match="method"):
        differentiate(y, DT, method="magic")
    with pytest.raises(InputError, match="f_max"):
        differentiate(y, DT, f_max=FS)
    with pytest.raises(InputError, match="NaN"):
        differentiate(np.full(10, np.nan), DT)


def test_band_derivatives_match_the_stencils_on_the_lowpass():
    from closeness import CHAN_BAND_D1_REL, CHAN_BAND_D2_REL

    from joints.measure.channels import band_derivatives, differentiate, lowpass

    dt, n, e = 2e-4, 100_003, 2000   # a slow length: the transforms are padded
    t = np.arange(n) * dt
    x = (3e-3 * np.sin(np.pi * t / 4.12) ** 2 * np.sin(2 * np.pi * 5 * t) + 1e-4 * t
         + 1e-5 * np.random.default_rng(1).normal(size=n))
    xs = lowpass(x, dt, 20.0, single=True)
    d1, d2, slope = band_derivatives(x, dt, 20.0, 40.0, e, n - e)
    for got, k, tol in ((d1 + slope, 1, CHAN_BAND_D1_REL), (d2, 2, CHAN_BAND_D2_REL)):
        ref = differentiate(xs, dt, k, f_max=40.0)[e:n - e]
        assert np.abs(got - ref).max() < tol * np.sqrt(np.mean(ref ** 2))
    with pytest.raises(InputError, match="half-window"):
        band_derivatives(x, dt, 20.0, 40.0, 10, n - 10)


@pytest.mark.parametrize("n", [50, 1001, 65_537, 300_001])
def test_channel_band_welch_is_scipys(n):
    from closeness import CHAN_WELCH_REL
    from scipy.signal import welch

    from joints.measure.differentiators import _welch_psd

    dt = 2e-4
    t = np.arange(n) * dt
    y = np.sin(2 * np.pi * 5 * t) + 0.3 * t + 1e-3 * np.random.default_rng(2).normal(size=n)
    nper = min(n, 1 << max(6, min(12, int(np.floor(np.log2(max(n // 8, 64)))))))
    f0, p0 = welch(y, fs=1 / dt, window="hann", nperseg=nper, noverlap=nper // 2,
                   detrend="linear")
    f1, p1 = _welch_psd(y, dt)
    np.testing.assert_array_equal(f0, f1)
    assert np.abs(p1 - p0).max() <= CHAN_WELCH_REL * p0.max()
