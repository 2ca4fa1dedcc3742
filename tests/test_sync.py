"""joints.measure.sync: the delay of x refined on the test record from v = dx/dt."""

import dataclasses

import numpy as np
import pytest

from joints.errors import InputError
from joints.io.record import Record
from joints.measure.calibration import Calibration
from joints.measure.sync import refine_x_delay

FS, DURATION, F_DRIVE = 2500.0, 8.0, 5.0


def _cal(v_std: float = 5e-6) -> Calibration:
    zero = {"x": 0.0, "v": 0.0, "force": 0.0}
    return Calibration(delay=zero, gain={"x": 1.0, "v": 1.0, "force": 1.0},
                       delay_std={"x": 0.0, "v": v_std, "force": v_std}, gain_std=zero,
                       reference="x", proof_mass=1.0)


def _record(lag: float, seed: int, noise_rel: float = 0.005) -> Record:
    """Ramped sine; x measured ``lag`` late, 0.5 % white noise on x and v (as the rig's chain)."""
    t = np.arange(int(DURATION * FS)) / FS
    w, p = 2 * np.pi * F_DRIVE, np.pi / 2.1

    def x_of(tt):
        return 1e-3 * np.sin(p * tt) ** 2 * np.sin(w * tt)

    def v_of(tt):
        return 1e-3 * (2 * p * np.sin(p * tt) * np.cos(p * tt) * np.sin(w * tt)
                       + w * np.sin(p * tt) ** 2 * np.cos(w * tt))

    rng = np.random.default_rng(seed)
    x = x_of(t - lag)
    v = v_of(t)
    x = x + rng.normal(0.0, noise_rel * x.std(), x.size)
    v = v + rng.normal(0.0, noise_rel * v.std(), v.size)
    return Record(t, np.zeros_like(t), x, v, None, source=f"synthetic seed {seed}")


@pytest.mark.parametrize("seed", [1, 2, 3, 4, 5])
def test_recovers_a_known_lag_within_its_stated_uncertainty(seed):
    lag = 12e-6
    _, info = refine_x_delay(_record(lag, seed), _cal(v_std=1.0))  # calibration says nothing
    assert info.applied, info.message
    # |error| within 4 jackknife standard errors (a 1-in-15000 miss for a Gaussian), and the
    # record pins the lag far better than an 8 s calibration (6 us rms measured on the rig)
    assert abs(info.delay - lag) < 4 * info.delay_std, (info.delay, info.delay_std)
    assert info.delay_std < 3e-6
    assert info.gain == pytest.approx(1.0, abs=1e-3)
    assert info.correction == pytest.approx(info.delay, rel=1e-6)


def test_inverse_variance_weighting_between_record_and_calibration():
    rec = _record(12e-6, 7)
    loose, info_loose = refine_x_delay(rec, _cal(v_std=1.0))
    tight, info_tight = refine_x_delay(rec, _cal(v_std=1e-9))
    assert loose.delay["x"] == pytest.approx(info_loose.delay, rel=1e-6)
    assert abs(tight.delay["x"]) < 1e-3 * abs(info_tight.delay)
    w = 5e-6 ** 2 / (5e-6 ** 2 + info_loose.delay_std ** 2)
    mid, info = refine_x_delay(rec, _cal(v_std=5e-6))
    assert info.correction == pytest.approx(w * info.delay, rel=1e-9)
    # the other channels' delays are untouched: only x moves
    assert mid.delay["v"] == 0.0 and mid.delay["force"] == 0.0
    assert mid.delay_std["v"] < 5e-6


def test_not_applied_without_what_it_needs():
    rec = _record(0.0, 1)
    cal = _cal()
    same, info = refine_x_delay(dataclasses.replace(rec, v=None), cal)
    assert same is cal and not info.applied and "not both measured" in info.message
    cal_v = dataclasses.replace(cal, reference="v")
    same, info = refine_x_delay(rec, cal_v)
    assert same is cal_v and not info.applied and "relative to x" in info.message
    short = rec.slice(0, int(0.5 * FS))       # 2.5 drive cycles for 8 blocks
    same, info = refine_x_delay(short, cal)
    assert same is cal and not info.applied and "too few drive cycles" in info.message


def test_bad_arguments():
    rec = _record(0.0, 1)
    with pytest.raises(InputError, match="band_mult"):
        refine_x_delay(rec, _cal(), band_mult=0.5)
    with pytest.raises(InputError, match="blocks"):
        refine_x_delay(rec, _cal(), blocks=1)
    with pytest.raises(InputError, match="record"):
        refine_x_delay("rec.csv", _cal())


@pytest.mark.parametrize("seed", [2, pytest.param(5, marks=pytest.mark.slow)])
def test_identified_damping_on_rig_chains_the_calibration_alone_misses(seed):
    """Rig chains whose 8 s calibration misplaces x (seed 2: -8.6 us, seed 5: +8.7 us, from
    the chain's true delays): the paper's dashpot c came out -3.02 % and +3.88 % without the
    refinement (measured), outside the issue's 3 %; with it, inside."""
    from cases.paper.compare import keyed
    from joints.identify.pipeline import identify
    from joints.measure.calibration import calibrate
    from joints.measure.instruments import paper_instruments
    from joints.rig import Flexure, LVTFriction, Rig, calibration_run, paper_flexure, run_rig
    from joints.rig.drives import RampedSine

    mass = 2.0
    inst = paper_instruments(seed=seed)
    cal = calibrate(calibration_run(inst, FS, DURATION, seed, proof_mass=1.0).record, 1.0)
    rig = Rig(mass=mass, elements=(Flexure(k=paper_flexure(mass).k, c=3.0),
                                   LVTFriction(fc=0.6, v_slip=0.005)))
    run = run_rig(rig, RampedSine(amplitude=20.0, frequency=5.0, ramp_period=10.618 / 5.0),
                  inst, FS, DURATION, seed + 100)
    truth = keyed(run.truth.surface)["linear.c"][0]
    terms = ["linear", "coulomb"]
    old = keyed(identify(run.record, mass=mass, calibration=cal, terms=terms,
                         refine_delay=False).fit.surface)["linear.c"][0]
    ident = identify(run.record, mass=mass, calibration=cal, terms=terms)
    new = keyed(ident.fit.surface)["linear.c"][0]
    assert abs(old / truth - 1) > 0.03          # the case this refinement is for
    assert abs(new / truth - 1) < 0.03
    assert abs(new / truth - 1) < abs(old / truth - 1)
    assert any(s.kind == "sync" and s.text.startswith("x delay refined on the record") for s in ident.steps)
