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

DT = 5e-5   # [s] RK4 step of the friction checks (converged to HB_STEP_CONVERGED, asserted below)
# The deadband's contact is a kink in the force: the compiled core's fixed-step RK4 crosses it
# inside a step, where its error is O(h^2), so its discrete map is itself non-smooth at that
# scale.  Measured near the contact onset (10.38 Hz): at a 4.8e-5 s step the motion settles
# into a period-3 cycle whose period-to-period change stays at 3.3e-6 of the range (8.8e-5 at
# 5e-5 s), which never meets a 1e-7 repeat tolerance; halving the step removes it there, but
# such residual cycles appear at other points and steps (15.79 Hz: about 1e-5 of the range at
# 1.25e-5 s, 2e-15 at 6.25e-6 s).  The deadband checks therefore run at a finer step,
# converged to HB_STEP_CONVERGED (asserted below), and take a period as repeating at 1e-5 of
# the range (still 100 x below the 1e-3 agreement asked).
DT_DEADBAND = 6.25e-6
TOL = {"deadband": 1e-5}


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
    # near the resonance peak the contact is hit hard: 13 harmonics were measured 2.2e-3 of
    # the peak off 25 (at 18.91 Hz, 25 harmonics 6.1e-4 off the time integration there)
    "deadband": (deadband_boom(), 4.0, (8.0, 22.0), 25, 1024),
}
STEP = {"deadband": DT_DEADBAND}


def _check_curve(boom, force, band, H, nt, dt=DT, tol=1e-7):
    pb = solve.problem(boom, "orbit", 2, H, nt)
    br = cont.frequency_response(pb, force, *band, points=60)
    assert br.success
    amp = br.amplitude()
    peak = float(np.max(amp))
    # 20 points spread over the stable part (an unstable one leaves for another branch), 3 or
    # more points from a turning point (a multiplier near 1 there: critical slowing down)
    turns = np.array([tp["index"] for tp in br.turning] or [-100])
    stable = np.array([i for i in np.flatnonzero(br.stable) if np.min(np.abs(turns - i)) >= 3])
    picks = stable[np.unique(np.linspace(0, stable.size - 1, 20).round().astype(int))]
    assert picks.size == 20
    worst = 0.0
    for i in picks:
        f = float(br.frequency[i])
        x0, v0 = validate.start_from(br.Q[i], 2 * math.pi * f)
        p = validate.steady_state(boom, "orbit", 2, force, f, x0=x0, v0=v0, dt=dt, tol=tol)
        assert p.converged
        worst = max(worst, float(np.max(np.abs(p.amplitude() - amp[i]))) / peak)
    return br, worst


@pytest.mark.slow
@pytest.mark.parametrize("name", [
    "friction", "ideal friction, regularised v_slip = 0.02 m/s",
    "deadband",
])
def test_hb_matches_time_integration_at_20_points(name):
    boom, force, band, H, nt = CASES[name]
    _, worst = _check_curve(boom, force, band, H, nt, STEP.get(name, DT), TOL.get(name, 1e-7))
    assert worst < HB_NONSMOOTH_PEAK


@pytest.mark.slow
def test_time_step_of_the_checks_is_converged():
    # friction at DT; the deadband at DT_DEADBAND (at DT it was measured 3.0e-4 of the peak
    # off its halved step)
    for name in ("friction", "deadband"):
        boom, force, band, H, nt = CASES[name]
        dt, tol = STEP.get(name, DT), TOL.get(name, 1e-8)
        pb = solve.problem(boom, "orbit", 2, H, nt)
        br = cont.frequency_response(pb, force, *band, points=30)
        # the largest stable motion 3 or more points from a turning point (as the checks)
        turns = np.array([tp["index"] for tp in br.turning] or [-100])
        ok = [i for i in np.flatnonzero(br.stable) if np.min(np.abs(turns - i)) >= 3]
        i = max(ok, key=lambda k: br.amplitude()[k, 1])
        f = float(br.frequency[i])
        x0, v0 = validate.start_from(br.Q[i], 2 * math.pi * f)
        a = validate.steady_state(boom, "orbit", 2, force, f, x0=x0, v0=v0, dt=dt, tol=tol)
        b = validate.steady_state(boom, "orbit", 2, force, f, x0=x0, v0=v0, dt=dt / 2, tol=tol)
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
