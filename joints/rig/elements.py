"""The virtual rig as data: a mass and the elements attached to it between mass and supports.

The memoryless elements *are* the terms of :mod:`joints.laws.terms` (reused, not rewritten); the
air dashpot is the one element with memory:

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
a memory law       ``force_state(x, v, z)``, ``dz/dt = state_rate``    itself (``maxwell``,
                   (:mod:`joints.laws.memory`), its states from rest   ``jenkins``, ``iwan``,
                                                                       ``bouc_wen``)
=================  ==================================================  =====================

A law with internal states attached to the rig is integrated with its own ``state_rate`` and
``force_state`` (:mod:`joints.rig.states`); it is not part of :attr:`Rig.surface` (it has no
force at a state alone) but of :attr:`Rig.memory`.

:class:`Rig` holds the mass and the elements; :mod:`joints.rig.integrate` integrates it and
:mod:`joints.rig` drives and measures it.

Examples
--------
>>> rig = Rig().attach(Friction(fc=5.0, v_slip=0.05), CubicSpring(k3=2e9))
>>> rig.surface.types(), round(rig.natural_frequency, 3)
(['linear', 'cubic', 'coulomb'], 11.0)
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

from joints.checks import number
from joints.errors import ForcestateError, InputError
from joints.laws.surface import Surface
from joints.laws.terms import Coulomb, Cubic, Deadband, Linear, Term

#: the paper's reference test article: "a 2 kg test mass mounted on steel flexures ...
#: with a natural frequency of 11 Hz"
PAPER_MASS = 2.0        # [kg]
PAPER_FN = 11.0         # [Hz]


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
        object.__setattr__(self, "k", number("Flexure", "k", self.k, positive=True))
        object.__setattr__(self, "c", number("Flexure", "c", self.c, nonnegative=True))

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
        object.__setattr__(self, "k_air", number("AirDashpot", "k_air", self.k_air, positive=True))
        object.__setattr__(self, "c", number("AirDashpot", "c", self.c, positive=True))

    @property
    def tau(self) -> float:
        """Relaxation time ``c / k_air`` [s]."""
        return self.c / self.k_air

    def equivalent(self, f: float) -> tuple[float, float]:
        """Equivalent linear ``(k_eff [N/m], c_eff [N s/m])`` at frequency ``f`` [Hz]."""
        f = number("AirDashpot.equivalent", "f", f, nonnegative=True)
        wt2 = (2.0 * math.pi * f * self.tau) ** 2
        return self.k_air * wt2 / (1.0 + wt2), self.c / (1.0 + wt2)

    def equivalent_term(self, f: float) -> Linear:
        """:meth:`equivalent` as a ``Linear`` term."""
        k, c = self.equivalent(f)
        return Linear(k=k, c=c)


@dataclass(frozen=True)
class Friction:
    """Coulomb friction with microslip (steel on steel, spring preload), exactly
    ``joints.laws.terms.Coulomb``: ``f = fc clip(v / v_slip, -1, 1)``.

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
    """Steel wire preloaded normal to the motion: ``f = k3 x^3`` (``joints.laws.terms.Cubic``).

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
    """Rubber-covered bumpers on both sides with a clearance (``joints.laws.terms.Deadband``):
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


def _is_memory(el: Any) -> bool:
    return isinstance(el, Term) and el.N_STATES > 0


def _term_of(el: Any) -> Term:
    return el if isinstance(el, Term) else el.term


def paper_flexure(mass: float = PAPER_MASS, fn: float = PAPER_FN) -> Flexure:
    """The flexure stiffness that puts ``mass`` [kg] at ``fn`` [Hz]: ``k = m (2 pi fn)^2``."""
    mass = number("paper_flexure", "mass", mass, positive=True)
    fn = number("paper_flexure", "fn", fn, positive=True)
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
        object.__setattr__(self, "mass", number("Rig", "mass", self.mass, positive=True))
        els = (paper_flexure(self.mass),) if self.elements is None else tuple(self.elements)
        for i, el in enumerate(els):
            if not isinstance(el, (*_MEMORYLESS, AirDashpot, Term)):
                raise InputError(f"Rig: element {i} must be a rig element (Flexure, AirDashpot, "
                                 f"Friction, LVTFriction, CubicSpring, Bumpers) or a Term, "
                                 f"got {el!r}")
        object.__setattr__(self, "elements", els)

    @property
    def parts(self) -> tuple[Element, ...]:
        """The elements attached (``elements`` after ``None`` became the paper's flexure)."""
        if self.elements is None:  # __post_init__ always sets them
            raise ForcestateError("Rig: elements not set")
        return self.elements

    def attach(self, *elements: Element) -> Rig:
        """A copy with more elements attached."""
        return dataclasses.replace(self, elements=self.parts + tuple(elements))

    @property
    def terms(self) -> tuple[Term, ...]:
        """Surface terms of the memoryless elements, one per element, in order."""
        return tuple(_term_of(e) for e in self.parts
                     if not isinstance(e, AirDashpot) and not _is_memory(e))

    @property
    def memory(self) -> tuple[Term, ...]:
        """The attached laws with internal states (``N_STATES > 0``), in order."""
        return tuple(e for e in self.parts if _is_memory(e))  # type: ignore[misc]

    @property
    def dashpots(self) -> tuple[AirDashpot, ...]:
        """The memory elements."""
        return tuple(e for e in self.parts if isinstance(e, AirDashpot))

    @property
    def surface(self) -> Surface:
        """The memoryless elements as one :class:`Surface`, combined where the sum is exact:
        linear terms add into one, cubic terms into one, Coulomb terms of equal ``v_slip``
        into one; Coulomb terms of different ramps and every deadband stay separate."""
        return Surface(combine_terms(self.terms))

    @property
    def natural_frequency(self) -> float:
        """Undamped natural frequency of the linear springs [Hz]:
        ``sqrt(sum k / m) / (2 pi)`` (memory laws and dashpots not counted)."""
        k = sum(t.k for t in self.terms if isinstance(t, Linear))
        return math.sqrt(max(k, 0.0) / self.mass) / (2.0 * math.pi)


def combine_terms(terms: Sequence[Term]) -> tuple[Term, ...]:
    """``terms`` summed where the sum is exact: linear terms into one, cubic terms into one,
    Coulomb terms of equal ``v_slip`` into one; every other term kept as it is."""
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
