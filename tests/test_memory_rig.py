"""Memory laws on the virtual rig (ground truth), and identifying them from rig records.

The rig integrates a memory law with the law's own ``state_rate`` / ``force_state``
(:mod:`joints.rig.states`); the identification fits it along the measured path
(:mod:`joints.identify.memory`).  Records are set up like the paper's: ``paper_instruments``
(0.5 % noise of each channel's RMS, delays up to 0.5 ms, 1 % gains, Bessel filters, drifting
accelerometer), the chain calibrated on a 1 kg proof mass.
"""

from __future__ import annotations

import numpy as np
import pytest

from tests.closeness import (
    IWAN_BETA_REL,
    IWAN_CHI_REL,
    JENKINS_PATH_AGREE,
    MEMORY_PARAM_REL,
    MEMORY_PREDICT_NRMSE,
    MEMORY_RIG_AGREE,
    MEMORY_SHAPE_REL,
)

MASS = 2.0
FS = 2000.0


def _cal(seed):
    from joints.measure.calibration import calibrate
    from joints.measure.instruments import paper_instruments
    from joints.rig import calibration_run

    inst = paper_instruments(seed=seed)
    return inst, calibrate(calibration_run(inst, FS, 4.0, seed, proof_mass=1.0).record, 1.0)


def _setup(law, seed):
    """(rig, identification drive, other drive, truth keys) of a seeded case."""
    from joints.laws.memory import BoucWen, Iwan, Jenkins, Maxwell
    from joints.rig import Rig
    from joints.rig.drives import BandLimitedRandom, RampedSine

    rng = np.random.default_rng(seed)
    if law in ("iwan", "bouc_wen"):
        # the Jenkins case's drives: the ramp takes the loops from microslip at its troughs
        # to macroslip (Iwan: phi_max ~ 0.7 mm) / saturation (Bouc-Wen: z_max / alpha ~
        # 0.3 mm) at its peaks (x amplitude up to ~3 mm)
        drive = RampedSine(amplitude=25.0, frequency=5.0, ramp_period=10.618 / 5.0)
        other = RampedSine(amplitude=18.0, frequency=7.0, ramp_period=10.618 / 7.0)
        if law == "iwan":
            p = {"fs": 4.0 * rng.uniform(0.8, 1.2), "kt": 1.5e4 * rng.uniform(0.8, 1.2),
                 "chi": -0.5 + rng.uniform(-0.15, 0.15), "beta": 0.1 * rng.uniform(0.8, 1.2)}
            return Rig(mass=MASS).attach(Iwan(**p)), drive, other, p
        p = {"alpha": 1.5e4 * rng.uniform(0.8, 1.2), "beta": 1.0,
             "gamma": 2e3 * rng.uniform(0.8, 1.2), "delta": 1e3 * rng.uniform(0.8, 1.2),
             "nu": 1.0}
        return Rig(mass=MASS).attach(BoucWen(**p)), drive, other, p
    if law == "jenkins":
        k, fs = 1.5e4 * rng.uniform(0.8, 1.2), 4.0 * rng.uniform(0.8, 1.2)
        rig = Rig(mass=MASS).attach(Jenkins(k=k, fs=fs))
        # 10.618 cycles per ramp: successive spirals interleave and fill the (x, v) plane
        drive = RampedSine(amplitude=25.0, frequency=5.0, ramp_period=10.618 / 5.0)
        other = RampedSine(amplitude=18.0, frequency=7.0, ramp_period=10.618 / 7.0)
        return rig, drive, other, {"k": k, "fs": fs}
    k, c = 4000.0 * rng.uniform(0.8, 1.2), 40.0 * rng.uniform(0.8, 1.2)
    rig = Rig(mass=MASS).attach(Maxwell(k=k, c=c))
    # corner 1 / (2 pi tau) ~ 16 Hz: the random drive's band 2-40 Hz is within a decade of it
    drive = BandLimitedRandom(rms=15.0, f_lo=2.0, f_hi=40.0, duration=4.0, seed=seed)
    other = RampedSine(amplitude=30.0, frequency=20.0, ramp_period=1.0)
    return rig, drive, other, {"k": k, "c": c}


def _case(law, seed):
    """Identify ``law`` on a seeded rig record and predict a record of another drive."""
    from joints.identify.memory import LAW_KIND
    from joints.identify.pipeline import identify, prepare
    from joints.rig import run_rig
    from structure.discover.compare import rig_boom
    from structure.refine.score import score

    inst, cal = _cal(seed)
    rig, drive, other, truth = _setup(law, seed)
    # oversample fixed: 4000-8000 steps per second of record keep step * rate <= 0.13
    ovs = 2 if law == "maxwell" else 1
    fs = FS / 2 if law == "maxwell" else FS
    run = run_rig(rig, drive, inst, fs, 4.0, seed + 100, oversample=ovs)
    ident = identify(run.record, mass=MASS, calibration=cal, terms="auto")
    mem = [t for t in ident.fit.surface.terms if t.N_STATES]
    run2 = run_rig(rig, other, inst, fs, 3.0, seed + 200, oversample=ovs)
    rec2, _ = prepare(run2.record, cal)
    sc = score(rig_boom(ident.fit.surface, MASS), rec2, substeps=8)
    return ident, mem, truth, sc.channel("x").nrmse, LAW_KIND


