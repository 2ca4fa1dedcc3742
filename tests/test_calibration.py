"""Synchronisation and calibration from a proof-mass record: known delays and gains recovered."""

from __future__ import annotations

import json

import numpy as np
import pytest
from closeness import (
    CAL_APPLY_REL,
    CAL_DELAY_ABS,
    CAL_FNET_REL,
    CAL_GAIN_REL,
    CAL_SHIFT_REL,
    CAL_SUPPORT_C_REL,
    CAL_SUPPORT_K_REL,
    CAL_Z_MAX,
)

from joints.errors import InputError, NumericalError
from joints.io.record import Record
from joints.measure.calibration import (
    Calibration,
    apply_calibration,
    calibrate,
    load_calibration,
    save_calibration,
    shift,
    shift_margin,
)

FS = 5000.0
DT = 1.0 / FS
DELAYS = {"force": 3.1e-4, "x": 1.2e-4, "v": 4.7e-4, "a": 0.6e-4}
GAINS = {"force": 1.012, "x": 1.0, "v": 0.991, "a": 1.007}


def proof_mass_record(seed: int, *, seconds: float = 20.0, m0: float = 1.0, f_support=0.0,
                      zeta=0.0, noise=0.005, delays=DELAYS, gains=GAINS, band=(2.0, 200.0)):
    """A proof mass driven by a random multisine, x, v, a, F consistent, then delayed, scaled
    and noised like a real chain.  Periodic over the record, so the delays are exact Fourier
    shifts.  Returns (measured Record, clean Record, support k, support c)."""
    rng = np.random.default_rng(seed)
    n = int(seconds * FS)
    f = np.fft.rfftfreq(n, DT)
    om = 2 * np.pi * f
    force = np.zeros(f.size, complex)
    sel = (f >= band[0]) & (f <= band[1])
    force[sel] = np.exp(2j * np.pi * rng.random(sel.sum()))
    k = m0 * (2 * np.pi * f_support) ** 2
    c = 2 * zeta * np.sqrt(k * m0)
    x = np.zeros_like(force)
    x[1:] = force[1:] / (k + 1j * om[1:] * c - m0 * om[1:] ** 2)
    spectra = {"force": force, "x": x, "v": 1j * om * x, "a": -om ** 2 * x}
    scale = 5.0 / np.std(np.fft.irfft(force, n))  # 5 N rms
    clean, meas = {}, {}
    for ch, spec in spectra.items():
        clean[ch] = np.fft.irfft(spec, n) * scale
        d = np.fft.irfft(spec * np.exp(-1j * om * delays[ch]), n) * scale * gains[ch]
        meas[ch] = d + noise * np.std(d) * rng.standard_normal(n)
    t = np.arange(n) * DT
    return Record(t=t, **meas, source=f"proof-mass-{seed}"), Record(t=t, **clean), k, c


def relative(delays):
    return {ch: d - delays["x"] for ch, d in delays.items()}


# ----------------------------------------------------------------------------- shift

@pytest.mark.parametrize("delay", [1.3e-4, -3.7e-4, 2 * DT, 0.0, 5.5e-3])
def test_shift_delays_a_band_limited_signal(delay):
    t = np.arange(8000) * DT
    sig = lambda u: np.sin(2 * np.pi * 40 * u) + 0.3 * np.cos(2 * np.pi * 410 * u + 1)  # noqa: E731
    out = shift(sig(t), delay, DT)
    m = shift_margin(delay, DT)
    assert np.abs(out - sig(t - delay))[m:-m].max() < CAL_SHIFT_REL
    back = shift(out, -delay, DT)
    assert np.abs(back - sig(t))[2 * m:-2 * m].max() < 2 * CAL_SHIFT_REL


def test_shift_works_per_column():
    t = np.arange(3000) * DT
    y = np.column_stack([np.sin(60 * t), np.cos(90 * t)])
    out = shift(y, 2.2e-4, DT)
    np.testing.assert_allclose(out[:, 1], shift(y[:, 1], 2.2e-4, DT), atol=1e-12)


def test_shift_rejects_bad_arguments():
    with pytest.raises(InputError, match="delay"):
        shift(np.zeros(100), float("nan"), DT)
    with pytest.raises(InputError, match="too short"):
        shift(np.zeros(20), 1e-3, DT)


# ----------------------------------------------------------------------------- estimation

@pytest.fixture(scope="module")
def free_mass():
    rec, clean, _, _ = proof_mass_record(7)
    return rec, clean, calibrate(rec, 1.0)


