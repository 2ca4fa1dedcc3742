"""Removing a declared anti-alias filter: the deconvolution, its file form, and the bias it
removes from a nonlinear joint identified through the instruments."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from joints.errors import InputError
from joints.measure.antialias import (
    correction_response,
    deconvolve,
    margin,
    parse_filter,
)
from joints.measure.calibration import (
    Calibration,
    load_calibration,
    nominal_calibration,
    save_calibration,
)
from joints.measure.instruments import BesselFilter, filter_signal


@pytest.mark.parametrize("fs, cutoff", [(2000.0, 1000.0), (5000.0, 1000.0), (5000.0, 200.0),
                                        (250.0, 100.0)])
def test_filter_then_correction_is_flat_where_the_filter_passes(fs, cutoff):
    filt = BesselFilter(cutoff)
    f = np.linspace(0.0, 0.4 * fs, 1500)
    keep = np.abs(filt.response(f)) >= 0.9
    err = np.abs(correction_response(filt, 1 / fs, f[keep]) - 1)
    # the module's stated accuracy: 1e-4 where |H| >= 0.9
    assert err.max() < 1e-4, err.max()


def test_deconvolve_gives_back_the_signal_before_the_filter():
    fs, filt = 2000.0, BesselFilter(1000.0)
    sub = 16
    tf = np.arange(4000 * sub) / (fs * sub)
    s = np.sin(2 * np.pi * 20 * tf) + 0.3 * np.sin(2 * np.pi * 180 * tf + 1) \
        + 0.1 * np.sin(2 * np.pi * 420 * tf + 2)
    y = filter_signal(filt, s, 1 / (fs * sub))[::sub]
    truth = s[::sub]
    m = margin(filt, 1 / fs) + int(filt.settle_time * fs) + 1
    back = deconvolve(y, 1 / fs, filt)
    # before: the filter's delay (0.34 ms) and droop leave errors of about 0.1 of the
    # amplitude; after: the FIR's 5e-5 and the filter simulation's own error
    assert np.abs(y - truth)[m:-m].max() > 0.05
    assert np.abs(back - truth)[m:-m].max() < 2e-4


def test_parse_filter_and_bad_specs():
    assert parse_filter("bessel:4:1000") == BesselFilter(1000.0, 4, "mag")
    assert parse_filter("Bessel:2:300:delay") == BesselFilter(300.0, 2, "delay")
    for bad in ("butter:4:1000", "bessel:4", "bessel:x:1000", "bessel:4:-5",
                "bessel:4:1000:wide"):
        with pytest.raises(InputError):
            parse_filter(bad)


def test_calibration_file_keeps_the_declared_filter(tmp_path):
    cal = nominal_calibration(("force", "x", "a"), antialias=BesselFilter(1000.0))
    save_calibration(cal, tmp_path / "c.json")
    back = load_calibration(tmp_path / "c.json")
    assert back.antialias == BesselFilter(1000.0)
    # a file without the field (older files) loads with no filter
    d = cal.to_dict()
    del d["antialias"]
    assert Calibration.from_dict(d).antialias is None
    d["antialias"] = {"type": "elliptic", "cutoff": 1000}
    with pytest.raises(InputError, match="antialias"):
        Calibration.from_dict(d, source="cal.json")


def _cubic_run(cutoff: float):
    from cases.boom import JOINTS, RIG_FS, RIG_MASS
    from joints.measure.instruments import paper_instruments
    from joints.rig import Rig, run_rig
    from joints.rig.drives import RampedSine

    spec = JOINTS["cubic"]
    rig = Rig(mass=RIG_MASS).attach(*spec["elements"])
    inst = paper_instruments(5, max_delay=0.0, gain_error=0.0, cutoff=cutoff, noise_rel=0.0,
                             accel_drift=None)
    return run_rig(rig, RampedSine(amplitude=spec["drive"], frequency=20.0, ramp_period=1.0),
                   inst, fs=RIG_FS, duration=1.0, seed=3), inst


def _cubic_k_error(deconvolve_filter: bool, cutoff: float) -> float:
    from cases.boom import JOINTS, RIG_MASS
    from joints.identify.pipeline import identify

    spec = JOINTS["cubic"]
    run, inst = _cubic_run(cutoff)
    chans = [c for c in ("force", "x", "v", "a") if getattr(run.record, c) is not None]
    cal = nominal_calibration(chans, antialias=inst.x.filter) if deconvolve_filter else None
    ident = identify(run.record, mass=RIG_MASS, terms=spec["terms"], grid=12,
                     fit_cells=False, calibration=cal, refine_delay=False)
    k_true = run.truth.surface.terms[0].k
    return ident.fit.surface.terms[0].k / k_true - 1


def test_declared_filter_removes_the_bias_of_a_stiffening_joint():
    # the boom study's cubic joint, no noise, 1 kHz Bessel filters at 2 kHz sampling:
    # measured k +0.38 % through the filters, -0.004 % with them removed
    raw = _cubic_k_error(False, 1000.0)
    fixed = _cubic_k_error(True, 1000.0)
    assert raw > 2e-3, raw
    assert abs(fixed) < 3e-4, fixed


def test_nominal_calibration_checks_its_channels():
    with pytest.raises(InputError, match="channels"):
        nominal_calibration(("force", "y"))
    cal = nominal_calibration(("x", "force"))
    assert cal.reference == "x" and cal.antialias is None
    assert dataclasses.replace(cal, antialias=BesselFilter(500.0)).antialias.cutoff == 500.0


def test_identify_cli_removes_a_declared_filter(tmp_path, capsys):
    from cases.cli import main
    from joints.io.jointfile import load_joint
    from joints.io.recordio import save_record

    run, _ = _cubic_run(1000.0)
    save_record(run.record, tmp_path / "r.npz")
    code = main(["identify", str(tmp_path / "r.npz"), "--mass", "2", "--terms", "linear,cubic",
                 "--antialias", "bessel:4:1000", "-o", str(tmp_path / "j.json")])
    assert code == 0
    k = load_joint(tmp_path / "j.json").surface.terms[0].k
    assert k == pytest.approx(run.truth.surface.terms[0].k, rel=3e-4)
    capsys.readouterr()
    code = main(["identify", str(tmp_path / "r.npz"), "--mass", "2", "--antialias",
                 "bessel:4", "-o", str(tmp_path / "j2.json")])
    err = capsys.readouterr().err
    assert code == 2 and "--antialias" in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "j2.json").exists()
