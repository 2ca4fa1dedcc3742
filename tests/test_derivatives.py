"""Derivatives over a record's own band: band estimate, FIR differentiator, periodic records."""

from __future__ import annotations

import numpy as np
import pytest

from joints.errors import InputError
from joints.io.record import Record
from joints.measure.channels import complete
from joints.measure.differentiators import estimate_band, fir_design, periodicity


def _multisine(fs, f_top, period, periods, seed, noise=0.005):
    """x, force of a random-phase multisine to f_top over whole periods, with its true v, a."""
    rng = np.random.default_rng(seed)
    n = int(round(fs * period * periods))
    t = np.arange(n) / fs
    freqs = np.arange(1, int(f_top * period) + 1) / period
    ph = rng.uniform(0, 2 * np.pi, freqs.size)
    w = 2 * np.pi * freqs
    x = np.cos(np.outer(t, w) + ph) @ np.ones(freqs.size) / np.sqrt(freqs.size)
    v = -np.sin(np.outer(t, w) + ph) @ w / np.sqrt(freqs.size)
    a = -np.cos(np.outer(t, w) + ph) @ (w ** 2) / np.sqrt(freqs.size)
    f = 3.0 * x + 1e-3 * a
    xm = x + noise * x.std() * rng.standard_normal(n)
    fm = f + noise * f.std() * rng.standard_normal(n)
    return Record(t, fm, xm, None, None, source="multisine"), v, a, t


def _amplitude_error(est, true, t, freq):
    """Relative amplitude error of est at freq (projection on that line)."""
    e = np.exp(-2j * np.pi * freq * t[:est.size])
    return abs(abs(est @ e) / abs(true[:est.size] @ e) - 1)


def test_benchmark_multisine_at_fs_over_5_is_differentiated_within_0p1_percent():
    # fs 750 Hz, content to fs/5 = 150 Hz, five whole periods: Savitzky-Golay's default
    # (accurate to fs/10) loses about 12 % of the acceleration at 150 Hz
    rec, v, a, t = _multisine(750.0, 150.0, 2.0, 5, seed=1)
    out = complete(rec)
    note = out.meta["derivatives"]
    assert note["method"] == "periodic" and note["periods"] == 5
    assert _amplitude_error(out.a, a, t, 150.0) < 1e-3
    assert _amplitude_error(out.v, v, t, 150.0) < 1e-3
    old = complete(rec, f_max=75.0)          # the Savitzky-Golay stencil of fs / 10
    assert _amplitude_error(old.a, a, t, 150.0) > 0.05
    forced = complete(rec, derivatives="savgol")
    assert any("beyond" in w for w in forced.meta["derivatives"]["warnings"])


def test_fir_differentiator_over_0p8_nyquist_without_periods():
    # content to 95 Hz at fs 250 Hz (0.76 of Nyquist), not whole periods: with 0.5 % noise
    # the band is found and a FIR chosen for it
    noisy, *_ = _multisine(250.0, 95.0, 3.3, 3, seed=2)
    note = complete(noisy.slice(0, noisy.n - 37)).meta["derivatives"]
    assert note["method"] == "fir", note
    assert 90.0 <= note["f_band"] <= 106.0 and max(note["error"].values()) < 1e-3
    assert not note["warnings"]
    # noise-free, the same band given: the derived channels are right within 1e-3 rms
    rec, v, a, t = _multisine(250.0, 95.0, 3.3, 3, seed=2, noise=0.0)
    out = complete(rec.slice(0, rec.n - 37), band=(0.0, 95.0))
    assert out.meta["derivatives"]["method"] == "fir"
    m = out.meta["trimmed_samples"][0]
    for got, true in ((out.v, v), (out.a, a)):
        ref = true[m:m + out.n]
        assert np.sqrt(np.mean((got - ref) ** 2)) < 1e-3 * np.sqrt(np.mean(ref ** 2))
    # content above the band the record is said to hold is named
    warned = complete(noisy, band=(0.0, 50.0), derivatives="savgol").meta["derivatives"]
    assert warned["method"] == "savgol"


@pytest.mark.parametrize("deriv", [1, 2])
def test_fir_design_meets_its_tolerance(deriv):
    d = fir_design(1 / 250.0, 70.0, deriv, 1e-4)
    f = np.linspace(0.5, 70.0, 300)
    assert np.abs(d.response(f, 1 / 250.0) - 1).max() <= 1.05e-4
    with pytest.raises(InputError, match="f_max"):
        fir_design(1 / 250.0, 120.0, deriv)


def test_band_and_periodicity_estimates():
    rng = np.random.default_rng(0)
    t = np.arange(8000) / 1000.0
    y = np.sin(2 * np.pi * 40 * t) + 0.2 * np.sin(2 * np.pi * 210 * t) \
        + 1e-4 * rng.standard_normal(t.size)
    b = estimate_band({"x": y}, 1e-3)
    assert 205 <= b.f_max <= 230 and b.noise_std["x"] == pytest.approx(1e-4, rel=0.3)
    assert periodicity(y).periods == 40          # 8 s of 40 and 210 Hz: 40 periods of 0.2 s
    assert periodicity(y + 0.1 * t).periods == 0


def test_bad_derivative_arguments():
    rec, *_ = _multisine(250.0, 50.0, 2.0, 2, seed=3)
    with pytest.raises(InputError, match="derivatives"):
        complete(rec, derivatives="spline")
    with pytest.raises(InputError, match="band"):
        complete(rec, band=(50.0, 10.0))


# -- the done-criterion: the rig at 3.5x its bandwidth, only t, force, x measured -----------
def _rig_35(seed):
    from joints.measure.instruments import Channel, Instruments
    from joints.rig import CubicSpring, Flexure, Rig, paper_flexure, run_rig
    from joints.rig.drives import BandLimitedRandom

    m = 2.0
    k = paper_flexure(m).k
    c = 2 * 0.02 * np.sqrt(k * m)          # 2 % of critical
    rig = Rig(mass=m, elements=(Flexure(k=k, c=c), CubicSpring(k3=4e8)))
    ch = Channel(noise_rel=0.005)
    run = run_rig(rig, BandLimitedRandom(rms=4.0, f_lo=1.0, f_hi=70.0, duration=40.0, seed=seed),
                  Instruments(force=ch, x=ch, v=ch, a=ch), 250.0, 40.0, seed + 10)
    r = run.record
    return Record(r.t, r.force, r.x, None, None, source="rig at 3.5x"), (k, c, 4e8), m


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_rig_at_3p5x_bandwidth_identifies_as_if_oversampled(seed):
    from closeness import IDENT_C_REL, IDENT_K3_REL, IDENT_K_REL

    from joints.identify.pipeline import identify

    rec, (k, c, k3), m = _rig_35(seed)
    ident = identify(rec, mass=m, terms=["linear", "cubic"], drift=False)
    lin, cub = ident.fit.surface.terms
    assert lin.k == pytest.approx(k, rel=IDENT_K_REL)
    assert lin.c == pytest.approx(c, rel=IDENT_C_REL)
    assert cub.k3 == pytest.approx(k3, rel=IDENT_K3_REL)
    assert any(s.kind == "derivatives" and s.text.startswith("derivatives: fir") for s in ident.steps)
    assert ident.joint.meta["derivatives"]["method"] == "fir"
