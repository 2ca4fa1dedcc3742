"""Instrument models: noise level, exact delays, the Bessel anti-alias filter, gains, drift,
quantisation, seeds, and the paper-like preset."""

from __future__ import annotations

import math

import closeness as tol
import numpy as np
import pytest

from joints.errors import InputError
from joints.measure.instruments import (
    CHANNELS,
    PAPER_ACCEL_DRIFT,
    BesselFilter,
    Channel,
    Drift,
    Instruments,
    Quantizer,
    filter_signal,
    measure,
    measure_all,
    paper_instruments,
)

FS = 5000.0
T = np.arange(100_000) / FS


def sine(f: float, amp: float = 1.0):
    return lambda u: amp * np.sin(2 * np.pi * f * np.asarray(u))


def test_absolute_noise_has_the_requested_rms(rng):
    m = measure(Channel(noise_rms=0.03), sine(7.0), T, rng)
    assert m.noise_std == 0.03
    assert np.std(m.y - m.clean) == pytest.approx(0.03, rel=tol.INSTR_NOISE_REL)
    np.testing.assert_allclose(m.clean, np.sin(2 * np.pi * 7.0 * T), rtol=0, atol=1e-15)


def test_relative_noise_is_a_fraction_of_the_channel_rms(rng):
    """The paper-like setting: 0.5 % of the channel's RMS (its standard deviation)."""
    amp = 4.0
    m = measure(Channel(noise_rel=0.005, gain=1.5), sine(11.0, amp), T, rng)
    rms = 1.5 * amp / math.sqrt(2.0)
    assert m.noise_std == pytest.approx(0.005 * rms, rel=1e-3)
    assert np.std(m.y - m.clean) == pytest.approx(0.005 * rms, rel=tol.INSTR_NOISE_REL)
    both = measure(Channel(noise_rel=0.005, noise_rms=0.01), sine(11.0, amp), T, rng)
    assert both.noise_std == pytest.approx(math.hypot(0.01, 0.005 * amp / math.sqrt(2)), rel=1e-3)


@pytest.mark.parametrize("delay", [0.0, 1.0e-5, 1.234e-4, 4.99e-4, 3.0 / FS])
def test_delay_is_exact_on_a_sine(delay):
    m = measure(Channel(delay=delay), sine(37.0), T)
    expected = np.sin(2 * np.pi * 37.0 * (T - delay))
    assert np.max(np.abs(m.y - expected)) <= tol.INSTR_DELAY_ABS


@pytest.mark.parametrize("substeps", [None, 4])
@pytest.mark.parametrize("norm", ["mag", "phase", "delay"])
def test_delay_and_bessel_filter_match_the_analog_response(substeps, norm):
    filt = BesselFilter(cutoff=1000.0, norm=norm)
    ch = Channel(delay=2.7e-4, filter=filt)
    f = 50.0
    m = measure(ch, sine(f), T[:20000], substeps=substeps)
    H = complex(filt.response(f))
    expected = abs(H) * np.sin(2 * np.pi * f * (T[:20000] - 2.7e-4) + np.angle(H))
    assert np.max(np.abs(m.y - expected)) <= tol.INSTR_FILTER_ABS


def test_discretised_filter_is_fourth_order_in_the_step():
    filt = BesselFilter(cutoff=1000.0)
    t = np.arange(40000) / 20000.0
    errs = []
    for n in (1, 2):
        tt = np.arange(t.size * n) / (20000.0 * n)
        y = filter_signal(filt, np.sin(2 * np.pi * 200.0 * tt), 1.0 / (20000.0 * n))[::n]
        H = complex(filt.response(200.0))
        ref = abs(H) * np.sin(2 * np.pi * 200.0 * t + np.angle(H))
        errs.append(np.max(np.abs(y - ref)[t > 0.01]))
    assert errs[0] / errs[1] >= 12.0          # 2^4 = 16 for fourth order


def test_bessel_group_delay_is_constant_in_band():
    filt = BesselFilter(cutoff=1000.0, order=4, norm="mag")
    assert abs(filt.response(1000.0)) == pytest.approx(1 / math.sqrt(2), rel=1e-9)
    gd0 = float(filt.group_delay(0.0))
    f = np.linspace(0.0, 500.0, 51)
    gd = filt.group_delay(f)
    assert np.max(np.abs(gd / gd0 - 1.0)) <= tol.INSTR_GROUP_DELAY_FLAT_REL
    # the closed form is the phase slope: tau_g = -d(arg H)/dw
    ph = np.unwrap(np.angle(filt.response(f)))
    slope = -np.gradient(ph, 2 * np.pi * f)
    np.testing.assert_allclose(slope[1:-1], gd[1:-1], rtol=1e-3)
    assert BesselFilter(cutoff=1000.0, norm="delay").group_delay(0.0) == \
        pytest.approx(1 / (2 * np.pi * 1000.0), rel=1e-9)
    # a sine in band comes out late by the group delay
    ch = Channel(filter=filt)
    m = measure(ch, sine(20.0), T[:20000])
    lag = -np.angle(filt.response(20.0)) / (2 * np.pi * 20.0)
    assert lag == pytest.approx(gd0, rel=1e-6)
    assert ch.total_delay == pytest.approx(gd0)
    # within the band the lag is the DC group delay (phase linear to 1e-6 of a radian)
    ref = abs(complex(filt.response(20.0))) * np.sin(2 * np.pi * 20.0 * (T[:20000] - gd0))
    assert np.max(np.abs(m.y - ref)) <= 1e-6