def test_delays_and_gains_of_a_free_proof_mass(free_mass):
    rec, _, cal = free_mass
    rel = relative(DELAYS)
    assert cal.reference == "x" and cal.delay["x"] == 0.0 and cal.gain["x"] == 1.0
    for ch in ("force", "v", "a"):
        err = cal.delay[ch] - rel[ch]
        assert abs(err) < CAL_DELAY_ABS, (ch, err)
        assert abs(err) < CAL_Z_MAX * cal.delay_std[ch], (ch, err, cal.delay_std[ch])
        gerr = cal.gain[ch] / GAINS[ch] - 1
        assert abs(gerr) < CAL_GAIN_REL, (ch, gerr)
        assert abs(gerr) < CAL_Z_MAX * cal.gain_std[ch] / GAINS[ch]
    # the delays really are sub-sample: a whole-sample answer would be off by up to 100 us
    assert CAL_DELAY_ABS < 0.1 * DT
    assert 0.5 < cal.quality["chi2_red"] < 3.0
    assert abs(cal.support_k) < CAL_Z_MAX * cal.support_k_std + 1e-9


def test_uncertainties_are_honest_over_seeds():
    # jackknife standard errors: the errors over seeds scatter like them (z-scores ~ 1)
    z = []
    for seed in (21, 22, 23):
        rec, _, _, _ = proof_mass_record(seed, seconds=10.0)
        cal = calibrate(rec, 1.0)
        rel = relative(DELAYS)
        z += [(cal.delay[ch] - rel[ch]) / cal.delay_std[ch] for ch in ("force", "v", "a")]
    z = np.array(z)
    assert np.abs(z).max() < CAL_Z_MAX
    assert 0.2 < np.sqrt(np.mean(z ** 2)) < 2.5


def test_suspended_proof_mass_support_is_estimated():
    rec, _, k, c = proof_mass_record(3, f_support=5.0, zeta=0.02)
    cal = calibrate(rec, 1.0)
    assert abs(cal.support_k / k - 1) < CAL_SUPPORT_K_REL
    assert abs(cal.support_c / c - 1) < CAL_SUPPORT_C_REL
    rel = relative(DELAYS)
    for ch in ("force", "v", "a"):
        assert abs(cal.delay[ch] - rel[ch]) < CAL_DELAY_ABS
        assert abs(cal.gain[ch] / GAINS[ch] - 1) < CAL_GAIN_REL
    # without the support in the model, F = M0 a is wrong at low frequency: the force gain
    # comes out worse and the fit says so
    naive = calibrate(rec, 1.0, support=False)
    assert naive.quality["chi2_red"] > 3 * cal.quality["chi2_red"]


def test_reversed_polarity_and_missing_velocity():
    gains = {**GAINS, "a": -0.995}
    rec, _, _, _ = proof_mass_record(5, gains=gains)
    rec = rec.replace(v=None)
    cal = calibrate(rec, 1.0)
    assert cal.channels == ("force", "x", "a")
    rel = relative(DELAYS)
    assert cal.gain["a"] < 0
    for ch in ("force", "a"):
        assert abs(cal.gain[ch] / gains[ch] - 1) < CAL_GAIN_REL
        assert abs(cal.delay[ch] - rel[ch]) < CAL_DELAY_ABS


def test_two_channels_only():
    rec, _, _, _ = proof_mass_record(6)
    cal = calibrate(Record(t=rec.t, force=rec.force, a=rec.a), 1.0)
    assert cal.reference == "a" and cal.channels == ("force", "a")
    assert abs(cal.delay["force"] - (DELAYS["force"] - DELAYS["a"])) < CAL_DELAY_ABS
    assert abs(cal.gain["force"] / (GAINS["force"] / GAINS["a"]) - 1) < CAL_GAIN_REL


def test_calibration_recovers_the_virtual_rig_instruments():
    from joints.measure.instruments import paper_instruments
    from joints.rig import calibration_run

    inst = paper_instruments(seed=4)
    run = calibration_run(inst, FS, 20.0, 4, proof_mass=1.0)
    cal = calibrate(run.record, 1.0)
    # the same Bessel filter on every channel: its group delay drops out of relative delays
    true = inst.total_delays
    for ch in ("force", "v", "a"):
        assert abs(cal.delay[ch] - (true[ch] - true["x"])) < CAL_DELAY_ABS, ch
        assert abs(cal.gain[ch] / inst.gains[ch] - 1) < CAL_GAIN_REL, ch
    assert max(abs(true[c] - true["x"]) for c in true) > 20 * CAL_DELAY_ABS


# ----------------------------------------------------------------------------- correction

