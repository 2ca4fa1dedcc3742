"""The virtual test rig: the paper's reference test article, simulated as ground truth.

A mass on steel flexures (paper: 2 kg, 11 Hz) driven by a shaker, with elements attached
between the mass and the rigid supports; the equation of motion is

    m a = F(t) - sum of element forces (x, v, internal states)        (paper Eq. 2)

Elements (small frozen dataclasses; the memoryless ones *are* the terms of
:mod:`joints.terms`, reused, not rewritten):

=================  ==================================================  =====================
element            force                                               term
=================  ==================================================  =====================
Flexure(k, c)      k x + c v                                           ``Linear``
AirDashpot(k_air,  Maxwell element: spring k_air in series with a      (memory: own state)
c)                 damper c, ``df/dt = k_air v - f / tau``,
                   ``tau = c / k_air``
Friction(fc,       fc clip(v / v_slip, -1, 1) (microslip ramp)         ``Coulomb``
v_slip)
CubicSpring(k3)    k3 x^3 (the steel wire)                             ``Cubic``
Bumpers(gap, k,    k (x -+ gap) + c v beyond the clearance |x| > gap   ``Deadband``
c)                 (rubber-covered bumpers)
LVTFriction(fc,    as Friction; the velocity transducer's own small    ``Coulomb``
v_slip)            friction (paper Fig. 8: "less than 1 N")
any ``Term``       its ``force(x, v)``                                 itself
=================  ==================================================  =====================

Integration (the rig is ground truth, so it is accurate, and a test shows it converges):

* a linear rig (linear and constant terms, air dashpots) is propagated exactly, mode by
  mode, with the force quadratic in each step (vectorised, ``scipy.signal.lfilter``);
* anything else: classical fixed-step RK4 (a scalar inner loop, ~2 us per step) with event
  location -- a step that crosses a kink of the force (bumper contact ``|x| = gap``, where
  the contact damping makes it jump; the ends ``|v| = v_slip`` of a microslip ramp) is split
  at the crossing, each piece integrated as the smooth extension of its side, so the
  convergence stays fourth order;
* the grid is ``oversample`` times finer than the output sampling, chosen so that
  ``step * rate <= 0.05`` for the fastest rate of the rig (``sqrt(k / m)`` of flexures,
  contact and air springs, ``c / m`` of dampers and of the microslip slope ``fc / v_slip``,
  ``1 / tau`` of the dashpots, ``2 pi f`` of the drive); after the run the rates met along
  the trajectory (tangent stiffness and damping) are checked and the run is repeated on a
  finer grid if they exceeded it twice over (a hardening cubic spring at large amplitude).

Between grid points the state is the cubic Hermite interpolant with its exact derivative
(error ~(w step)^4 / 384); that is how the instruments see the motion at ``t - delay``.
Speed (one core): a 60 s record at 5 kHz through :func:`paper_instruments` takes ~0.5 s of
CPU for a linear rig and ~1 s with friction, bumpers and LVT friction.

Outputs: :func:`run_rig` gives a :class:`RigRun` with ``.record`` (a
:class:`joints.record.Record` of the measured channels) and ``.truth`` (a :class:`Truth`:
mass, the true surface of the memoryless elements, the air dashpots and their equivalent
linear k, c at the drive frequency, clean channels, the true joint force, and the
instruments' true delays, gains and drift).  :func:`calibration_run` is the paper's
calibration: a free proof mass driven by the shaker, measured through the same instruments.

Examples
--------
>>> from joints.excitation import RampedSine
>>> from joints.instruments import paper_instruments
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
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from joints.errors import InputError, NumericalError
from joints.excitation import BandLimitedRandom, Excitation, sample_times
from joints.instruments import CHANNELS, Instruments, measure_all
from joints.record import Record
from joints.surface import Surface
from joints.terms import Constant, Coulomb, Cubic, Deadband, Linear, QuadraticDamping, Term

Array = NDArray[np.float64]

#: the paper's reference test article: "a 2 kg test mass mounted on steel flexures ...
#: with a natural frequency of 11 Hz"
PAPER_MASS = 2.0        # [kg]
PAPER_FN = 11.0         # [Hz]
#: RK4 step bound: step * (fastest rate of the rig) <= STEP_RATE; RK4's local error is then
#: ~STEP_RATE^5 / 120 ~ 3e-9 per step on the smooth parts
STEP_RATE = 0.05
#: a run is repeated on a finer grid when the rates met along the trajectory exceed the
#: bound by more than this factor
STEP_RATE_SLACK = 2.0


def _num(owner: str, name: str, value: Any, *, positive: bool = False,
         nonnegative: bool = False) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise InputError(f"{owner}: {name} must be a number, got {value!r}")
    val = float(value)
    if not math.isfinite(val):
        raise InputError(f"{owner}: {name} must be finite, got {value!r}")
    if positive and val <= 0.0:
        raise InputError(f"{owner}: {name} must be > 0, got {value!r}")
    if nonnegative and val < 0.0:
        raise InputError(f"{owner}: {name} must be >= 0, got {value!r}")
    return val


# --------------------------------------------------------------------------------------
# elements
# --------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Flexure:
    """Steel flexures: a linear spring with (optional) viscous damping, ``f = k x + c v``.

    Parameters
    ----------
    k : float  [N/m]
    c : float  [N s/m]   the paper's flexures were "nearly perfect ... undamped": 0 unless set
    """

    k: float
    c: float = 0.0

    def __post_init__(self) -> None:
        object.__setattr__(self, "k", _num("Flexure", "k", self.k, positive=True))
        object.__setattr__(self, "c", _num("Flexure", "c", self.c, nonnegative=True))

    @property
    def term(self) -> Linear:
        """The element as a surface term."""
        return Linear(k=self.k, c=self.c)


@dataclass(frozen=True)
class AirDashpot:
    """Air dashpot with compressibility: a Maxwell element (spring ``k_air`` in series with
    a damper ``c``), a memory element with its own state, the force ``f`` itself:

        df/dt = k_air v - f / tau,   tau = c / k_air

    At a drive frequency ``w`` it acts as ``k_eff x + c_eff v`` with (paper Table 2: the
    dashpot's stiffness rises with frequency) ::

        k_eff = k_air (w tau)^2 / (1 + (w tau)^2),   c_eff = c / (1 + (w tau)^2)

    Parameters
    ----------
    k_air : float  [N/m]    stiffness of the compressed air column, > 0
    c : float  [N s/m]      orifice damping, > 0

    Examples
    --------
    >>> d = AirDashpot(k_air=2000.0, c=6.0)
    >>> k, c = d.equivalent(20.0)
    >>> round(k, 1), round(c, 3)
    (248.9, 5.253)
    """

    k_air: float
    c: float

    def __post_init__(self) -> None:
        object.__setattr__(self, "k_air", _num("AirDashpot", "k_air", self.k_air, positive=True))
        object.__setattr__(self, "c", _num("AirDashpot", "c", self.c, positive=True))

    @property
    def tau(self) -> float:
        """Relaxation time ``c / k_air`` [s]."""
        return self.c / self.k_air

    def equivalent(self, f: float) -> tuple[float, float]:
        """Equivalent linear ``(k_eff [N/m], c_eff [N s/m])`` at frequency ``f`` [Hz]."""
        f = _num("AirDashpot.equivalent", "f", f, nonnegative=True)
        wt2 = (2.0 * math.pi * f * self.tau) ** 2
        return self.k_air * wt2 / (1.0 + wt2), self.c / (1.0 + wt2)

    def equivalent_term(self, f: float) -> Linear:
        """:meth:`equivalent` as a ``Linear`` term."""
        k, c = self.equivalent(f)
        return Linear(k=k, c=c)


@dataclass(frozen=True)
class Friction:
    """Coulomb friction with microslip (steel on steel, spring preload), exactly
    ``joints.terms.Coulomb``: ``f = fc clip(v / v_slip, -1, 1)``.

    Parameters
    ----------
    fc : float  [N]        friction level, >= 0
    v_slip : float  [m/s]  microslip ramp width (the paper: ~0.05 m/s); 0 gives a pure
        ``sign(v)``, which a fixed-step integrator resolves only to chattering while stuck
    """

    fc: float
    v_slip: float

    def __post_init__(self) -> None:
        t = self.term  # the term validates the values
        object.__setattr__(self, "fc", t.fc)
        object.__setattr__(self, "v_slip", t.v_slip)

    @property
    def term(self) -> Coulomb:
        """The element as a surface term."""
        return Coulomb(fc=self.fc, v_slip=self.v_slip)


@dataclass(frozen=True)
class LVTFriction(Friction):
    """Friction of the linear velocity transducer (paper Fig. 8: "less than 1 N"), a
    ``Coulomb`` term kept apart from the friction device in the truth."""


@dataclass(frozen=True)
class CubicSpring:
    """Steel wire preloaded normal to the motion: ``f = k3 x^3`` (``joints.terms.Cubic``).

    Parameters
    ----------
    k3 : float  [N/m^3]   (the paper identified 45e8 N/m^3)
    """

    k3: float

    def __post_init__(self) -> None:
        object.__setattr__(self, "k3", self.term.k3)  # the term validates the value

    @property
    def term(self) -> Cubic:
        """The element as a surface term."""
        return Cubic(k3=self.k3)


@dataclass(frozen=True)
class Bumpers:
    """Rubber-covered bumpers on both sides with a clearance (``joints.terms.Deadband``):
    ``f = k (x - gap) + c v`` for ``x > gap``, ``k (x + gap) + c v`` for ``x < -gap``.

    Parameters
    ----------
    gap : float  [m]      half clearance, >= 0
    k : float  [N/m]      contact stiffness
    c : float  [N s/m]    contact damping (the energy lost in the impact loops)
    """

    gap: float
    k: float
    c: float

    def __post_init__(self) -> None:
        t = self.term  # the term validates the values
        for name in ("gap", "k", "c"):
            object.__setattr__(self, name, getattr(t, name))

    @property
    def term(self) -> Deadband:
        """The element as a surface term."""
        return Deadband(gap=self.gap, k=self.k, c=self.c)


Element = Flexure | AirDashpot | Friction | CubicSpring | Bumpers | Term
_MEMORYLESS = (Flexure, Friction, CubicSpring, Bumpers)


def _term_of(el: Any) -> Term:
    return el if isinstance(el, Term) else el.term


def paper_flexure(mass: float = PAPER_MASS, fn: float = PAPER_FN) -> Flexure:
    """The flexure stiffness that puts ``mass`` [kg] at ``fn`` [Hz]: ``k = m (2 pi fn)^2``."""
    mass = _num("paper_flexure", "mass", mass, positive=True)
    fn = _num("paper_flexure", "fn", fn, positive=True)
    return Flexure(k=mass * (2.0 * math.pi * fn) ** 2)


@dataclass(frozen=True)
class Rig:
    """The rig: a mass and the elements attached to it.

    Parameters
    ----------
    mass : float  [kg]   moving mass (paper: 2 kg)
    elements : sequence of elements, or None
        None means the paper's bare article, ``(paper_flexure(mass),)``: flexures tuned to
        11 Hz for this mass.  ``()`` is a free mass (nothing attached).
    """

    mass: float = PAPER_MASS
    elements: tuple[Element, ...] | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "mass", _num("Rig", "mass", self.mass, positive=True))
        els = (paper_flexure(self.mass),) if self.elements is None else tuple(self.elements)
        for i, el in enumerate(els):
            if not isinstance(el, (*_MEMORYLESS, AirDashpot, Term)):
                raise InputError(f"Rig: element {i} must be a rig element (Flexure, AirDashpot, "
                                 f"Friction, LVTFriction, CubicSpring, Bumpers) or a Term, "
                                 f"got {el!r}")
        object.__setattr__(self, "elements", els)

    def attach(self, *elements: Element) -> Rig:
        """A copy with more elements attached."""
        return dataclasses.replace(self, elements=self.elements + tuple(elements))

    @property
    def terms(self) -> tuple[Term, ...]:
        """Surface terms of the memoryless elements, one per element, in order."""
        return tuple(_term_of(e) for e in self.elements if not isinstance(e, AirDashpot))

    @property
    def dashpots(self) -> tuple[AirDashpot, ...]:
        """The memory elements."""
        return tuple(e for e in self.elements if isinstance(e, AirDashpot))

    @property
    def surface(self) -> Surface:
        """The memoryless elements as one :class:`Surface`, combined where the sum is exact:
        linear terms add into one, cubic terms into one, Coulomb terms of equal ``v_slip``
        into one; Coulomb terms of different ramps and every deadband stay separate."""
        return Surface(_combine(self.terms))

    @property
    def natural_frequency(self) -> float:
        """Undamped natural frequency of the linear springs [Hz]:
        ``sqrt(sum k / m) / (2 pi)``."""
        k = sum(t.k for t in self.terms if isinstance(t, Linear))
        return math.sqrt(max(k, 0.0) / self.mass) / (2.0 * math.pi)


def _combine(terms: Sequence[Term]) -> tuple[Term, ...]:
    out: list[Term] = []
    lin = [t for t in terms if type(t) is Linear]
    cub = [t for t in terms if type(t) is Cubic]
    if lin:
        out.append(Linear(k=sum(t.k for t in lin), c=sum(t.c for t in lin)))
    if cub:
        out.append(Cubic(k3=sum(t.k3 for t in cub)))
    by_slip: dict[float, float] = {}
    for t in terms:
        if type(t) is Coulomb:
            by_slip[t.v_slip] = by_slip.get(t.v_slip, 0.0) + t.fc
    out.extend(Coulomb(fc=fc, v_slip=vs) for vs, fc in by_slip.items())
    out.extend(t for t in terms if type(t) not in (Linear, Cubic, Coulomb))
    return tuple(out)


# --------------------------------------------------------------------------------------
# integration
# --------------------------------------------------------------------------------------
def _scalar_force(terms: Sequence[Term]) -> tuple[Callable[[float, float], float],
                                                  Callable[[float, float, float, float], float]]:
    """The memoryless force for Python floats, for the integrator's inner loop.

    Returns ``force(x, v)`` and ``force_at(x, v, xd, vd)``: the same force but with every
    "which piece" decision (contact or not, on the microslip ramp or not) taken at the
    decision point ``(xd, vd)`` -- the smooth extension of the piece that contains that
    point, which event location integrates over.  ``force(x, v) == force_at(x, v, x, v)``.

    The formulas are those of the terms' ``force`` (``joints.terms``), written for scalars
    because numpy's per-call overhead (~1 us) would make a 10^6-step loop take tens of
    seconds; a test checks they agree.  Terms of other types fall back to their own
    ``force`` (correct, slower; no event location for their kinks).
    """
    K = sum(t.k for t in terms if type(t) is Linear)
    C = sum(t.c for t in terms if type(t) is Linear)
    K3 = sum(t.k3 for t in terms if type(t) is Cubic)
    C2 = sum(t.c2 for t in terms if type(t) is QuadraticDamping)
    F0 = sum(t.f0 for t in terms if type(t) is Constant)
    FS = sum(t.fc for t in terms if type(t) is Coulomb and t.v_slip == 0.0)
    ramps = tuple((t.fc, 1.0 / t.v_slip) for t in terms
                  if type(t) is Coulomb and t.v_slip > 0.0 and t.fc != 0.0)
    dead = tuple((t.gap, t.k, t.c) for t in terms if type(t) is Deadband)
    known = (Linear, Cubic, QuadraticDamping, Constant, Coulomb, Deadband)
    other = tuple(t for t in terms if type(t) not in known)

    def force_at(x: float, v: float, xd: float, vd: float) -> float:
        f = K * x + C * v
        if K3:
            f += K3 * x * x * x
        if C2:
            f += C2 * v * abs(v)
        if F0:
            f += F0
        if FS:
            f += FS if vd > 0.0 else (-FS if vd < 0.0 else 0.0)
        for fc, ivs in ramps:
            r = vd * ivs
            f += fc if r >= 1.0 else (-fc if r <= -1.0 else fc * v * ivs)
        for gap, kc, cc in dead:
            if xd > gap:
                f += kc * (x - gap) + cc * v
            elif xd < -gap:
                f += kc * (x + gap) + cc * v
        for t in other:
            f += float(t.force(x, v))
        return f

    def force(x: float, v: float) -> float:
        f = K * x + C * v
        if K3:
            f += K3 * x * x * x
        if C2:
            f += C2 * v * abs(v)
        if F0:
            f += F0
        if FS:
            f += FS if v > 0.0 else (-FS if v < 0.0 else 0.0)
        for fc, ivs in ramps:
            r = v * ivs
            f += fc if r >= 1.0 else (-fc if r <= -1.0 else fc * r)
        for gap, kc, cc in dead:
            if x > gap:
                f += kc * (x - gap) + cc * v
            elif x < -gap:
                f += kc * (x + gap) + cc * v
        for t in other:
            f += float(t.force(x, v))
        return f

    return force, force_at


def _kinks(terms: Sequence[Term]) -> tuple[tuple[float, ...], tuple[float, ...]]:
    """Where the memoryless force is not smooth: displacements (deadband contact, where the
    contact damping makes the force jump) and velocities (ends of the microslip ramps, or
    v = 0 of a pure sign)."""
    xk: set[float] = set()
    vk: set[float] = set()
    for t in terms:
        if type(t) is Deadband and (t.k != 0.0 or t.c != 0.0):
            xk.update((t.gap, -t.gap))
        elif type(t) is Coulomb and t.fc != 0.0:
            vk.update((t.v_slip, -t.v_slip))
    return tuple(sorted(xk)), tuple(sorted(vk))


Force = Callable[[float, float, float, float], float]


def _quad(th: float, f0: float, fm: float, f1: float) -> float:
    """The applied force inside a grid step: quadratic through ``f0, fm, f1`` at 0, 1/2, 1."""
    return f0 * (1.0 - th) * (1.0 - 2.0 * th) + fm * 4.0 * th * (1.0 - th) \
        + f1 * th * (2.0 * th - 1.0)


def _sub(fat: Force, m: float, ka: Sequence[float], rt: Sequence[float], z: list[float],
         d: tuple[float, float], ta: float, tb: float, h: float, f0: float, fm: float,
         f1: float) -> list[float]:
    """One RK4 step of ``z = [x, v, s_1 ..]`` from fraction ``ta`` to ``tb`` of a grid step
    of length ``h`` (force :func:`_quad`), the joint force's pieces locked to those at the
    decision point ``d = (xd, vd)`` (its smooth extension)."""
    xd, vd = d
    M = len(ka)
    H = (tb - ta) * h
    fa, fmid, fb = _quad(ta, f0, fm, f1), _quad(0.5 * (ta + tb), f0, fm, f1), _quad(tb, f0, fm, f1)
    if M <= 1:
        # the common case (no dashpot or one), unrolled
        k_, r_ = (ka[0], rt[0]) if M else (0.0, 0.0)
        x, v, s = z[0], z[1], (z[2] if M else 0.0)
        a1 = (fa - fat(x, v, xd, vd) - s) / m
        d1 = k_ * v - r_ * s
        x2, v2, s2 = x + 0.5 * H * v, v + 0.5 * H * a1, s + 0.5 * H * d1
        a2 = (fmid - fat(x2, v2, xd, vd) - s2) / m
        d2 = k_ * v2 - r_ * s2
        x3, v3, s3 = x + 0.5 * H * v2, v + 0.5 * H * a2, s + 0.5 * H * d2
        a3 = (fmid - fat(x3, v3, xd, vd) - s3) / m
        d3 = k_ * v3 - r_ * s3
        x4, v4, s4 = x + H * v3, v + H * a3, s + H * d3
        a4 = (fb - fat(x4, v4, xd, vd) - s4) / m
        d4 = k_ * v4 - r_ * s4
        out = [x + H / 6.0 * (v + 2.0 * (v2 + v3) + v4), v + H / 6.0 * (a1 + 2.0 * (a2 + a3) + a4)]
        return out + [s + H / 6.0 * (d1 + 2.0 * (d2 + d3) + d4)] if M else out
    idx = range(M)

    def rhs(f: float, q: list[float]) -> list[float]:
        a = (f - fat(q[0], q[1], xd, vd) - sum(q[2:])) / m
        return [q[1], a] + [ka[i] * q[1] - rt[i] * q[2 + i] for i in idx]

    k1 = rhs(fa, z)
    k2 = rhs(fmid, [zi + 0.5 * H * ki for zi, ki in zip(z, k1, strict=True)])
    k3 = rhs(fmid, [zi + 0.5 * H * ki for zi, ki in zip(z, k2, strict=True)])
    k4 = rhs(fb, [zi + H * ki for zi, ki in zip(z, k3, strict=True)])
    return [zi + H / 6.0 * (a + 2.0 * (b + c) + e)
            for zi, a, b, c, e in zip(z, k1, k2, k3, k4, strict=True)]


def _event_step(fat: Force, m: float, ka: Sequence[float], rt: Sequence[float],
                z: list[float], h: float, f0: float, fm: float, f1: float,
                xk: tuple[float, ...], vk: tuple[float, ...]) -> list[float]:
    """One grid step split at every kink it crosses (event location).

    Each piece is integrated as the smooth extension of the force's piece it starts in
    (decision point ``d``) to the instant the state reaches the next kink (Illinois regula
    falsi on RK4 sub-steps, to 1e-10 of the step's change); the decision point then moves
    just across that kink.  So no RK4 stage mixes two pieces: the jump of the contact
    damping force and the slope changes at the microslip ramp ends cost no order of
    accuracy (a test shows fourth-order convergence).
    """
    ta = 0.0
    d = (z[0], z[1])
    for _ in range(16):
        zn = _sub(fat, m, ka, rt, z, d, ta, 1.0, h, f0, fm, f1)
        first: tuple[float, list[float], int, float, float] | None = None
        for i, ks in ((0, xk), (1, vk)):
            for k in ks:
                if (d[i] > k) == (zn[i] > k):
                    continue
                # locate z[i] == k on the smooth extension: Illinois regula falsi
                a, b, ga, gb = ta, 1.0, z[i] - k, zn[i] - k
                tol = 1e-10 * abs(gb - ga)
                side, c, zc = 0, b, zn
                for _ in range(60):
                    c = (a * gb - b * ga) / (gb - ga)
                    if not a < c < b:
                        c = 0.5 * (a + b)
                    zc = _sub(fat, m, ka, rt, z, d, ta, c, h, f0, fm, f1)
                    gc = zc[i] - k
                    if abs(gc) <= tol or b - a <= 1e-14:
                        break
                    if (gc > 0.0) == (gb > 0.0):
                        b, gb = c, gc
                        if side == -1:
                            ga *= 0.5
                        side = -1
                    else:
                        a, ga = c, gc
                        if side == 1:
                            gb *= 0.5
                        side = 1
                if first is None or c < first[0]:
                    first = (c, zc, i, k, zn[i] - z[i])
        if first is None:
            return zn
        ta, z, i, k, dz = first
        # the new piece, decided just across the kink (any offset beyond rounding will do)
        off = math.copysign(1e-9 * (abs(k) + abs(dz)), dz)
        d = (k + off, z[1]) if i == 0 else (z[0], k + off)
    return _sub(fat, m, ka, rt, z, d, ta, 1.0, h, f0, fm, f1)


def _rk4(m: float, fnl: Callable[[float, float], float],
         fat: Callable[[float, float, float, float], float], ka: float, rt: float,
         kinks: tuple[tuple[float, ...], tuple[float, ...]], F: list[float], Fm: list[float],
         h: float, x: float, v: float) -> tuple[list[float], list[float], list[float]]:
    """Classical RK4 for ``m a = F - fnl(x, v) - s``, ``ds/dt = ka v - rt s`` (one air
    dashpot, or none with ``ka = rt = 0``); ``F`` at grid points, ``Fm`` at midpoints.

    Unrolled for speed; a step whose end lies on the other side of a kink than its start
    is redone by :func:`_event_step`.
    """
    n = len(Fm)
    X = [0.0] * (n + 1)
    V = [0.0] * (n + 1)
    S = [0.0] * (n + 1)
    X[0], V[0] = x, v
    s = 0.0
    xk, vk = kinks
    check = bool(xk or vk)
    kas, rts = ((ka,), (rt,)) if (ka or rt) else ((), ())
    im, h2, h6 = 1.0 / m, 0.5 * h, h / 6.0
    for j in range(n):
        fm = Fm[j]
        a1 = (F[j] - fnl(x, v) - s) * im
        d1 = ka * v - rt * s
        x2, v2, s2 = x + h2 * v, v + h2 * a1, s + h2 * d1
        a2 = (fm - fnl(x2, v2) - s2) * im
        d2 = ka * v2 - rt * s2
        x3, v3, s3 = x + h2 * v2, v + h2 * a2, s + h2 * d2
        a3 = (fm - fnl(x3, v3) - s3) * im
        d3 = ka * v3 - rt * s3
        x4, v4, s4 = x + h * v3, v + h * a3, s + h * d3
        a4 = (F[j + 1] - fnl(x4, v4) - s4) * im
        d4 = ka * v4 - rt * s4
        xn = x + h6 * (v + 2.0 * (v2 + v3) + v4)
        vn = v + h6 * (a1 + 2.0 * (a2 + a3) + a4)
        sn = s + h6 * (d1 + 2.0 * (d2 + d3) + d4)
        if check:
            hit = False
            for k in xk:
                if (x > k) != (xn > k):
                    hit = True
                    break
            if not hit:
                for k in vk:
                    if (v > k) != (vn > k):
                        hit = True
                        break
            if hit:
                z = _event_step(fat, m, kas, rts, [x, v, s][: 2 + len(kas)], h, F[j], fm,
                                F[j + 1], xk, vk)
                xn, vn, sn = z[0], z[1], (z[2] if kas else 0.0)
        x, v, s = xn, vn, sn
        X[j + 1], V[j + 1], S[j + 1] = x, v, s
    return X, V, S


def _rk4_many(m: float, fat: Callable[[float, float, float, float], float],
              ka: Sequence[float], rt: Sequence[float], kinks: tuple[tuple[float, ...], tuple[float, ...]],
              F: list[float], Fm: list[float], h: float, x: float,
              v: float) -> tuple[list[float], list[float], list[list[float]]]:
    """RK4 with several air dashpots (generic lists; slower, rarely needed)."""
    xk, vk = kinks
    z = [x, v] + [0.0] * len(ka)
    Z = [z]
    for j in range(len(Fm)):
        z = _event_step(fat, m, ka, rt, z, h, F[j], Fm[j], F[j + 1], xk, vk)
        Z.append(z)
    return [q[0] for q in Z], [q[1] for q in Z], [q[2:] for q in Z]


def _is_linear(rig: Rig) -> bool:
    return all(type(t) in (Linear, Constant) for t in rig.terms)


def _lti(rig: Rig, f_all: Array, step: float, x0: float,
         v0: float) -> tuple[Array, Array, Array] | None:
    """Exact propagation of a linear rig (linear terms and air dashpots only).

    State ``z = [x, v, s_1 .. s_M]``, ``dz/dt = A z + B (F - f0)``.  In modal coordinates
    (``A = W diag(lam) W^-1``) every mode obeys ``q' = lam q + b u``, propagated exactly over
    a step, ``q_{k+1} = e^{lam h} q_k + b int_0^h e^{lam (h - r)} u(t_k + r) dr``, with the
    force ``u`` the quadratic through its values at the step's start, middle and end (the
    same three values RK4 uses), integrated by 10-point Gauss-Legendre (exact to rounding
    for ``|lam h| < 1``).  The recursion is a first-order filter per mode
    (``scipy.signal.lfilter``), so the loop runs in C.  A free mass (``A`` defective) is
    integrated the same way by cumulative sums.  Returns None when ``A`` is otherwise
    defective or nearly so (critical damping): the caller then uses RK4.
    """
    from scipy.signal import lfilter

    m = rig.mass
    K = sum(t.k for t in rig.terms if type(t) is Linear)
    C = sum(t.c for t in rig.terms if type(t) is Linear)
    F0 = sum(t.f0 for t in rig.terms if type(t) is Constant)
    dps = rig.dashpots
    n = 2 + len(dps)
    A = np.zeros((n, n))
    A[0, 1] = 1.0
    A[1, 0], A[1, 1] = -K / m, -C / m
    for i, d in enumerate(dps):
        A[1, 2 + i] = -1.0 / m
        A[2 + i, 1], A[2 + i, 2 + i] = d.k_air, -1.0 / d.tau
    xi, gw = np.polynomial.legendre.leggauss(10)
    r = 0.5 * step * (1.0 + xi)
    gw = 0.5 * step * gw
    basis = np.stack([2.0 * (r - 0.5 * step) * (r - step), -4.0 * r * (r - step),
                      2.0 * r * (r - 0.5 * step)]) / step**2       # Lagrange at 0, h/2, h
    u = f_all - F0
    u0, um, u1 = u[0:-1:2], u[1::2], u[2::2]
    if not dps and K == 0.0 and C == 0.0:
        # free mass (A defective): v' = u / m, x' = v integrated exactly step by step
        wv, wx = basis @ gw, basis @ (gw * (step - r))
        dv = (wv[0] * u0 + wv[1] * um + wv[2] * u1) / m
        dx = (wx[0] * u0 + wx[1] * um + wx[2] * u1) / m
        v = v0 + np.concatenate(([0.0], np.cumsum(dv)))
        x = x0 + np.concatenate(([0.0], np.cumsum(step * v[:-1] + dx)))
        return x, v, np.zeros((x.size, 0))
    B = np.zeros(n)
    B[1] = 1.0 / m
    lam, W = np.linalg.eig(A)
    if np.linalg.cond(W) > 1e6 or np.any(lam.real > 0.0):
        return None
    b = np.linalg.solve(W, B.astype(complex))
    q0 = np.linalg.solve(W, np.r_[x0, v0, np.zeros(len(dps))].astype(complex))
    kern = np.exp(lam[:, None] * (step - r)[None, :]) * gw          # (modes, nodes)
    wts = kern @ basis.T                                            # (modes, 3)
    mu = np.exp(lam * step)
    z = np.zeros((n, u0.size + 1))
    for i in range(n):
        drive = b[i] * (wts[i, 0] * u0 + wts[i, 1] * um + wts[i, 2] * u1)
        q = np.empty(u0.size + 1, dtype=complex)
        q[0] = q0[i]
        q[1:] = lfilter([1.0], [1.0, -mu[i]], drive, zi=[mu[i] * q0[i]])[0]
        z += np.real(W[:, i : i + 1] * q[None, :])
    return z[0], z[1], z[2:].T


@dataclass(frozen=True, eq=False)
class Motion:
    """The rig's motion on its integration grid, and its value between grid points.

    Parameters
    ----------
    rig : Rig
    excitation : Excitation
    t : ndarray (n,)  [s]       grid, uniform with spacing ``step``
    x, v, a : ndarray (n,)  [m, m/s, m/s^2]
    force : ndarray (n,)  [N]   applied force F
    dashpot : ndarray (n, n_dashpots)  [N]   air-dashpot forces (their states)
    step : float  [s]
    method : {"exact", "rk4"}   how it was integrated (see :func:`simulate`)
    """

    rig: Rig
    excitation: Excitation
    t: Array
    x: Array
    v: Array
    a: Array
    force: Array
    dashpot: Array
    step: float
    method: str

    @property
    def joint_force(self) -> Array:
        """True joint force ``F - m a`` [N] (paper Eq. 3)."""
        return self.force - self.rig.mass * self.a

    def max_rate(self) -> float:
        """Fastest rate met along the motion [1/s]: ``sqrt(|df/dx| / m)``, ``|df/dv| / m`` of
        the terms (tangent stiffness and damping, including contact and microslip), ``1 /
        tau`` and ``sqrt(k_air / m)`` of the dashpots and ``2 pi f_max`` of the drive."""
        s = self.rig.surface
        m = self.rig.mass
        rates = [float(np.sqrt(np.max(np.abs(s.dfdx(self.x, self.v))) / m)),
                 float(np.max(np.abs(s.dfdv(self.x, self.v)))) / m,
                 2.0 * math.pi * self.excitation.max_frequency]
        for d in self.rig.dashpots:
            rates += [1.0 / d.tau, math.sqrt(d.k_air / m)]
        return max(rates)

    def _hermite(self, u: ArrayLike) -> tuple[Array, Array, Array, Array, Array, Array]:
        u = np.clip(np.asarray(u, dtype=float), self.t[0], self.t[-1])
        s = (u - self.t[0]) / self.step
        i = np.clip(np.floor(s).astype(np.intp), 0, self.t.size - 2)
        th = s - i
        h00 = (1.0 + 2.0 * th) * (1.0 - th) ** 2
        h10 = th * (1.0 - th) ** 2 * self.step
        h01 = th * th * (3.0 - 2.0 * th)
        h11 = th * th * (th - 1.0) * self.step
        return u, i, h00, h10, h01, h11

    def sample(self, name: str, u: ArrayLike) -> Array:
        """Channel ``name`` (force, x, v, a) at times ``u`` [s].

        Between grid points the state (x, v, dashpot forces) is the cubic Hermite
        interpolant with its exact derivative (error O(step^4) on smooth parts); ``a`` is
        then the equation of motion at that state and ``force`` the excitation itself.
        Outside the grid the first / last value is held.
        """
        u, i, h00, h10, h01, h11 = self._hermite(u)

        def interp(y: Array, dy: Array) -> Array:
            return h00 * y[i] + h10 * dy[i] + h01 * y[i + 1] + h11 * dy[i + 1]

        if name == "force":
            return self.excitation.force(u)
        if name == "x":
            return interp(self.x, self.v)
        if name == "v":
            return interp(self.v, self.a)
        if name == "a":
            x, v = interp(self.x, self.v), interp(self.v, self.a)
            f = self.excitation.force(u) - self.rig.surface.force(x, v)
            for j, d in enumerate(self.rig.dashpots):
                sj = self.dashpot[:, j]
                f = f - interp(sj, d.k_air * self.v - sj / d.tau)
            return f / self.rig.mass
        raise InputError(f"Motion.sample: unknown channel {name!r} (known: {', '.join(CHANNELS)})")


def _simulate(rig: Rig, excitation: Excitation, t0: float, n_steps: int, step: float,
              x0: float, v0: float, method: str = "auto", rate: float | None = None) -> Motion:
    if rate is None:
        tt = t0 + 0.5 * step * np.arange(2 * n_steps + 1)
    else:
        # grid times as integer / rate: the sample times k / fs are then reproduced exactly
        tt = (round(2.0 * t0 * rate) + np.arange(2 * n_steps + 1)) / (2.0 * rate)
    f_all = np.asarray(excitation.force(tt), dtype=float)
    if f_all.shape != tt.shape or not np.all(np.isfinite(f_all)):
        raise InputError("excitation: force(t) must return finite values of the shape of t")
    dps = rig.dashpots
    exact = _lti(rig, f_all, step, x0, v0) if method == "auto" and _is_linear(rig) else None
    if exact is not None:
        X, V, dash = exact
    else:
        F, Fm = f_all[0::2].tolist(), f_all[1::2].tolist()
        fnl, fat = _scalar_force(rig.terms)
        kinks = _kinks(rig.terms)
        if len(dps) <= 1:
            ka, rt = (dps[0].k_air, 1.0 / dps[0].tau) if dps else (0.0, 0.0)
            X, V, S1 = _rk4(rig.mass, fnl, fat, ka, rt, kinks, F, Fm, step, x0, v0)
            dash = np.asarray(S1, dtype=float)[:, None] if dps else np.zeros((n_steps + 1, 0))
        else:
            X, V, S = _rk4_many(rig.mass, fat, [d.k_air for d in dps],
                                [1.0 / d.tau for d in dps], kinks, F, Fm, step, x0, v0)
            dash = np.asarray(S, dtype=float).reshape(n_steps + 1, len(dps))
    t = tt[0::2]
    x, v, force = np.asarray(X), np.asarray(V), f_all[0::2]
    with np.errstate(all="ignore"):
        a = (force - rig.surface.force(x, v) - dash.sum(axis=1)) / rig.mass
    bad = ~(np.isfinite(x) & np.isfinite(v) & np.isfinite(a))
    if bad.any():
        j = int(np.argmax(bad))
        raise NumericalError(f"rig integration diverged at t = {t[j]:.6g} s (step {step:.3g} s); "
                             "check the element parameters or pass a larger oversample")
    return Motion(rig=rig, excitation=excitation, t=t, x=x, v=v, a=a, force=force, dashpot=dash,
                  step=step, method="exact" if exact is not None else "rk4")


def simulate(rig: Rig, excitation: Excitation, duration: float, step: float, *,
             t_start: float = 0.0, x0: float = 0.0, v0: float = 0.0,
             method: str = "auto") -> Motion:
    """Integrate the rig at a fixed ``step`` (no instruments).

    ``m a = F(t) - f(x, v) - sum of dashpot forces``, from ``(x0, v0)`` (dashpots relaxed)
    at ``t_start`` over ``round(duration / step)`` steps.  ``method="rk4"``: classical RK4,
    the force taken at each step's start, middle and end.  ``method="auto"``: a linear rig
    (only linear and constant terms and air dashpots) is propagated exactly, mode by mode,
    with the force quadratic through the same three values in each step (vectorised, ~30x
    faster, error O(step^4) from the force's interpolation only); anything else uses RK4.

    Parameters
    ----------
    rig : Rig
    excitation : Excitation    (use ``Sine(0.0, 1.0)`` for a free decay)
    duration : float  [s]
    step : float  [s]
    t_start : float  [s]
    x0 : float  [m]
    v0 : float  [m/s]
    method : {"auto", "rk4"}
    """
    if not isinstance(rig, Rig):
        raise InputError(f"simulate: rig must be a Rig, got {rig!r}")
    _check_method("simulate", method)
    if not isinstance(excitation, Excitation):
        raise InputError(f"simulate: excitation must be an Excitation, got {excitation!r}")
    duration = _num("simulate", "duration", duration, positive=True)
    step = _num("simulate", "step", step, positive=True)
    n = int(round(duration / step))
    if n < 1:
        raise InputError(f"simulate: duration {duration!r} s is shorter than one step {step!r} s")
    return _simulate(rig, excitation, _num("simulate", "t_start", t_start), n, step,
                     _num("simulate", "x0", x0), _num("simulate", "v0", v0), method)


def _check_method(owner: str, method: Any) -> None:
    if method not in ("auto", "rk4"):
        raise InputError(f"{owner}: method must be 'auto' or 'rk4', got {method!r}")


def choose_oversample(rig: Rig, excitation: Excitation, fs: float) -> int:
    """Integration steps per output sample so that ``step * rate <= STEP_RATE`` a priori.

    The rates are ``sqrt(k / m)`` with k the sum of the linear, contact and air-spring
    stiffnesses, ``c / m`` with c the sum of the dampings and microslip slopes ``fc /
    v_slip``, ``1 / tau`` of the dashpots and ``2 pi f_max`` of the drive.  (A cubic spring's
    stiffness depends on the amplitude; :func:`run_rig` checks the rates met afterwards.)
    """
    m = rig.mass
    k = c = 0.0
    for t in rig.terms:
        if isinstance(t, Linear):
            k, c = k + abs(t.k), c + abs(t.c)
        elif isinstance(t, Deadband):
            k, c = k + abs(t.k), c + abs(t.c)
        elif isinstance(t, Coulomb) and t.v_slip > 0.0:
            c += t.fc / t.v_slip
    rates = [math.sqrt(k / m), c / m, 2.0 * math.pi * excitation.max_frequency]
    for d in rig.dashpots:
        k += d.k_air
        rates += [1.0 / d.tau, math.sqrt(k / m)]
    return max(1, math.ceil(max(rates) / (fs * STEP_RATE)))


# --------------------------------------------------------------------------------------
# results
# --------------------------------------------------------------------------------------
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
    dashpots : tuple of AirDashpot   the memory elements (not in ``surface``)
    drive_frequency : float or None  [Hz]
    t : ndarray (n,)  [s]            sample times of the record
    x, v, a : ndarray (n,)  [m, m/s, m/s^2]   clean motion at ``t``
    force : ndarray (n,)  [N]        clean applied force
    joint_force : ndarray (n,)  [N]  ``force - mass * a``: surface force + dashpot force
    dashpot_force : ndarray (n,)  [N]   the air dashpots' part of ``joint_force``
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
        return Surface(_combine(self.surface.terms + (eq,)), self.surface.valid)


@dataclass(frozen=True, eq=False)
class RigRun:
    """A rig run: the measured ``record`` and the ``truth`` behind it."""

    record: Record
    truth: Truth


def _seed_note(seed: Any) -> Any:
    return int(seed) if isinstance(seed, (int, np.integer)) and not isinstance(seed, bool) \
        else repr(seed)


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
    excitation : Excitation       shaker force (:mod:`joints.excitation`)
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
    _check_method("run_rig", method)
    inst = Instruments() if instruments is None else instruments
    if not isinstance(inst, Instruments):
        raise InputError(f"run_rig: instruments must be an Instruments or None, got "
                         f"{instruments!r}")
    fs = _num("run_rig", "fs", fs, positive=True)
    t_out = sample_times(fs, _num("run_rig", "duration", duration, positive=True))
    x0, v0 = _num("run_rig", "x0", x0), _num("run_rig", "v0", v0)
    fixed = oversample is not None
    if fixed and (isinstance(oversample, bool) or not isinstance(oversample, (int, np.integer))
                  or oversample < 1):
        raise InputError(f"run_rig: oversample must be an integer >= 1, got {oversample!r}")
    ovs = int(oversample) if fixed else choose_oversample(rig, excitation, fs)
    return _run(rig, excitation, inst, fs, t_out, seed, x0, v0, ovs, fixed, substeps, method,
                kind)


def _run(rig: Rig, excitation: Excitation, inst: Instruments, fs: float, t_out: Array,
         seed: Any, x0: float, v0: float, ovs: int, fixed: bool, substeps: int, method: str,
         kind: str, zero_mean: bool = False) -> RigRun:
    n = t_out.size
    lead = inst.lead_time
    pre = lead + 1.0 / fs if lead > 0.0 else 0.0
    for _ in range(4):
        h = 1.0 / (fs * ovs)
        n_pre = math.ceil(pre / h - 1e-9)
        motion = _simulate(rig, excitation, -n_pre * h, n_pre + (n - 1) * ovs, h, x0, v0, method,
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
        motion = _simulate(rig, excitation, -n_pre * h, n_pre + (n - 1) * ovs, h, x0, v0, method,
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
        step=h, oversample=ovs, pre_roll=n_pre * h, step_rate=step_rate, method=motion.method)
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
    m0 = _num("calibration_run", "proof_mass", proof_mass, positive=True)
    fsus = _num("calibration_run", "suspension_hz", suspension_hz, nonnegative=True)
    duration = _num("calibration_run", "duration", duration, positive=True)
    fs = _num("calibration_run", "fs", fs, positive=True)
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)):
        raise InputError(f"calibration_run: seed must be an integer, got {seed!r}")
    if excitation is None:
        exc_seed = int(np.random.SeedSequence([int(seed), 1]).generate_state(1)[0])
        excitation = BandLimitedRandom(rms=CAL_RMS_PER_KG * m0, f_lo=CAL_BAND[0],
                                       f_hi=CAL_BAND[1], duration=duration, seed=exc_seed)
    if not isinstance(excitation, Excitation):
        raise InputError(f"calibration_run: excitation must be an Excitation, got "
                         f"{excitation!r}")
    inst = Instruments() if instruments is None else instruments
    if not isinstance(inst, Instruments):
        raise InputError(f"calibration_run: instruments must be an Instruments or None, got "
                         f"{instruments!r}")
    _check_method("calibration_run", method)
    if fsus > 0.0:
        rig = Rig(mass=m0, elements=(paper_flexure(m0, fsus),))
    else:
        rig = Rig(mass=m0, elements=())
    fixed = oversample is not None
    if fixed and (isinstance(oversample, bool) or not isinstance(oversample, (int, np.integer))
                  or oversample < 1):
        raise InputError(f"calibration_run: oversample must be an integer >= 1, got "
                         f"{oversample!r}")
    ovs = int(oversample) if fixed else choose_oversample(rig, excitation, fs)
    run = _run(rig, excitation, inst, fs, sample_times(fs, duration), int(seed), 0.0, 0.0, ovs,
               fixed, substeps, method, "calibration", zero_mean=fsus == 0.0)
    meta = dict(run.record.meta, proof_mass=m0, suspension_hz=fsus)
    return dataclasses.replace(run, record=run.record.replace(meta=meta))