def test_gain_and_drift_enter_before_the_delay():
    drift = Drift(offset=0.1, slope=0.01, warmup=0.3, tau=2.0)
    m = measure(Channel(gain=0.97, delay=1e-4, drift=drift), sine(5.0), T)
    u = T - 1e-4
    np.testing.assert_allclose(m.y, 0.97 * np.sin(2 * np.pi * 5.0 * u) + drift(u),
                               rtol=0, atol=1e-12)
    np.testing.assert_allclose(m.drift, drift(u), rtol=0, atol=1e-15)
    assert float(drift(0.0)) == pytest.approx(0.4)
    assert float(drift(1e3)) == pytest.approx(0.1 + 10.0)


def test_quantizer_rounds_to_the_lsb_and_counts_saturation():
    q = Quantizer.from_bits(12, full_scale=1.0)
    assert q.lsb == 2.0 / 4096
    m = measure(Channel(quantizer=q), sine(3.0, 1.2), T[:5000])
    codes = m.y / q.lsb
    np.testing.assert_allclose(codes, np.round(codes), atol=1e-9)
    inside = np.abs(m.clean) <= 1.0
    assert np.max(np.abs(m.y - m.clean)[inside]) <= q.lsb / 2 + 1e-15
    assert m.saturated == int(np.count_nonzero(~inside)) > 0
    assert np.max(np.abs(m.y)) == 1.0


def test_seeds_reproduce_exactly_and_differ():
    inst = paper_instruments(seed=0)
    sig = {"force": sine(5.0, 10.0), "x": sine(5.0, 1e-3), "v": sine(5.0, 0.03),
           "a": sine(5.0, 1.0)}
    t = T[:5000]
    a = measure_all(inst, sig, t, seed=42)
    b = measure_all(inst, sig, t, seed=42)
    c = measure_all(inst, sig, t, seed=43)
    g1 = measure_all(inst, sig, t, seed=np.random.default_rng(7))
    g2 = measure_all(inst, sig, t, seed=np.random.default_rng(7))
    for name in CHANNELS:
        np.testing.assert_array_equal(a[name].y, b[name].y)
        np.testing.assert_array_equal(g1[name].y, g2[name].y)
        assert not np.array_equal(a[name].y, c[name].y)
    # one stream per channel: silencing one channel leaves the others' noise unchanged
    quiet = inst.replace(x=inst.x.replace(noise_rel=0.0))
    d = measure_all(quiet, sig, t, seed=42)
    np.testing.assert_array_equal(d["force"].y, a["force"].y)
    np.testing.assert_array_equal(d["x"].y, d["x"].clean)


def test_paper_instruments_preset():
    inst = paper_instruments(seed=5)
    delays = inst.delays
    assert all(0.0 <= d <= 0.5e-3 for d in delays.values())
    assert len(set(delays.values())) == 4                   # different per channel
    for name in CHANNELS:
        ch = inst.channel(name)
        assert ch.noise_rel == 0.005
        assert ch.filter == BesselFilter(cutoff=1000.0, order=4, norm="mag")
        assert abs(ch.gain - 1.0) <= 0.01
        assert ch.total_delay == pytest.approx(ch.delay + float(ch.filter.group_delay(0.0)))
    assert inst.gains["x"] == 1.0                          # the LVDT is the standard
    assert inst.a.drift == PAPER_ACCEL_DRIFT and inst.force.drift is None
    assert paper_instruments(seed=5) == inst and paper_instruments(seed=6) != inst
    assert Instruments().delays == dict.fromkeys(CHANNELS, 0.0)


@pytest.mark.parametrize("make, word", [
    (lambda: Channel(gain=0.0), "gain"),
    (lambda: Channel(delay=-1e-4), "delay"),
    (lambda: Channel(noise_rel=float("nan")), "noise_rel"),
    (lambda: Channel(filter="bessel"), "filter"),
    (lambda: BesselFilter(cutoff=1000.0, norm="butter"), "norm"),
    (lambda: BesselFilter(cutoff=-1.0), "cutoff"),
    (lambda: Drift(0.0, 0.0, 1.0, tau=0.0), "tau"),
    (lambda: Quantizer.from_bits(0, 1.0), "bits"),
    (lambda: Instruments().channel("jerk"), "jerk"),
    (lambda: paper_instruments(seed=1.5), "seed"),
    (lambda: measure(Channel(noise_rms=1.0), sine(1.0), T[:10]), "rng"),
    (lambda: measure(Channel(filter=BesselFilter(100.0)), sine(1.0), np.r_[0.0, 0.1, 0.3]),
     "uniformly"),
])
def test_bad_settings_name_the_argument(make, word):
    with pytest.raises(InputError, match=word):
        make()