#: per law, parameters held to another tolerance than MEMORY_PARAM_REL (tests/closeness.py)
PARAM_TOL = {("iwan", "chi"): IWAN_CHI_REL, ("iwan", "beta"): IWAN_BETA_REL,
             ("bouc_wen", "gamma"): MEMORY_SHAPE_REL, ("bouc_wen", "delta"): MEMORY_SHAPE_REL,
             ("bouc_wen", "nu"): MEMORY_SHAPE_REL}


def _identifiable(law, p):
    """The parameters compared: Bouc-Wen's gamma and delta as beta gamma and beta delta (only
    the products enter the law; the fit holds beta = 1)."""
    p = dict(p)
    if law == "bouc_wen":
        p["gamma"], p["delta"] = p["beta"] * p["gamma"], p["beta"] * p["delta"]
        del p["beta"]
    return p


def _check(law, seed):
    ident, mem, truth, nrmse, kinds = _case(law, seed)
    assert not ident.memory.single_valued
    assert ident.memory.kind == kinds[law], ident.memory.lines()
    assert [t.type for t in mem] == [law], (ident.fit.surface.terms,
                                            ident.memory_choice and ident.memory_choice.explanation)
    got, truth = _identifiable(law, mem[0].params), _identifiable(law, truth)
    std = mem[0].std
    print(f"{law} seed {seed}: kind {ident.memory.kind}, ratio {ident.memory.scatter_ratio:.3g}, "
          + ", ".join(f"{p} {got[p]:.5g} (truth {v:.5g}, {got[p] / v - 1:+.2%}, std "
                      f"{std.get(p, 0.0):.2g})" for p, v in truth.items())
          + f", other drive NRMSE x {nrmse:.3%}; "
          + (ident.memory_choice.explanation if ident.memory_choice else ""))
    for p, val in truth.items():
        tol = PARAM_TOL.get((law, p), MEMORY_PARAM_REL)
        assert got[p] == pytest.approx(val, rel=tol), (p, got, truth)
    assert nrmse < MEMORY_PREDICT_NRMSE, nrmse
    if law == "iwan":
        _check_iwan_describing_function(mem[0], truth)


def _check_iwan_describing_function(got, truth):
    """What the Iwan law does where its parameters trade: k_eq and c_eq at 0.3, 1 and 3
    phi_max (5 Hz) against the truth's (exact describing functions of the discretised law)."""
    from joints.laws.memory import Iwan, iwan_elements

    ref = Iwan(**truth)
    phim = iwan_elements(ref.fs, ref.kt, ref.chi, ref.beta)[2]
    w = 2 * np.pi * 5.0
    for r in (0.3, 1.0, 3.0):
        kg, cg = got.secant(r * phim, w)
        kr, cr = ref.secant(r * phim, w)
        print(f"  A = {r:g} phi_max: k_eq {kg / kr - 1:+.2%}, c_eq {cg / cr - 1:+.2%}")
        assert kg == pytest.approx(kr, rel=MEMORY_PARAM_REL), (r, kg, kr)
        # in microslip the loop's area sits in its rounded ends, nearest the noise of x
        tol = MEMORY_PARAM_REL if r >= 1.0 else MEMORY_SHAPE_REL
        assert cg == pytest.approx(cr, rel=tol), (r, cg, cr)


# -- the rig ------------------------------------------------------------------------------------
def test_maxwell_law_on_the_rig_is_the_air_dashpot():
    """A Maxwell term integrated with its own state_rate (RK4) meets the air dashpot, the same
    element propagated exactly mode by mode."""
    from joints.laws.memory import Maxwell
    from joints.rig import AirDashpot, Rig, simulate
    from joints.rig.drives import RampedSine

    exc = RampedSine(amplitude=20.0, frequency=8.0, ramp_period=0.5)
    law = simulate(Rig().attach(Maxwell(k=2000.0, c=6.0)), exc, 1.0, 1 / 4000.0)
    ref = simulate(Rig().attach(AirDashpot(k_air=2000.0, c=6.0)), exc, 1.0, 1 / 4000.0)
    assert law.method == "rk4" and ref.method == "exact"
    assert np.max(np.abs(law.x - ref.x)) < MEMORY_RIG_AGREE * np.max(np.abs(ref.x))
    assert np.max(np.abs(law.memory_force - ref.dashpot[:, 0])) < \
        MEMORY_RIG_AGREE * np.max(np.abs(ref.dashpot))