def test_corrected_record_gives_back_the_clean_channels(free_mass):
    _, _, cal = free_mass
    rec0, clean, _, _ = proof_mass_record(7, noise=0.0)  # the same chain without noise
    out = apply_calibration(rec0, cal)
    m = out.meta["calibration"]["trimmed_samples"][0]
    assert m == max(shift_margin(d, DT) for d in cal.delay.values())
    assert out.n == rec0.n - 2 * m
    np.testing.assert_array_equal(out.t, rec0.t[m:-m])
    for ch in ("force", "x", "v", "a"):
        # everything lines up with x, which is itself late by its absolute delay
        truth = shift(getattr(clean, ch), DELAYS["x"], DT)[m:-m]
        err = np.std(getattr(out, ch) - truth) / np.std(truth)
        before = np.std(getattr(rec0, ch)[m:-m] - truth) / np.std(truth)
        assert err < CAL_APPLY_REL, (ch, err)
        if ch != "x":
            assert before > 10 * CAL_APPLY_REL
    # the net force of a free mass, F - M0 a, vanishes once synchronised
    assert np.std(out.force - out.a) / np.std(out.force) < CAL_FNET_REL
    assert np.std(rec0.force - rec0.a) / np.std(rec0.force) > 100 * CAL_FNET_REL


def test_owned_application_is_the_same_and_takes_the_record(free_mass):
    """apply_calibration_owned (the pipeline's, which lets each raw channel go once it is
    corrected) gives apply_calibration's record bit for bit, and empties the box."""
    from joints.measure.calibration import apply_calibration_owned
    rec, _, cal = free_mass
    ref = apply_calibration(rec, cal)
    box = [rec]
    got = apply_calibration_owned(box, cal)
    assert box == []
    for ch in ("t", "force", "x", "v", "a"):
        np.testing.assert_array_equal(getattr(got, ch), getattr(ref, ch))
    assert got.meta == ref.meta and got.source == ref.source


def test_apply_calibration_needs_every_channel(free_mass):
    rec, _, cal = free_mass
    partial = Calibration(delay={"x": 0.0, "a": 1e-4}, gain={"x": 1.0, "a": 1.0},
                          delay_std={"x": 0.0, "a": 0.0}, gain_std={"x": 0.0, "a": 0.0})
    with pytest.raises(InputError, match=r"\['force', 'v'\]"):
        apply_calibration(rec, partial)


# ----------------------------------------------------------------------------- files

def test_json_round_trip(tmp_path, free_mass):
    _, _, cal = free_mass
    path = tmp_path / "cal.json"
    save_calibration(cal, path)
    assert [p.name for p in tmp_path.iterdir()] == ["cal.json"]
    back = load_calibration(path)
    assert back == cal
    assert back.quality["chi2_red"] == pytest.approx(cal.quality["chi2_red"])
    d = json.loads(path.read_text())
    assert d["format"] == "forcestate/calibration" and d["channels"]["v"]["delay"] == cal.delay["v"]


def test_bad_calibration_files(tmp_path):
    with pytest.raises(InputError, match="no such file"):
        load_calibration(tmp_path / "none.json")
    (tmp_path / "a.json").write_text("{not json")
    with pytest.raises(InputError, match="not JSON"):
        load_calibration(tmp_path / "a.json")
    (tmp_path / "b.json").write_text(json.dumps({"format": "forcestate/joint"}))
    with pytest.raises(InputError, match="not a calibration file"):
        load_calibration(tmp_path / "b.json")
    bad = {"format": "forcestate/calibration", "version": 1,
           "channels": {"x": {"delay": 0.0, "gain": 1.0, "delay_std": 0.0}}}
    (tmp_path / "c.json").write_text(json.dumps(bad))
    with pytest.raises(InputError, match="gain_std"):
        load_calibration(tmp_path / "c.json")


# ----------------------------------------------------------------------------- errors

def test_calibrate_rejects_bad_input():
    rec, _, _, _ = proof_mass_record(8, seconds=4.0)
    with pytest.raises(InputError, match="proof_mass"):
        calibrate(rec, -1.0)
    with pytest.raises(InputError, match="two channels"):
        calibrate(Record(t=rec.t, force=rec.force), 1.0)
    with pytest.raises(InputError, match="reference"):
        calibrate(rec.replace(x=None), 1.0, reference="x")
    rng = np.random.default_rng(0)
    noise = Record(t=rec.t, force=rng.standard_normal(rec.n), a=rng.standard_normal(rec.n))
    # Welch finds no coherence; the time-domain fit it falls back to finds no motion
    with pytest.raises(NumericalError, match="coherent"):
        calibrate(noise, 1.0, method="welch")
    with pytest.raises(InputError, match="does not move"):
        calibrate(noise, 1.0)
