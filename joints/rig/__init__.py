"""The virtual test rig: the paper's reference test article, simulated as ground truth.

A mass on steel flexures (paper: 2 kg, 11 Hz) driven by a shaker, with elements attached
between the mass and the rigid supports; the equation of motion is

    m a = F(t) - sum of element forces (x, v, internal states)        (paper Eq. 2)

This module drives the rig and measures it through instruments; the rest of the virtual
rig lives by role in

* :mod:`joints.rig.elements` -- the nouns: :class:`Rig` and its elements (``Flexure``,
  ``AirDashpot``, ``Friction``, ``LVTFriction``, ``CubicSpring``, ``Bumpers``, or any
  ``Term``, memory laws of :mod:`joints.laws.memory` included), :func:`paper_flexure`;
* :mod:`joints.rig.integrate` -- the motion without instruments: :func:`simulate`,
  :class:`Motion`, :func:`choose_oversample` (exact for a linear rig, else RK4);
* :mod:`joints.rig.rk4` -- the event-located RK4 inner loop;
* :mod:`joints.rig.states` -- RK4 of a rig holding memory laws (their own ``state_rate``, the
  slider switches located).

Their user-facing names (``__all__`` below) are importable from here too.

The rig is ground truth, so it is integrated accurately (a test shows it converges): the
grid is chosen a priori from the rig's rates, and after the run the rates met along the
trajectory (tangent stiffness and damping) are checked and the run is repeated on a finer
grid if they exceeded the bound twice over (a hardening cubic spring at large amplitude).
Speed (one core, measured 2026-12-16, best of 3): a 60 s record at 5 kHz of a 5 Hz ramped sine
through :func:`paper_instruments` takes ~1.1 s of CPU for a linear rig and ~3.2 s with
friction, bumpers and LVT friction (every contact and slip switch is located).

Outputs: :func:`run_rig` gives a :class:`RigRun` with ``.record`` (a
:class:`joints.io.record.Record` of the measured channels) and ``.truth`` (a :class:`Truth`:
mass, the true surface of the memoryless elements, the air dashpots and their equivalent
linear k, c at the drive frequency, clean channels, the true joint force, and the
instruments' true delays, gains and drift).  :func:`calibration_run` is the paper's
calibration: a free proof mass driven by the shaker, measured through the same instruments.

Examples
--------
>>> from joints.rig.drives import RampedSine
>>> from joints.measure.instruments import paper_instruments
>>> rig = Rig().attach(Friction(fc=5.0, v_slip=0.05))     # 2 kg at 11 Hz, plus friction
>>> run = run_rig(rig, RampedSine(amplitude=20.0, frequency=20.0, ramp_period=1.0),
...               paper_instruments(seed=1), fs=2000.0, duration=2.0, seed=7)
>>> run.record.n, run.record.meta["drive_frequency"]
(4000, 20.0)
>>> run.truth.surface.types()
['linear', 'coulomb']
>>> round(run.truth.natural_frequency, 3)
11.0
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from joints.checks import number
from joints.errors import InputError
from joints.io.record import Record
from joints.laws.surface import Surface
from joints.laws.terms import Coulomb, Linear
from joints.measure.instruments import CHANNELS, Instruments, measure_all
from joints.rig.drives import BandLimitedRandom, Excitation, sample_times
from joints.rig.elements import (
    PAPER_FN,
    PAPER_MASS,
    AirDashpot,
    Bumpers,
    CubicSpring,
    Element,
    Flexure,
    Friction,
    LVTFriction,
    Rig,
    combine_terms,
    paper_flexure,
)
from joints.rig.integrate import (
    STEP_RATE,
    STEP_RATE_SLACK,
    Motion,
    check_method,
    choose_oversample,
    integrate,
    simulate,
)
from joints.rig.rk4 import scalar_force as _scalar_force  # noqa: F401  (tests/test_rig.py)

__all__ = [
    "CAL_BAND", "CAL_RMS_PER_KG", "PAPER_FN", "PAPER_MASS", "STEP_RATE", "STEP_RATE_SLACK",
    "AirDashpot", "Bumpers", "CubicSpring", "Element", "Flexure", "Friction", "LVTFriction",
    "Motion", "Rig", "RigRun", "Truth", "calibration_run", "choose_oversample",
    "paper_flexure", "run_rig", "simulate",
]

Array = NDArray[np.float64]


@dataclass(frozen=True, eq=False)
class Truth:
    """What the virtual rig really did (ground truth for every method).

    Parameters
    ----------
    rig : Rig
    mass : float  [kg]
    surface : Surface
        The memoryless elements (flexures, friction including the LVT's, cubic wire,
        bumpers) combined where the sum is exact (:attr:`Rig.surface`).  Friction of the
        device and of the LVT stay two Coulomb terms when their ``v_slip`` differ; at
        ``|v|`` beyond both ramps the friction level is :attr:`fc_total`.
    dashpots : tuple of AirDashpot   the air dashpots (not in ``surface``)
    memory : tuple of Term   the attached laws with internal states (not in ``surface``)
    drive_frequency : float or None  [Hz]
    t : ndarray (n,)  [s]            sample times of the record
    x, v, a : ndarray (n,)  [m, m/s, m/s^2]   clean motion at ``t``
    force : ndarray (n,)  [N]        clean applied force
    joint_force : ndarray (n,)  [N]  ``force - mass * a``: surface force + dashpot force
    dashpot_force : ndarray (n,)  [N]   the air dashpots' part of ``joint_force``
    memory_force : ndarray (n,)  [N]    the memory laws' part of ``joint_force``
    states : ndarray (n, N)   the memory laws' internal states at ``t`` (``rig.memory`` order)
    instruments : Instruments        the chain the record went through
    delays : dict  [s]   per channel, pure delay + filter DC group delay (``total_delay``)
    gains : dict  [-]    per channel, measured / true
    drift : dict of ndarray (n,)     per drifting channel, the drift in the record [unit]
    noise_std : dict     per channel, standard deviation of the added noise [unit]
    saturated : dict     per channel, samples clipped by the quantiser
    step : float  [s]    integration step
    oversample : int     integration steps per sample
    pre_roll : float  [s]   simulated time before t = 0 (the instruments' lead time)
    step_rate : float  [-]  step * fastest rate met (<= STEP_RATE * STEP_RATE_SLACK)
    method : str         integrator used, "exact" (linear rig) or "rk4"
    """

    rig: Rig
    mass: float
    surface: Surface
    dashpots: tuple[AirDashpot, ...]
    drive_frequency: float | None
    t: Array
    x: Array
    v: Array
    a: Array
    force: Array
    joint_force: Array
    dashpot_force: Array
    instruments: Instruments
    delays: dict[str, float]
    gains: dict[str, float]
    drift: dict[str, Array]
    noise_std: dict[str, float]
    saturated: dict[str, int]
    step: float
    oversample: int
    pre_roll: float
    step_rate: float
    method: str
    memory: tuple[Any, ...] = ()
    memory_force: Array = dataclasses.field(default_factory=lambda: np.zeros(0))
    states: Array = dataclasses.field(default_factory=lambda: np.zeros((0, 0)))

    @property
    def natural_frequency(self) -> float:
        """Undamped natural frequency of the linear springs [Hz]."""
        return self.rig.natural_frequency

    @property
    def fc_total(self) -> float:
        """Sum of the Coulomb levels [N] (device + LVT): the friction beyond every ramp."""
        return sum(t.fc for t in self.surface.terms if isinstance(t, Coulomb))

    def dashpot_equivalent(self, f: float | None = None) -> Linear | None:
        """Sum of the dashpots' equivalent ``Linear(k_eff, c_eff)`` at ``f`` [Hz] (default:
        the drive frequency); None without dashpots or without a frequency."""
        f = self.drive_frequency if f is None else f
        if not self.dashpots or f is None:
            return None
        ks, cs = zip(*(d.equivalent(f) for d in self.dashpots), strict=True)
        return Linear(k=sum(ks), c=sum(cs))

    @property
    def effective_surface(self) -> Surface:
        """``surface`` with the dashpots' equivalent k, c at the drive frequency merged into
        its linear term: what a planar fit at that frequency should find (paper Table 2)."""
        eq = self.dashpot_equivalent()
        if eq is None:
            return self.surface
        return Surface(combine_terms(self.surface.terms + (eq,)), self.surface.valid)


@dataclass(frozen=True, eq=False)
class RigRun:
    """A rig run: the measured ``record`` and the ``truth`` behind it."""

    record: Record
    truth: Truth


def _seed_note(seed: Any) -> Any:
    return int(seed) if isinstance(seed, (int, np.integer)) and not isinstance(seed, bool) \
        else repr(seed)


def _instruments(owner: str, instruments: Any) -> Instruments:
    """``instruments``, or ideal ones for None; InputError naming ``owner`` otherwise."""
    inst = Instruments() if instruments is None else instruments
    if not isinstance(inst, Instruments):
        raise InputError(f"{owner}: instruments must be an Instruments or None, got "
                         f"{instruments!r}")
    return inst


def _oversample(owner: str, oversample: Any, rig: Rig, excitation: Excitation,
                fs: float) -> tuple[int, bool]:
    """Integration steps per sample and whether the caller fixed them (None: chosen by
    :func:`choose_oversample`, refinable after the run); InputError naming ``owner`` for
    anything but an integer >= 1 or None."""
    fixed = oversample is not None
    if fixed and (isinstance(oversample, bool) or not isinstance(oversample, (int, np.integer))
                  or oversample < 1):
        raise InputError(f"{owner}: oversample must be an integer >= 1, got {oversample!r}")
    return (int(oversample) if fixed else choose_oversample(rig, excitation, fs)), fixed


def run_rig(rig: Rig, excitation: Excitation, instruments: Instruments | None, fs: float,
            duration: float, seed: int | np.random.Generator | None, *, x0: float = 0.0,
            v0: float = 0.0, oversample: int | None = None, substeps: int | None = None,
            method: str = "auto", kind: str = "test") -> RigRun:
    """Drive the rig and measure it: the virtual counterpart of one of the paper's tests.

    The rig starts from ``(x0, v0)`` (dashpots relaxed) a pre-roll before ``t = 0`` that
    covers the instruments' longest delay and filter settling (zero for ideal instruments),
    so every sample at ``t >= 0`` is the chain's response to the simulated motion.

    Parameters
    ----------
    rig : Rig
    excitation : Excitation       shaker force (:mod:`joints.rig.drives`)
    instruments : Instruments or None   None: ideal instruments
    fs : float  [Hz]              sample rate of the record
    duration : float  [s]         record length; ``round(duration * fs)`` samples
    seed : int, numpy.random.Generator or None   noise of the instruments (None: only
        allowed when no channel has noise)
    x0, v0 : float  [m, m/s]      initial state at the start of the pre-roll
    oversample : int or None      integration steps per sample (None: chosen, see
        :func:`choose_oversample`, and refined after the run if the rates met need it)
    substeps : int or None        filter grid points per sample (:func:`measure`)
    method : {"auto", "rk4"}      integrator (:func:`simulate`)
    kind : str                    note in ``record.meta["kind"]``

    Returns
    -------
    RigRun
        ``record``: ``Record(t, force, x, v, a)`` measured, ``meta`` with ``kind``,
        ``generator``, ``fs`` [Hz], ``duration`` [s], ``drive_frequency`` [Hz or None],
        ``excitation`` (its parameters) and ``seed``.  ``truth``: :class:`Truth`.
    """
    if not isinstance(rig, Rig):
        raise InputError(f"run_rig: rig must be a Rig, got {rig!r}")
    if not isinstance(excitation, Excitation):
        raise InputError(f"run_rig: excitation must be an Excitation, got {excitation!r}")
    check_method("run_rig", method)
    inst = _instruments("run_rig", instruments)
    fs = number("run_rig", "fs", fs, positive=True)
    t_out = sample_times(fs, number("run_rig", "duration", duration, positive=True))
    x0, v0 = number("run_rig", "x0", x0), number("run_rig", "v0", v0)
    ovs, fixed = _oversample("run_rig", oversample, rig, excitation, fs)
    return _run(rig, excitation, inst, fs, t_out, seed, x0, v0, ovs, fixed, substeps, method,
                kind)


def _run(rig: Rig, excitation: Excitation, inst: Instruments, fs: float, t_out: Array,
         seed: Any, x0: float, v0: float, ovs: int, fixed: bool, substeps: int | None, method: str,
         kind: str, zero_mean: bool = False) -> RigRun:
    n = t_out.size
    lead = inst.lead_time
    pre = lead + 1.0 / fs if lead > 0.0 else 0.0
    for _ in range(4):
        h = 1.0 / (fs * ovs)
        n_pre = math.ceil(pre / h - 1e-9)
        motion = integrate(rig, excitation, -n_pre * h, n_pre + (n - 1) * ovs, h, x0, v0, method,
                           rate=fs * ovs)
        step_rate = h * motion.max_rate()
        if fixed or step_rate <= STEP_RATE * STEP_RATE_SLACK:
            break
        ovs = math.ceil(ovs * step_rate / STEP_RATE)
    idx = n_pre + np.arange(n) * ovs
    if zero_mean:
        # free mass: x(t) = x0 + v0 (t - t_start) + (response from rest), so the initial
        # state that zeroes the mean velocity and position over the record is explicit
        v0 = v0 - float(np.mean(motion.v[idx]))
        x0 = x0 - float(np.mean(motion.x[idx] + (v0 - motion.v[0]) * (motion.t[idx] - motion.t[0])))
        motion = integrate(rig, excitation, -n_pre * h, n_pre + (n - 1) * ovs, h, x0, v0, method,
                           rate=fs * ovs)
    signals = {name: (lambda u, name=name: motion.sample(name, u)) for name in CHANNELS}
    meas = measure_all(inst, signals, t_out, seed, substeps=substeps)
    meta = {"kind": kind, "generator": "joints.rig.run_rig (virtual rig)", "fs": fs,
            "duration": n / fs, "drive_frequency": excitation.drive_frequency,
            "excitation": excitation.to_dict(), "seed": _seed_note(seed)}
    record = Record(t=t_out, force=meas["force"].y, x=meas["x"].y, v=meas["v"].y,
                    a=meas["a"].y, source=f"virtual rig ({kind}, seed {_seed_note(seed)})",
                    meta=meta)
    a = motion.a[idx]
    truth = Truth(
        rig=rig, mass=rig.mass, surface=rig.surface, dashpots=rig.dashpots,
        drive_frequency=excitation.drive_frequency, t=t_out, x=motion.x[idx],
        v=motion.v[idx], a=a, force=motion.force[idx],
        joint_force=motion.force[idx] - rig.mass * a,
        dashpot_force=motion.dashpot[idx].sum(axis=1), instruments=inst,
        delays=inst.total_delays, gains=inst.gains,
        drift={c: meas[c].drift for c in CHANNELS if inst.channel(c).drift is not None},
        noise_std={c: meas[c].noise_std for c in CHANNELS},
        saturated={c: meas[c].saturated for c in CHANNELS},
        step=h, oversample=ovs, pre_roll=n_pre * h, step_rate=step_rate, method=motion.method,
        memory=rig.memory, memory_force=motion.memory_force[idx], states=motion.states[idx])
    return RigRun(record=record, truth=truth)


#: default calibration drive: band-limited random force of this RMS [N] per kg of proof
#: mass over [CAL_BAND] Hz (a 1 kg mass then moves ~2 mm RMS)
CAL_RMS_PER_KG = 5.0
CAL_BAND = (2.0, 200.0)


def calibration_run(instruments: Instruments | None, fs: float, duration: float,
                    seed: int, *, proof_mass: float = 1.0, excitation: Excitation | None = None,
                    suspension_hz: float = 0.0, oversample: int | None = None,
                    substeps: int | None = None, method: str = "auto") -> RigRun:
    """The paper's calibration: a known proof mass driven by the shaker, measured through
    the SAME instruments, so that delays and gains can be estimated from ``force = M0 a``.

    The proof mass is free (``suspension_hz = 0``, the default: ``F = M0 a`` exactly) or on
    a soft linear suspension of natural frequency ``suspension_hz`` (then ``F = M0 a + k_s
    x`` with ``k_s = M0 (2 pi suspension_hz)^2``).  A free mass starts with the velocity
    and position that make its mean velocity and mean position over the run zero, so the
    motion stays bounded (a broadband force would otherwise leave it drifting away).

    Parameters
    ----------
    instruments : Instruments or None   the chain of the test runs (None: ideal)
    fs : float  [Hz]
    duration : float  [s]
    seed : int     noise of the instruments; also seeds the default excitation
    proof_mass : float  [kg]   the paper used 1 kg
    excitation : Excitation or None
        Default: ``BandLimitedRandom(rms=5 N/kg * proof_mass, 2..200 Hz, period duration)``.
    suspension_hz : float  [Hz]
    oversample, substeps, method : see :func:`run_rig`

    Returns
    -------
    RigRun
        ``record.meta`` has ``kind = "calibration"`` and ``proof_mass`` [kg].
    """
    m0 = number("calibration_run", "proof_mass", proof_mass, positive=True)
    fsus = number("calibration_run", "suspension_hz", suspension_hz, nonnegative=True)
    duration = number("calibration_run", "duration", duration, positive=True)
    fs = number("calibration_run", "fs", fs, positive=True)
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)):
        raise InputError(f"calibration_run: seed must be an integer, got {seed!r}")
    if excitation is None:
        exc_seed = int(np.random.SeedSequence([int(seed), 1]).generate_state(1)[0])
        excitation = BandLimitedRandom(rms=CAL_RMS_PER_KG * m0, f_lo=CAL_BAND[0],
                                       f_hi=CAL_BAND[1], duration=duration, seed=exc_seed)
    if not isinstance(excitation, Excitation):
        raise InputError(f"calibration_run: excitation must be an Excitation, got "
                         f"{excitation!r}")
    inst = _instruments("calibration_run", instruments)
    check_method("calibration_run", method)
    if fsus > 0.0:
        rig = Rig(mass=m0, elements=(paper_flexure(m0, fsus),))
    else:
        rig = Rig(mass=m0, elements=())
    ovs, fixed = _oversample("calibration_run", oversample, rig, excitation, fs)
    run = _run(rig, excitation, inst, fs, sample_times(fs, duration), int(seed), 0.0, 0.0, ovs,
               fixed, substeps, method, "calibration", zero_mean=fsus == 0.0)
    meta = dict(run.record.meta, proof_mass=m0, suspension_hz=fsus)
    return dataclasses.replace(run, record=run.record.replace(meta=meta))
