"""Identification pipeline and automatic term choice, on records with a known joint."""

import numpy as np
import pytest

from joints.errors import InputError
from joints.identify.pipeline import identify
from joints.identify.select import select_terms
from joints.io.jointfile import load_joint, save_joint
from joints.io.record import Record
from joints.laws.surface import Surface
from joints.laws.terms import Coulomb, Cubic, Deadband, Linear
from tests.closeness import (
    IDENT_C_REL,
    IDENT_FC_REL,
    IDENT_GAP_REL,
    IDENT_K3_REL,
    IDENT_K_REL,
    IDENT_KCONTACT_REL,
)

MASS = 2.0


def motion(duration=8.0, fs=2000.0, f_drive=7.0, amp=3e-3):
    """Analytic ramped sine: x, v, a consistent to rounding."""
    t = np.arange(0.0, duration, 1.0 / fs)
    w, p = 2 * np.pi * f_drive, np.pi / duration
    e, de, dde = np.sin(p * t), p * np.cos(p * t), -p * p * np.sin(p * t)
    s, c = np.sin(w * t), np.cos(w * t)
    x = amp * e * s
    v = amp * (de * s + e * w * c)
    a = amp * (dde * s + 2 * de * w * c - e * w * w * s)
    return t, x, v, a


def record(law, noise=0.0, seed=0, **kw):
    t, x, v, a = motion(**kw)
    f = MASS * a + law.force(x, v)
    rng = np.random.default_rng(seed)
    f = f + rng.normal(0.0, noise * f.std(), f.size)
    return Record(t, f, x, v, a, source="synthetic")


FRICTION = Surface((Linear(k=9500.0, c=3.0), Coulomb(fc=4.0, v_slip=0.02)))
CUBIC = Surface((Linear(k=9500.0, c=3.0), Cubic(k3=4.5e8)))
TWO_FRICTIONS = Surface((Linear(k=9500.0, c=3.0), Coulomb(fc=6.0, v_slip=0.05),
                         Coulomb(fc=0.6, v_slip=0.002)))
BUMPERS = Surface((Linear(k=9500.0, c=3.0), Coulomb(fc=4.0, v_slip=0.02),
                   Deadband(gap=1.5e-3, k=3e4, c=10.0)))


# -- automatic term choice ---------------------------------------------------------------------
@pytest.mark.parametrize("law, want", [
    (Surface((Linear(k=9500.0, c=3.0),)), ("linear",)),
    (FRICTION, ("linear", "coulomb")),
    (CUBIC, ("linear", "cubic")),
    (TWO_FRICTIONS, ("linear", "coulomb", "coulomb")),  # the device and the transducer
])
def test_selection_finds_the_mechanism(law, want):
    rec = record(law, noise=0.01)
    sel = select_terms(rec.x, rec.v, rec.force - MASS * rec.a)
    assert sel.terms == want, sel.explanation
    assert sel.explanation.startswith(f"chose {' + '.join(want)}")
    assert "held-out" in sel.explanation and "Stopped" in sel.explanation
    bics = [c.bic for c in sel.ranking]
    assert bics == sorted(bics)
    assert [c.terms for c in sel.path][-1] == want


def test_selection_finds_friction_plus_bumpers():
    rec = record(BUMPERS, noise=0.005, duration=6.0)
    sel = select_terms(rec.x, rec.v, rec.force - MASS * rec.a,
                       candidates=("coulomb", "cubic", "deadband"))
    assert set(sel.terms) == {"linear", "coulomb", "deadband"}, sel.explanation


def test_selection_with_the_mass_unknown():
    rec = record(FRICTION, noise=0.005)
    sel = select_terms(rec.x, rec.v, rec.force, a=rec.a, candidates=("coulomb", "cubic"))
    assert sel.terms == ("linear", "coulomb")
    assert all(c.n_params >= 3 for c in sel.ranking)  # the mass is a parameter of each model


def test_selection_rejects_bad_arguments():
    rec = record(FRICTION)
    with pytest.raises(InputError, match="spring"):
        select_terms(rec.x, rec.v, rec.force, candidates=("spring",))
    with pytest.raises(InputError, match="n_folds"):
        select_terms(rec.x, rec.v, rec.force, n_folds=1)
    with pytest.raises(InputError, match="too few"):
        select_terms(rec.x[:30], rec.v[:30], rec.force[:30])


# -- the pipeline ---------------------------------------------------------------------------------
def test_identify_with_the_mass_given(tmp_path):
    rec = record(BUMPERS, noise=0.002)
    ident = identify(rec, mass=MASS, terms=["linear", "coulomb", "deadband"], drift=False)
    got = {f"{t.type}.{p}": getattr(t, p) for t in ident.joint.surface.terms for p in t.PARAMS}
    want = {f"{t.type}.{p}": getattr(t, p) for t in BUMPERS.terms for p in t.PARAMS}
    for name in ("linear.k", "coulomb.fc", "deadband.gap", "deadband.k"):
        assert got[name] == pytest.approx(want[name], rel=0.01), name
    assert not ident.mass_estimated and ident.joint.test_mass is None
    np.testing.assert_allclose(ident.f_net, rec.force - MASS * rec.a)
    # the table is the map, the residual map is noise only
    assert ident.joint.table.force_grid.shape == (20, 20)
    ok = ident.residual.valid
    assert np.all(np.abs(ident.residual.mean[ok]) < 6 * ident.fit.rms / np.sqrt(
        ident.residual.count[ok]) + 0.05)
    assert ident.map_fit is not None and ident.map_fit.method == "cells"
    # the joint file round trip
    save_joint(ident.joint, tmp_path / "j.json")
    back = load_joint(tmp_path / "j.json")
    assert back.surface.force(1e-3, 0.1) == pytest.approx(ident.joint.surface.force(1e-3, 0.1))
    assert back.meta["grid"] == [20, 20] and back.meta["mass_used"] == MASS


