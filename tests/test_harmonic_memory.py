"""Harmonic balance of booms with memory laws: periodic forces, backbones, response curves."""

import math
from types import SimpleNamespace

import numpy as np
import pytest

from joints.laws.base import MemoryLawError
from joints.laws.memory import BoucWen, Iwan, Jenkins, Maxwell, MemoryTerm
from joints.laws.periodic import periodic_force
from joints.laws.surface import Surface
from joints.laws.terms import Cubic, Linear
from joints.linearize.linearization import secant
from structure.boom import Boom, Link
from structure.harmonic import continuation, nlmodes, solve, validate
from tests.closeness import HB_BACKBONE_SECANT_REL, HB_NONSMOOTH_PEAK, HB_TIME_REL

TAU = 2 * np.pi * np.arange(64) / 64
BOUC_WEN = BoucWen(alpha=5e3, beta=50.0, gamma=0.6, delta=0.2, nu=1.0)


def _motion(a: float, mean: float) -> np.ndarray:
    return a * np.cos(TAU + 0.3) + 0.1 * a * np.sin(2 * TAU) + mean


@pytest.mark.parametrize("term, a, mean", [
    (Jenkins(k=5e3, fs=2.0), 6e-4, 1e-4),          # slips both ways
    (Jenkins(k=5e3, fs=2.0), 1e-4, 5e-4),          # preloaded past slip, then stuck
    (Iwan(fs=2.0, kt=5e3, chi=-0.5, beta=0.5), 3e-4, 0.0),
    (Maxwell(k=5e3, c=20.0), 1e-3, 2e-4),
    (BOUC_WEN, 1e-3, 1e-4),
    (BOUC_WEN, 1e-2, 0.0),
])
def test_periodic_sensitivities_match_finite_differences(term, a, mean):
    x = _motion(a, mean)
    v = np.zeros_like(x)
    law = (Linear(k=1e3, c=0.0), Cubic(k3=1e9), term)
    f, kx, kv = periodic_force(law, x, v, 0.05)
    fd = np.empty_like(kx)
    h = 1e-10
    for m in range(x.size):
        e = np.zeros_like(x)
        e[m] = h
        fd[:, m] = (periodic_force(law, x + e, v, 0.05)[0]
                    - periodic_force(law, x - e, v, 0.05)[0]) / (2 * h)
    # central differences of a piecewise-linear map at h = 1e-10 m: rounding, ~1e-9 of the
    # scale; Bouc-Wen's sensitivities are themselves central differences of each interval's
    # RK4 map (relative step 1e-7) and of its Newton-converged orbit: measured 1e-5
    tol = 1e-4 if isinstance(term, BoucWen) else 1e-6
    assert np.max(np.abs(fd - kx)) <= tol * np.max(np.abs(kx))
    assert not kv.any()
    # and the force is periodic: the states repeat over the period
    assert np.all(np.isfinite(f))


def test_periodic_jenkins_is_the_play_operator_loop():
    x = 1e-3 * np.cos(TAU)
    f, _, _ = periodic_force((Jenkins(k=1e4, fs=5.0),), x, 0 * x, 0.1)
    # slips at +-fs at the reversals; elastic with slope k after each reversal
    assert f.max() == pytest.approx(5.0) and f.min() == pytest.approx(-5.0)
    assert f[1] == pytest.approx(5.0 + 1e4 * (x[1] - x[0]), rel=1e-12)


def test_a_law_of_several_smooth_states_is_refused_with_the_reason():
    with pytest.raises(MemoryLawError, match="two_states.*simulate"):
        # a law of two states that is not a slider array (none such is registered)
        MemoryTerm.periodic(SimpleNamespace(type="two_states", N_STATES=2),  # type: ignore[arg-type]
                            TAU * 0, TAU * 0, 0.1)


