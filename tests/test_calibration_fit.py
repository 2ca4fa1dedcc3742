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
#: delays within 2 us of the rig's (measured: at most 1.03, 0.50, 1.22 us over seeds 1-3)
DELAY_ABS = 2e-6


def _errors(seed, drive):
    inst = paper_instruments(seed=seed)
    run = calibration_run(inst, FS, DURATION, seed, proof_mass=1.0, excitation=DRIVES[drive])
    cal = calibrate(run.record, 1.0, method="time")
    td = inst.total_delays
    err = {c: cal.delay[c] - (td[c] - td["x"]) for c in ("v", "a", "force")}
    z = {c: err[c] / cal.delay_std[c] for c in err}
    gain = {c: cal.gain[c] / inst.gains[c] - 1 for c in err}
    return cal, err, z, gain, inst


@pytest.mark.parametrize("drive", sorted(DRIVES))
def test_delays_from_multisine_sweep_and_stepped_sine(drive):
    cal, err, z, gain, _ = _errors(1, drive)
    assert max(abs(e) for e in err.values()) < DELAY_ABS, err
    assert max(abs(g) for g in gain.values()) < 1e-3, gain
    assert 0.5 < cal.quality["chi2_red"] < 2.0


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
    zs = []
    for drive in sorted(DRIVES):
        for seed in range(1, 11):
            zs.extend(_errors(seed, drive)[2].values())
    rms = float(np.sqrt(np.mean(np.square(zs))))
    assert 0.6 < rms < 1.6, rms
