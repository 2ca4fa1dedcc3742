"""Stribeck friction, the law added through the registry alone: identification, automatic
choice, linearization and discovery on rig records with a known truth.

(The C core, the FMU, the packed arrays and the energy split of every registered law,
Stribeck included, are covered by tests/test_registry.py.)
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from joints.effects.library import rank_effects
from joints.identify.pipeline import identify
from joints.laws.surface import Surface
from joints.laws.terms import Coulomb, Linear, Stribeck
from joints.linearize.linearization import secant
from joints.measure.instruments import paper_instruments
from joints.rig import Rig, run_rig
from joints.rig.drives import RampedSine

TRUTH = Stribeck(fc=3.0, fs=6.0, vs=0.03, v_slip=0.002)
# parameters of a ramped-sine rig test at 0.5 % noise: least squares on ~10^4 samples, whose
# stds come out at 0.2-0.7 %; 3 % is the bound for friction-like parameters
PARAM_REL = 0.03


@pytest.fixture(scope="module")
def record():
    inst = paper_instruments(seed=1, max_delay=0.0, gain_error=0.0)
    run = run_rig(Rig().attach(TRUTH), RampedSine(amplitude=30.0, frequency=5.0), inst,
                  fs=1000.0, duration=6.0, seed=2)
    return run.record


def test_fit_recovers_the_stribeck_curve(record):
    res = identify(record, mass=2.0, terms=("linear", "stribeck"))
    got = {t.type: t for t in res.joint.surface.terms}["stribeck"]
    for p in ("fc", "fs", "vs"):
        assert abs(getattr(got, p) - getattr(TRUTH, p)) <= PARAM_REL * getattr(TRUTH, p), p


def test_auto_selection_puts_stribeck_in_place_of_coulomb(record):
    res = identify(record, mass=2.0, terms="auto")
    types = res.joint.surface.types()
    assert "stribeck" in types and "coulomb" not in types
    assert "coulomb -> stribeck" in res.selection.explanation


def test_effect_library_names_stribeck_and_refuses_an_inverted_curve(record):
    t = record.t
    x, v = record.x, record.v
    # the library searches vs with an ideal step (v_slip = 0): the law it can name
    ideal = TRUTH.replace(v_slip=0.0)
    f = Surface((Linear(k=9553.78),)).force(x, v) + ideal.force(x, v)
    noise = np.random.default_rng(3).normal(0.0, 0.05, t.size)
    ranking = rank_effects(x, v, f + noise, Surface((Linear(k=9553.78),)), t=t)
    assert ranking.winner is not None and ranking.winner.effect.type == "stribeck"
    # a microslip ramp: Stribeck could mimic it only with fs < fc, which it may not
    ramp = Coulomb(fc=4.0, v_slip=0.02)
    r2 = rank_effects(x, v, ramp.force(x, v) + noise, Surface(()), t=t)
    assert r2.winner is not None and r2.winner.effect.type == "coulomb"
    strib = [c for c in r2.candidates if c.effect.type == "stribeck"]
    assert strib and ("not physical" in strib[0].evidence or not strib[0].accepted)


@pytest.mark.parametrize("amp", [1e-3, 5e-3])
def test_secant_is_the_first_harmonic_of_the_law(amp):
    """Describing function of Stribeck friction against the first harmonic by a fine
    trapezoidal sum over one cycle (the law's kinks are resolved by 2^16 samples)."""
    f_hz = 5.0
    w = 2 * math.pi * f_hz
    th = np.linspace(0.0, 2 * math.pi, 2**16, endpoint=False)
    f = TRUTH.force(amp * np.cos(th), -amp * w * np.sin(th))
    k_ref = np.mean(f * np.cos(th)) * 2 / amp
    c_ref = -np.mean(f * np.sin(th)) * 2 / (amp * w)
    lin = secant(Surface((TRUTH,)), 0.0, amp, f_hz)
    assert lin.k == pytest.approx(k_ref, abs=1e-6 * abs(c_ref) * w)
    assert lin.c == pytest.approx(c_ref, rel=1e-5)
    # more friction than Coulomb at fc, less than Coulomb at fs
    assert 4 * TRUTH.fc / (math.pi * amp * w) < lin.c < 4 * TRUTH.fs / (math.pi * amp * w)