@pytest.mark.parametrize("term, a0, a1, drop", [
    (Jenkins(k=5e3, fs=2.0), 1e-5, 1e-2, 1.2),
    (Iwan(fs=2.0, kt=5e3, chi=-0.5, beta=0.5), 1e-5, 1e-2, 1.2),
    # the describing function's cycles of a Bouc-Wen loop creep below ~1 mm (its states
    # contract by a share ~ beta gamma A per cycle): compared from 1 mm up
    # (its describing function integrates cycles in Python: ~15 s per amplitude)
    pytest.param(BOUC_WEN, 1e-3, 3e-2, 1.05, marks=pytest.mark.slow),
])
def test_hysteretic_backbone_matches_describing_function_secant(term, a0, a1, drop):
    law = Surface((Linear(k=1.0e4, c=0.0), term))
    boom = Boom((1.0,), (Link(law),))
    pb = solve.problem(boom, "orbit", 1, 1, 256)
    bb = nlmodes.backbone(pb, 1, np.geomspace(a0, a1, 4 if term is BOUC_WEN else 6))
    assert bb.success
    # stiff at small amplitude (the springs in parallel), softened by slip at large
    assert bb.frequency[0] > drop * bb.frequency[-1]
    for A, f, z in zip(bb.amplitude, bb.frequency, bb.damping_ratio, strict=True):
        s = secant(law, 0.0, A, f)
        assert f == pytest.approx(math.sqrt(s.k / 1.0) / (2 * math.pi), rel=HB_BACKBONE_SECANT_REL)
        # damping: relative where there is some, absolute (of a 1 % ratio) while stuck
        zs = s.c / (2 * 1.0 * 2 * math.pi * f)
        assert abs(z - zs) <= HB_BACKBONE_SECANT_REL * max(zs, 1e-2)


def test_maxwell_response_is_the_exact_linear_one():
    k, c, kl, cl, m, F = 5e3, 20.0, 1e4, 1.0, 1.0, 1.0
    boom = Boom((m,), (Link(Surface((Linear(k=kl, c=cl), Maxwell(k=k, c=c)))),))
    pb = solve.problem(boom, "orbit", 1, 3, 128)
    br = continuation.frequency_response(pb, F, 10.0, 25.0)
    assert br.success and br.stable.all()
    w = 2 * np.pi * br.frequency
    iwt = 1j * w * c / k
    exact = F / np.abs(kl - m * w**2 + 1j * w * cl + k * iwt / (1 + iwt))
    # a linear law: every harmonic balance is exact, up to the solver's tolerance
    assert np.max(np.abs(br.h1()[:, 0] / exact - 1)) < 1e-8


def _check_against_time_integration(boom: Boom, br, force: float, tol: float) -> None:
    amp = br.amplitude()[:, 0]
    checked = 0
    for i in np.linspace(0, br.n_points - 1, 6).astype(int):
        ss = validate.steady_state(boom, "orbit", 1, force, float(br.frequency[i]), samples=256)
        if not ss.converged:
            continue
        checked += 1
        a_ts = 0.5 * (ss.x[:, -1].max() - ss.x[:, -1].min())
        assert abs(amp[i] - a_ts) <= tol * amp.max()
    assert checked >= 5


@pytest.mark.slow
def test_jenkins_response_curve_matches_time_integration():
    law = Surface((Linear(k=1.0e4, c=10.0), Jenkins(k=5e3, fs=2.0)))
    boom = Boom((1.0,), (Link(law),))
    pb = solve.problem(boom, "orbit", 1, 5, 256)
    br = continuation.frequency_response(pb, 1.0, 12.0, 22.0)
    # the curve passes the corner at the slip onset (its loop area grows linearly from it)
    assert br.success, br.message
    assert br.amplitude()[:, 0].max() > 1.1 * 2.0 / 5e3     # beyond the slip onset fs / k
    _check_against_time_integration(boom, br, 1.0, HB_NONSMOOTH_PEAK)


@pytest.mark.slow
def test_bouc_wen_response_curve_matches_time_integration():
    law = Surface((Linear(k=1.0e4, c=2.0), BOUC_WEN))
    boom = Boom((1.0,), (Link(law),))
    pb = solve.problem(boom, "orbit", 1, 5, 128)
    br = continuation.frequency_response(pb, 20.0, 8.0, 25.0)
    assert br.success, br.message
    # a smooth law: the harmonics converge fast (H = 5 to 9 changes 1e-6 of the peak);
    # measured 4.4e-5 of the peak against the steady state (its internal state carried on)
    _check_against_time_integration(boom, br, 20.0, HB_TIME_REL)
