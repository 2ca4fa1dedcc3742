"""Calibration from any proof-mass excitation: the time-domain fit of gains and delays."""

from __future__ import annotations

import numpy as np
import pytest

from joints.errors import InputError
from joints.measure.calibration import calibrate
from joints.measure.instruments import paper_instruments
from joints.rig import calibration_run
from joints.rig.drives import Chirp, Multisine, Sine, SteppedSine

FS, DURATION = 5000.0, 4.0
DRIVES = {
    "multisine": Multisine((3.0, 3.0, 3.0), (23.0, 61.0, 150.0), (0.0, 1.0, 2.0)),
    "sweep": Chirp(5.0, 10.0, 200.0, DURATION, taper=0.2),
    "stepped": SteppedSine(6.0, (20.0, 30.0, 40.0, 60.0, 80.0, 120.0, 160.0, 200.0),
                           DURATION / 8),
}
#: delays within 2 us of the rig's (measured with method="auto", seeds 1-3: at most 1.03
#: (multisine), 0.82 (sweep), 1.22 us (stepped) at 5 kHz; 0.89, 0.59, 1.44 us at 2 kHz)
DELAY_ABS = 2e-6


def _errors(seed, drive, fs=FS):
    inst = paper_instruments(seed=seed)
    run = calibration_run(inst, fs, DURATION, seed, proof_mass=1.0, excitation=DRIVES[drive])
    cal = calibrate(run.record, 1.0)
    # none of these drives is stationary broadband: "auto" must take the time-domain fit
    assert cal.quality["method"] == "time", cal.quality.get("drive")
    td = inst.total_delays
    err = {c: cal.delay[c] - (td[c] - td["x"]) for c in ("v", "a", "force")}
    z = {c: err[c] / cal.delay_std[c] for c in err}
    gain = {c: cal.gain[c] / inst.gains[c] - 1 for c in err}
    return cal, err, z, gain, inst


@pytest.mark.parametrize("fs", [2000.0, FS])
@pytest.mark.parametrize("drive", sorted(DRIVES))
def test_delays_from_multisine_sweep_and_stepped_sine(drive, fs):
    cal, err, z, gain, _ = _errors(1, drive, fs)
    assert max(abs(e) for e in err.values()) < DELAY_ABS, err
    assert max(abs(g) for g in gain.values()) < 1e-3, gain
    assert 0.5 < cal.quality["chi2_red"] < 2.0


def test_auto_keeps_the_spectral_fit_for_a_random_drive():
    from joints.measure.calibration import WELCH_MAX_CENTROID_DRIFT, WELCH_MIN_BINS

    inst = paper_instruments(seed=1)
    run = calibration_run(inst, FS, DURATION, 1, proof_mass=1.0)  # band-limited random
    cal = calibrate(run.record, 1.0)
    drive = cal.quality["drive"]
    assert cal.quality["method"] == "welch", drive
    assert drive["centroid_drift"] < WELCH_MAX_CENTROID_DRIFT and drive["bins"] > WELCH_MIN_BINS
    # the default random drive (5 N rms over 2-200 Hz) is weaker per frequency than the
    # multisine: 4 s give delays to about 5 us (measured: errors 0.2-6.3 us, standard errors
    # 2.2-6.8 us over seeds 1-3), so the check is on the uncertainty
    td = inst.total_delays
    for c in ("v", "a", "force"):
        assert abs(cal.delay[c] - (td[c] - td["x"])) < 3 * cal.delay_std[c], c


def test_drive_character_tells_sweeps_and_tones_from_random():
    from joints.measure.calibration import (
        WELCH_MAX_CENTROID_DRIFT,
        WELCH_MIN_BINS,
        drive_character,
    )

    inst = paper_instruments(seed=2)
    chars = {d: drive_character(calibration_run(inst, 2000.0, DURATION, 2, proof_mass=1.0,
                                                excitation=DRIVES[d]).record)
             for d in DRIVES}
    assert chars["sweep"]["centroid_drift"] > WELCH_MAX_CENTROID_DRIFT, chars
    assert chars["stepped"]["centroid_drift"] > WELCH_MAX_CENTROID_DRIFT, chars
    assert chars["multisine"]["bins"] < WELCH_MIN_BINS, chars


def test_a_low_frequency_drive_reports_its_weak_delays():
    # at 2-7 Hz a 1 us delay turns the phase by 4.4e-5 rad or less: the delays come out
    # several us off (measured 0.6-4.7 us over seeds 1-3) and the standard errors must say so
    inst = paper_instruments(seed=1)
    drive = Multisine((3.0, 3.0, 3.0), (2.0, 4.0, 7.0), (0.0, 1.0, 2.0))
    run = calibration_run(inst, FS, DURATION, 1, proof_mass=1.0, excitation=drive)
    cal = calibrate(run.record, 1.0)
    assert cal.quality["method"] == "time"
    td = inst.total_delays
    for c in ("v", "a", "force"):
        err = cal.delay[c] - (td[c] - td["x"])
        assert cal.delay_std[c] > 2e-6, cal.delay_std  # not the 0.5-1 us of a 23-150 Hz drive
        assert abs(err) < 4 * cal.delay_std[c], (c, err, cal.delay_std[c])


def test_single_sine_is_refused_with_the_reason():
    inst = paper_instruments(seed=1)
    run = calibration_run(inst, FS, DURATION, 1, proof_mass=1.0, excitation=Sine(5.0, 20.0))
    with pytest.raises(InputError, match="delays undetermined.*one frequency"):
        calibrate(run.record, 1.0)


def test_corrected_record_meets_the_identify_bounds():
    from closeness import IDENT_C_REL, IDENT_K_REL

    from joints.identify.pipeline import identify
    from joints.rig import Flexure, Rig, paper_flexure, run_rig
    from joints.rig.drives import RampedSine

    cal, *_, inst = _errors(2, "multisine")
    k = paper_flexure(2.0).k
    rig = Rig(mass=2.0, elements=(Flexure(k=k, c=3.0),))
    run = run_rig(rig, RampedSine(amplitude=20.0, frequency=5.0, ramp_period=10.618 / 5.0),
                  inst, 2500.0, 8.0, 7)
    # the calibration is at 5 kHz, the test at 2.5 kHz: the delays carry over
    ident = identify(run.record, mass=2.0, calibration=cal, terms=["linear"])
    lin = ident.fit.surface.terms[0]
    assert lin.k == pytest.approx(k, rel=IDENT_K_REL)
    assert lin.c == pytest.approx(3.0, rel=IDENT_C_REL)


@pytest.mark.slow
def test_delay_uncertainties_cover_the_scatter_over_seeds():
    # 10 seeds x 3 drives x 3 channels at 5 kHz with method="auto"
    zs = []
    for drive in sorted(DRIVES):
        for seed in range(1, 11):
            zs.extend(_errors(seed, drive)[2].values())
    rms = float(np.sqrt(np.mean(np.square(zs))))
    assert 0.6 < rms < 1.6, rms