def test_jenkins_on_the_rig_slips_exactly_at_fs():
    """The slider switches are located: the spring force never passes fs, it sits on +-fs while
    slipping, and the rig's force along its own path is the Jenkins element's exact path
    update (the play operator of the identification, an independent code)."""
    from joints.identify.memory import play
    from joints.laws.memory import Jenkins
    from joints.rig import Rig, simulate
    from joints.rig.drives import RampedSine

    law = Jenkins(k=1.5e4, fs=4.0)
    m = simulate(Rig().attach(law), RampedSine(amplitude=25.0, frequency=5.0, ramp_period=0.4),
                 0.8, 1 / 4000.0)
    z = m.states[:, 0]
    assert m.events > 4
    assert np.max(np.abs(z)) <= 4.0 * (1 + 1e-12)
    assert np.mean(np.abs(np.abs(z) - 4.0) < 1e-9) > 0.1       # slipping a good part of the time
    path = law.k * play(m.x, law.fs / law.k)
    assert np.max(np.abs(path - m.memory_force)) < JENKINS_PATH_AGREE * law.fs


def test_rig_refuses_nothing_new_and_keeps_memory_out_of_the_surface():
    from joints.laws.memory import Jenkins
    from joints.rig import Rig

    rig = Rig().attach(Jenkins(k=1e4, fs=2.0))
    assert rig.surface.types() == ["linear"]
    assert [t.type for t in rig.memory] == ["jenkins"]


# -- identification on the rig (Done-when) ------------------------------------------------------
@pytest.mark.slow
@pytest.mark.parametrize("seed", [1, 2, 3, 4, 5])
@pytest.mark.parametrize("law", ["jenkins", "maxwell"])
def test_memory_law_identified_on_the_rig(law, seed):
    """--terms auto names the kind (hysteresis: jenkins; relaxation: maxwell), the law's
    parameters come within MEMORY_PARAM_REL of the truth, and a record of another drive
    (amplitude and frequency) is predicted within MEMORY_PREDICT_NRMSE."""
    _check(law, seed)


@pytest.mark.slow
@pytest.mark.parametrize("seed", [1, 2, 3, 4, 5])
def test_iwan_joint_identified_on_the_rig(seed):
    """An Iwan (Segalman) joint: --terms auto names hysteresis and picks iwan over jenkins and
    bouc_wen on held-out blocks, fs and kt come within MEMORY_PARAM_REL of the truth, chi
    within IWAN_CHI_REL and beta within IWAN_BETA_REL (weakly identified: the noise of x),
    the describing function within MEMORY_PARAM_REL (c_eq in microslip MEMORY_SHAPE_REL), and
    a record of another drive is predicted within MEMORY_PREDICT_NRMSE."""
    _check("iwan", seed)


@pytest.mark.slow
@pytest.mark.parametrize("seed", [1, 2, 3, 4, 5])
def test_bouc_wen_joint_identified_on_the_rig(seed):
    """A Bouc-Wen joint: --terms auto picks bouc_wen; alpha within MEMORY_PARAM_REL, beta gamma,
    beta delta and nu within MEMORY_SHAPE_REL; another drive within MEMORY_PREDICT_NRMSE."""
    _check("bouc_wen", seed)


@pytest.mark.slow
def test_iwan_and_bouc_wen_run_on_the_rig():
    """The other memory laws run on the rig through the same path: Iwan's elements stay within
    their slip forces (each switch located), Bouc-Wen stays below its saturation."""
    from joints.laws.memory import BoucWen, Iwan
    from joints.rig import Rig, simulate
    from joints.rig.drives import RampedSine

    exc = RampedSine(amplitude=25.0, frequency=5.0, ramp_period=0.4)
    iw = Iwan(fs=4.0, kt=1.5e4, chi=-0.5, beta=0.1)
    m = simulate(Rig().attach(iw), exc, 0.3, 1 / 2000.0)
    assert m.events > 10
    assert np.all(np.abs(m.states) <= iw.slip_limits() * (1 + 1e-12))
    assert np.max(np.abs(m.memory_force)) <= 4.0 * (1 + 1e-9)
    bw = BoucWen(alpha=1.5e4, beta=1.0, gamma=2e3, delta=1e3, nu=1.0)
    m = simulate(Rig().attach(bw), exc, 0.3, 1 / 2000.0)
    assert np.max(np.abs(m.memory_force)) <= bw.z_max * (1 + 1e-6)
    assert np.max(np.abs(m.memory_force)) > 0.5 * bw.z_max