def test_identify_estimates_the_mass():
    rec = record(FRICTION, noise=0.002, f_drive=9.0)
    ident = identify(rec, terms="linear,coulomb", drift=False)
    assert ident.mass_estimated
    tm = ident.joint.test_mass
    assert abs(tm.value - MASS) < 4 * tm.std + 1e-9 and tm.std < 0.01 * MASS
    assert ident.mass == tm.value
    assert ident.summary()["mass"]["estimated"] is True


def test_identify_auto():
    rec = record(CUBIC, noise=0.005)
    ident = identify(rec, mass=MASS, terms="auto", drift=False, fit_cells=False)
    assert [t.type for t in ident.joint.surface.terms] == ["linear", "cubic"]
    assert ident.selection is not None and "chose linear + cubic" in ident.joint.meta["selection"]
    assert ident.map_fit is None


@pytest.mark.parametrize("kw, match", [
    ({"mass": -1.0}, "mass"),
    ({"mass": float("nan")}, "mass"),
    ({"grid": 1}, "grid"),
    ({"terms": "linear,spring"}, "spring"),
])
def test_identify_rejects_bad_arguments(kw, match):
    args = {"mass": MASS, "terms": ["linear"], "drift": False}
    args.update(kw)
    with pytest.raises(InputError, match=match):
        identify(record(FRICTION), **args)


# -- acceptance on the virtual rig (the foundation issue's "done when") ---------------------
# Records set up like the paper's: paper_instruments (0.5 % noise of each channel's RMS,
# delays up to 0.5 ms, 1 % gains, Bessel filters, drifting accelerometer), the chain
# calibrated on a 1 kg proof mass, drives at 5 Hz (below the 11 Hz resonance).
def _acceptance_setups():
    from joints.rig import Bumpers, CubicSpring, Flexure, Friction, LVTFriction, Rig, paper_flexure

    lvt = LVTFriction(fc=0.6, v_slip=0.005)
    k = paper_flexure(MASS).k
    return {
        "linear": (Rig(mass=MASS, elements=(Flexure(k=k, c=3.0), lvt)), ("linear", "coulomb"),
                   20.0, {"linear.k": IDENT_K_REL, "linear.c": IDENT_C_REL}),
        "friction": (Rig(mass=MASS).attach(Friction(fc=6.0, v_slip=0.05), lvt),
                     ("linear", "coulomb", "coulomb"), 30.0,
                     {"linear.k": IDENT_K_REL, "coulomb#1.fc": IDENT_FC_REL}),
        "cubic": (Rig(mass=MASS).attach(CubicSpring(k3=4.5e9), lvt), ("linear", "cubic", "coulomb"),
                  25.0, {"linear.k": IDENT_K_REL, "cubic.k3": IDENT_K3_REL}),
        "bumpers": (Rig(mass=MASS).attach(Friction(fc=5.0, v_slip=0.05),
                                          Bumpers(gap=0.5e-3, k=1.5e4, c=15.0), lvt),
                    ("linear", "coulomb", "coulomb", "deadband"), 40.0,
                    {"linear.k": IDENT_K_REL, "coulomb#1.fc": IDENT_FC_REL,
                     "deadband.gap": IDENT_GAP_REL, "deadband.k": IDENT_KCONTACT_REL}),
    }


ACC_FS, ACC_DURATION = 2500.0, 8.0


@pytest.fixture(scope="module")
def chains():
    """Three instrument chains (delays and gains differ) and their calibrations."""
    from joints.measure.calibration import calibrate
    from joints.measure.instruments import paper_instruments
    from joints.rig import calibration_run

    out = {}
    for seed in (11, 12, 13):
        inst = paper_instruments(seed=seed)
        cal_run = calibration_run(inst, ACC_FS, ACC_DURATION, seed, proof_mass=1.0)
        out[seed] = (inst, calibrate(cal_run.record, 1.0))
    return out


@pytest.mark.parametrize("seed", [11, 12, 13])
@pytest.mark.parametrize("config", ["linear", "friction", "cubic", "bumpers"])
def test_acceptance_on_the_virtual_rig(chains, config, seed):
    from cases.paper.compare import keyed
    from joints.rig import run_rig
    from joints.rig.drives import RampedSine

    rig, terms, force, targets = _acceptance_setups()[config]
    inst, cal = chains[seed]
    # 10.618 cycles per ramp: successive spirals interleave and fill the (x, v) plane
    run = run_rig(rig, RampedSine(amplitude=force, frequency=5.0, ramp_period=10.618 / 5.0), inst,
                  ACC_FS, ACC_DURATION, seed + 100)
    assert run.truth.drift, "the accelerometer must drift in this test"
    ident = identify(run.record, mass=MASS, calibration=cal, terms=list(terms))
    truth, got = keyed(run.truth.surface), keyed(ident.fit.surface)
    for key, tol in targets.items():
        assert got[key][0] == pytest.approx(truth[key][0], rel=tol), (key, got[key], truth[key])
