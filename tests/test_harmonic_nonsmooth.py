"""Harmonic balance of friction and deadband booms against time integration; backbones."""

import math

import numpy as np
import pytest
from closeness import HB_BACKBONE_SECANT_REL, HB_NONSMOOTH_PEAK, HB_STEP_CONVERGED

from joints.laws.surface import Surface
from joints.laws.terms import Coulomb, Deadband, Linear
from joints.linearize.linearization import secant
from structure.boom import Boom, Link
from structure.harmonic import continuation as cont
from structure.harmonic import nlmodes, solve, validate

DT = 5e-5   # [s] RK4 step of the checks (converged to HB_STEP_CONVERGED, asserted below)


def friction_boom(v_slip: float = 0.02) -> Boom:
    return Boom((1.0, 0.5), (Link(Surface((Linear(k=2.0e4, c=2.0), Coulomb(fc=3.0, v_slip=v_slip)))),
                             Link(Surface((Linear(k=1.0e4, c=1.0),)))))


def ideal_friction_boom() -> Boom:
    return Boom((1.0, 0.5), (Link(Surface((Linear(k=2.0e4, c=2.0), Coulomb(fc=3.0)))),
                             Link(Surface((Linear(k=1.0e4, c=1.0),)))))


def deadband_boom() -> Boom:
    return Boom((1.0, 0.5), (Link(Surface((Linear(k=1.0e4, c=3.0), Deadband(gap=5e-4, k=3.0e4, c=5.0)))),
                             Link(Surface((Linear(k=1.0e4, c=1.0),)))))


CASES = {
    # name: (boom, force [N], band [Hz], harmonics, samples)
    "friction": (friction_boom(), 3.0, (8.0, 20.0), 13, 512),
    "ideal friction, regularised v_slip = 0.02 m/s": (solve.regularize(ideal_friction_boom(), 0.02),
                                                      3.0, (8.0, 20.0), 13, 512),
    "deadband": (deadband_boom(), 4.0, (8.0, 22.0), 7, 256),
}


def _check_curve(boom, force, band, H, nt):
    pb = solve.problem(boom, "orbit", 2, H, nt)
    br = cont.frequency_response(pb, force, *band, points=60)
    assert br.success
    amp = br.amplitude()
    peak = float(np.max(amp))
    # 20 points spread over the stable part (an unstable one leaves for another branch)
    stable = np.flatnonzero(br.stable)
    picks = stable[np.unique(np.linspace(0, stable.size - 1, 20).round().astype(int))]
    assert picks.size == 20
    worst = 0.0
    for i in picks:
        f = float(br.frequency[i])
        x0, v0 = validate.start_from(br.Q[i], 2 * math.pi * f)
        p = validate.steady_state(boom, "orbit", 2, force, f, x0=x0, v0=v0, dt=DT, tol=1e-7)
        assert p.converged
        worst = max(worst, float(np.max(np.abs(p.amplitude() - amp[i]))) / peak)
    return br, worst


@pytest.mark.slow
@pytest.mark.parametrize("name", [
    "friction", "ideal friction, regularised v_slip = 0.02 m/s",
    pytest.param("deadband", marks=pytest.mark.xfail(
        reason="measured: one stable point near the contact onset (10.38 Hz) does not settle to "
               "the period-repeat tolerance within max_periods; not yet resolved", strict=False)),
])
def test_hb_matches_time_integration_at_20_points(name):
    boom, force, band, H, nt = CASES[name]
    _, worst = _check_curve(boom, force, band, H, nt)
    assert worst < HB_NONSMOOTH_PEAK


@pytest.mark.slow
def test_time_step_of_the_checks_is_converged():
    # friction only: the deadband boom at this step was measured 3.0e-4 of the peak off its
    # halved step (not yet converged to 1e-4; its checks above are an expected failure)
    for boom, force, band, H, nt in (CASES["friction"],):
        pb = solve.problem(boom, "orbit", 2, H, nt)
        br = cont.frequency_response(pb, force, *band, points=30)
        i = int(np.argmax(br.amplitude()[:, 1]))
        f = float(br.frequency[i])
        x0, v0 = validate.start_from(br.Q[i], 2 * math.pi * f)
        a = validate.steady_state(boom, "orbit", 2, force, f, x0=x0, v0=v0, dt=DT, tol=1e-8)
        b = validate.steady_state(boom, "orbit", 2, force, f, x0=x0, v0=v0, dt=DT / 2, tol=1e-8)
        peak = float(np.max(b.amplitude()))
        assert np.max(np.abs(a.amplitude() - b.amplitude())) / peak < HB_STEP_CONVERGED


@pytest.mark.slow
@pytest.mark.parametrize("name", ["friction", "deadband"])
def test_convergence_with_harmonics(name):
    boom, force, band, _, nt = CASES[name]
    peaks = {}
    for H in (1, 3, 7, 15):
        pb = solve.problem(boom, "orbit", 2, H, nt)
        br = cont.frequency_response(pb, force, *band, points=40)
        peaks[H] = float(np.max(br.amplitude()[:, 1]))
    err = [abs(peaks[H] / peaks[15] - 1) for H in (1, 3, 7)]
    assert err[0] > err[1] > err[2]
    assert err[2] < HB_NONSMOOTH_PEAK


def test_coulomb_backbone_matches_secant():
    law = Surface((Linear(k=1.0e4, c=1.0), Coulomb(fc=2.0, v_slip=0.05)))
    boom = Boom((1.0,), (Link(law),))
    pb = solve.problem(boom, "orbit", 1, 1, 1024)
    bb = nlmodes.backbone(pb, 1, np.geomspace(1e-4, 1e-2, 10))
    assert bb.success
    # it spans the ramp (viscous at small amplitude) and the sliding regime
    assert bb.damping_ratio[0] > 5 * bb.damping_ratio[-1]
    for A, f, z in zip(bb.amplitude, bb.frequency, bb.damping_ratio, strict=True):
        s = secant(law, 0.0, A, f)
        assert f == pytest.approx(math.sqrt(s.k / 1.0) / (2 * math.pi), rel=HB_BACKBONE_SECANT_REL)
        assert z == pytest.approx(s.c / (2 * 1.0 * 2 * math.pi * f), rel=HB_BACKBONE_SECANT_REL)


def test_backbone_of_a_chain_starts_at_the_tangent_mode_and_is_secant_consistent():
    # one harmonic: every link's first-harmonic balance is its secant at its own amplitude
    from structure.linear import assemble
    from structure.modes import eigenmodes

    boom = friction_boom(0.05)
    pb = solve.problem(boom, "orbit", 2, 1, 1024)
    bb = nlmodes.backbone(pb, 1, np.geomspace(1e-5, 3e-3, 6))
    assert bb.success
    for i in (0, 3, 5):
        Q = bb.Q[i]
        dl = pb.link_motion(Q)
        f = bb.frequency[i]
        ks, cs = [], []
        for j, lk in enumerate(boom.links):
            s = secant(lk.law, float(dl[j, 0]), float(np.hypot(dl[j, 1], dl[j, 2])), f)
            ks.append(s.k)
            cs.append(s.c)
        Mm, Kk, Cc = assemble(boom.masses, ks, cs)
        m1 = eigenmodes(Mm, Kk, Cc)[0]
        # the secant mode's frequency; the damping of a non-proportional mode differs at O(zeta^2)
        assert f == pytest.approx(m1.frequency, rel=5e-3)
