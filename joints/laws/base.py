"""The law registry: one class per term type, the single source of truth for every fact about it.

A joint's force is ``f(x, v)`` [N] as a function of its relative displacement ``x`` [m] and
velocity ``v`` [m/s] (the paper's Eq. 3, ``f = F - M a``), possibly with internal states ``z``
(laws with memory).  Each law type is a frozen dataclass deriving from :class:`Term`; defining
the class registers it under its ``type`` (the joint file's name), and every other part of the
product reads what it needs from the class:

========================  ===================================================================
fact                      where it is used
========================  ===================================================================
``force``, ``dfdx``,      identification, linearization, simulation (numpy path), plots
``dfdv``, ``basis``
``kinks``, ``breaks``     tangent validity; break points of the secant quadrature
``SMOOTH``                the integrator's order (RK4 keeps order 4 on smooth laws)
``NONNEGATIVE``, ``ODD``  parameter checks (Python, C, FMU limits); symmetry properties
``split``, ``potential``  energy balance: conservative and dissipative parts
``step_bounds``           the default time step (tangent stiffness and damping bounds)
``secant``                describing-function closed form, where one exists
``nominals``              Model Exchange state scales of the FMU
``SWITCH``                where the law switches pieces (FMU events, mode-resolved C)
``C_CODE``, ``C_CASE``    the C core: the law's code and its body in ``fs_term_force``
``EFFECT``, ``evidence``, the effect library (``joints.effects``) and ``--terms auto``
``search_grid``, ``AUTO``
``N_STATES`` ...          laws with internal states (see :class:`Term`)
========================  ===================================================================

Parameters are stored in the order of ``PARAMS``; that is also the order of the C core's
parameter slots (``structure.simulate.pack``), so the C of a law reads ``p[i]`` as
``PARAMS[i]``.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, ClassVar

import numpy as np
from numpy.typing import ArrayLike, NDArray

from joints.errors import InputError

Array = NDArray[np.float64]

class MemoryLawError(InputError):
    """A law with internal states was asked for a force without its states."""


#: every registered law class by its ``type`` (filled as the classes are defined)
TERM_TYPES: dict[str, type[Term]] = {}


def _arr(a: ArrayLike) -> Array:
    return np.asarray(a, dtype=float)


@dataclass(frozen=True)
class EffectInfo:
    """How the effect library presents a law as a candidate a model may be missing.

    Parameters
    ----------
    name : str        what a person calls it ("Coulomb friction")
    signature : str   what it looks like in a residual force-state map
    default : bool    among the candidates when none are named (False: ranked only when
        asked for, for a law that can stand in for a more physical one)
    """

    name: str
    signature: str
    default: bool = True


@dataclass(frozen=True)
class Switch:
    """Where a non-smooth law changes pieces: ``|w| = band`` or ``|d| = band``.

    Parameters
    ----------
    variable : str   "v" (a band in the link velocity) or "x" (in the link displacement)
    band_param : str  the parameter that holds the band's half width (``v_slip``, ``gap``);
                      a velocity band of zero width (an ideal step) uses the FMU's
                      regularisation ``v_reg`` instead
    label : str      what the switch is called in messages ("friction", "contact")
    """

    variable: str
    band_param: str
    label: str


@dataclass(frozen=True)
class Term:
    """Base of all law types.  Subclasses set the class variables and the methods they need.

    Class variables
    ---------------
    type : str                     the joint file's name of the type; a subclass with a type
                                   registers itself in :data:`TERM_TYPES`
    PARAMS : tuple of str          parameter names, in the order of the C core's slots
    LINEAR : tuple of str          parameters that enter the force linearly (``basis``)
    UNITS : dict                   unit text of each parameter
    NONNEGATIVE : tuple of str     parameters that must be >= 0
    ODD : bool                     ``f(-x, -v) == -f(x, v)``
    SMOOTH : bool                  the force is smooth enough for RK4 to keep order 4
    SWITCH : Switch or None        where the law changes pieces (non-smooth laws)
    C_CODE : int                   the law's code in the C core (0: no C implementation)
    C_CASE : str                   C statements of its case in ``fs_term_force``: they read
                                   ``p[0..]`` (PARAMS order), ``d`` [m], ``w`` [m/s], ``mode``
                                   (``FS_MODE_STATE``: decide the piece from the state; -1, 0,
                                   1: the piece of a Model Exchange mode) and ``reg`` (a
                                   velocity band for ideal steps), and set ``*cons``, ``*diss``
    EFFECT : EffectInfo or None    its entry in the effect library
    AUTO : int                     how many times ``--terms auto`` may add it (0: never)
    REFINES : str or None          a law this one generalises: ``--terms auto`` tries it in
                                   place of that law once the model holds it, not on its own
    N_STATES : int                 internal states of a law with memory (0: memoryless)
    C_RATE : str                   memory laws: C statements that set ``dz[0..N_STATES)``, the
                                   rates of the internal states, from ``p``, ``d``, ``w`` and
                                   ``z`` (the law's states); run only when ``dz`` is not NULL
    C_POWER : str                  memory laws: C statements that set ``*pst``, the rate of the
                                   stored energy [W] ``sum dU/dz_i dz_i``, from ``p``, ``z``, ``dz``
    ME_REFUSAL : str               why a Model Exchange FMU cannot hold the law ("": it can;
                                   export refuses ``kind="me"`` with this reason otherwise)

    A law with memory (``N_STATES > 0``) has a force ``force_state(x, v, z)`` that depends on
    its internal states ``z`` as well, which evolve by ``state_rate(x, v, z)`` from
    ``initial_state()``; it stores ``stored_energy(z)`` [J] and dissipates the rest of the
    work done on it.  Its ``force(x, v)`` has no history to read: it raises
    :class:`MemoryLawError` (maps and least-squares fits cannot hold such a law; simulations,
    describing functions and the simulation-error refinement integrate its states).
    """

    type: ClassVar[str] = ""
    PARAMS: ClassVar[tuple[str, ...]] = ()
    LINEAR: ClassVar[tuple[str, ...]] = ()
    UNITS: ClassVar[dict[str, str]] = {}
    NONNEGATIVE: ClassVar[tuple[str, ...]] = ()
    ODD: ClassVar[bool] = True
    SMOOTH: ClassVar[bool] = True
    SWITCH: ClassVar[Switch | None] = None
    C_CODE: ClassVar[int] = 0
    C_CASE: ClassVar[str] = ""
    EFFECT: ClassVar[EffectInfo | None] = None
    AUTO: ClassVar[int] = 0
    REFINES: ClassVar[str | None] = None
    N_STATES: ClassVar[int] = 0
    C_RATE: ClassVar[str] = ""
    C_POWER: ClassVar[str] = ""
    ME_REFUSAL: ClassVar[str] = ""

    #: nonlinear parameters whose scan in a fit reaches past the data's range: a saturation
    #: speed the motion never reaches is a shape the data can still ask for (a damper that is
    #: linear plus a faint cubic in v over them), where a ramp width past it is not
    SCAN_BEYOND: ClassVar[tuple[str, ...]] = ()

    std: Mapping[str, float] = field(default_factory=dict, kw_only=True, compare=False)

    def __init_subclass__(cls, **kwargs: Any) -> None:
        super().__init_subclass__(**kwargs)
        if cls.type:
            if cls.type in TERM_TYPES and TERM_TYPES[cls.type].__qualname__ != cls.__qualname__:
                raise TypeError(f"law type {cls.type!r} registered twice")
            codes = {c.C_CODE: c.type for c in TERM_TYPES.values() if c.C_CODE and c.type != cls.type}
            if cls.C_CODE and cls.C_CODE in codes:
                raise TypeError(f"law {cls.type!r}: C code {cls.C_CODE} is taken by {codes[cls.C_CODE]!r}")
            TERM_TYPES[cls.type] = cls

    def __post_init__(self) -> None:
        for name in self.PARAMS:
            val = getattr(self, name)
            if isinstance(val, bool) or not isinstance(val, (int, float, np.floating, np.integer)):
                raise InputError(f"{self.type} term: parameter {name!r} must be a number, got {val!r}")
            if not math.isfinite(float(val)):
                raise InputError(f"{self.type} term: parameter {name!r} must be finite, got {val!r}")
            if name in self.NONNEGATIVE and val < 0:
                raise InputError(f"{self.type} term: parameter {name!r} must be >= 0, got {val!r}")
            object.__setattr__(self, name, float(val))
        for name, s in dict(self.std).items():
            if name not in self.PARAMS:
                raise InputError(f"{self.type} term: std given for unknown parameter {name!r}")
            if not (isinstance(s, (int, float)) and math.isfinite(s) and s >= 0):
                raise InputError(f"{self.type} term: std of {name!r} must be finite and >= 0, got {s!r}")
        object.__setattr__(self, "std", dict(self.std))

    # -- parameters -------------------------------------------------------------------
    @property
    def params(self) -> dict[str, float]:
        """Parameter values by name [SI units, see ``UNITS``]."""
        return {p: getattr(self, p) for p in self.PARAMS}

    @property
    def nonlinear_params(self) -> tuple[str, ...]:
        """Parameters that enter the force nonlinearly (fitted by Levenberg-Marquardt)."""
        return tuple(p for p in self.PARAMS if p not in self.LINEAR)

    def replace(self, **changes: Any) -> Term:
        """A copy with some parameters changed (``dataclasses.replace``)."""
        return dataclasses.replace(self, **changes)

    # -- physics (overridden) -----------------------------------------------------------
    def force(self, x: ArrayLike, v: ArrayLike) -> Array:
        """Force [N] at displacement ``x`` [m] and velocity ``v`` [m/s]."""
        raise NotImplementedError

    def dfdx(self, x: ArrayLike, v: ArrayLike) -> Array:
        """Partial derivative df/dx [N/m]."""
        raise NotImplementedError

    def dfdv(self, x: ArrayLike, v: ArrayLike) -> Array:
        """Partial derivative df/dv [N s/m]."""
        raise NotImplementedError

    def kinks(self, x: ArrayLike, v: ArrayLike) -> NDArray[np.bool_]:
        """True where the term is not differentiable at (x, v)."""
        return np.zeros(np.broadcast(_arr(x), _arr(v)).shape, dtype=bool)

    def basis(self, x: ArrayLike, v: ArrayLike) -> Array:
        """Columns ``(n, len(LINEAR))`` with ``force == basis @ linear params``."""
        raise NotImplementedError

    def breaks(self) -> tuple[tuple[float, ...], tuple[float, ...]]:
        """Displacements [m] and velocities [m/s] where the force has a kink or a step.

        The secant quadrature splits a cycle at these points; a law that names none still
        converges there, through adaptive bisection, with more evaluations.
        """
        return (), ()

    # -- energy -------------------------------------------------------------------------
    def split(self) -> tuple[Term | None, Term | None] | None:
        """(conservative, dissipative) parts whose forces add up to this one; None: unknown.

        A part is None when it vanishes.  The energy balance books the work of the first as
        stored and of the second as dissipated.
        """
        return None

    def potential(self, d: ArrayLike) -> Array:
        """Potential energy [J] of a conservative term at displacement ``d`` [m], 0 at d = 0.

        Raises
        ------
        TypeError
            For a law that has no potential (a dissipative or unclassified one).
        """
        raise TypeError(f"{self.type} term has no potential")

    # -- simulation ---------------------------------------------------------------------
    def step_bounds(self, d0: float, w0: float, d_ref: float, w_ref: float) -> tuple[float, float]:
        """Upper bounds of the tangent stiffness [N/m] and damping [N s/m] for the time step.

        Parameters
        ----------
        d0, w0 : float  [m], [m/s]    the link's initial state
        d_ref, w_ref : float  [m], [m/s]   magnitudes the motion is expected to reach

        The default is the slopes at the initial state.
        """
        return float(np.abs(self.dfdx(d0, w0))), float(np.abs(self.dfdv(d0, w0)))

    def nominals(self) -> tuple[tuple[float, ...], tuple[float, ...]]:
        """Length [m] and velocity [m/s] scales of the law (Model Exchange nominals)."""
        return (), ()

    # -- linearization ------------------------------------------------------------------
    def secant(self, amplitude: float, omega: float) -> tuple[float, float] | None:
        """Closed-form describing function ``(k_eq, c_eq)`` of a cycle ``x = A cos(w t)``.

        Parameters
        ----------
        amplitude : float  [m]      A > 0, about the unloaded state x0 = 0, v0 = 0
        omega : float  [rad/s]      w > 0

        Returns
        -------
        (k_eq [N/m], c_eq [N s/m]) or None where no closed form is known.
        """
        return None

    # -- effect library -----------------------------------------------------------------
    def problem(self) -> str:
        """Why these parameters do not describe the mechanism the law names ("" when they do).

        The file format accepts them; identification and the effect library refuse a fit
        that needs them (e.g. Stribeck friction whose static level is below its sliding one).
        """
        return ""

    def evidence(self, x: Array, v: Array) -> str:
        """One line on what this fitted term does over the data ``x``, ``v`` [m], [m/s]."""
        return ", ".join(f"{p} = {getattr(self, p):.4g} {self.UNITS.get(p, '')}".rstrip()
                         for p in self.PARAMS)

    @classmethod
    def search_param(cls) -> str | None:
        """The nonlinear parameter the effect library searches over (others stay at 0)."""
        nonlinear = [p for p in cls.PARAMS if p not in cls.LINEAR]
        if len(nonlinear) > 1:
            raise TypeError(f"law {cls.type!r}: name the searched parameter (search_param)")
        return nonlinear[0] if nonlinear else None

    @classmethod
    def search_grid(cls, x: Array, v: Array, t: Array) -> Array | None:
        """Values of :meth:`search_param` that the effect library tries, on the data's scale."""
        return None

    # -- memory ---------------------------------------------------------------------------
    @property
    def has_memory(self) -> bool:
        """True for a law with internal states (``N_STATES > 0``)."""
        return self.N_STATES > 0

    def initial_state(self) -> Array:
        """Internal states at rest [their units], shape ``(N_STATES,)``."""
        return np.zeros(self.N_STATES)

    def force_state(self, x: ArrayLike, v: ArrayLike, z: ArrayLike) -> Array:
        """Force [N] at ``x`` [m], ``v`` [m/s] and internal states ``z`` (..., N_STATES).

        A memoryless law ignores ``z`` (its ``force(x, v)``).
        """
        return self.force(x, v)

    def state_rate(self, x: ArrayLike, v: ArrayLike, z: ArrayLike) -> Array:
        """Rates ``dz/dt`` (..., N_STATES) of the internal states; empty for a memoryless law."""
        shape = np.broadcast(_arr(x), _arr(v)).shape
        return np.zeros((*shape, self.N_STATES))

    def rate_bound(self, d_ref: float, w_ref: float) -> float:
        """Upper bound [1/s] of ``|d(dz/dt)/dz|``, the fastest rate of the internal states over
        ``|x| <= d_ref`` [m], ``|v| <= w_ref`` [m/s] (0: no states, or none that bounds the step)."""
        return 0.0

    def stored_energy(self, z: ArrayLike) -> Array:
        """Energy [J] stored in the internal states ``z`` (..., N_STATES); 0 at rest."""
        z = _arr(z)
        return np.zeros(z.shape[:-1]) if z.ndim else np.zeros(())

    def stored_power(self, z: ArrayLike, dz: ArrayLike) -> Array:
        """Rate of the stored energy [W], ``sum_i dU/dz_i dz_i``, at states ``z`` and rates ``dz``."""
        z = _arr(z)
        return np.zeros(z.shape[:-1])

    def static_state(self, x: ArrayLike) -> Array:
        """Internal states (..., N_STATES) after ``x`` [m] was applied slowly from rest.

        The Earth (1 g) state of a hysteretic joint depends on the loading path: the product
        takes the load ramped on quasi-statically from rest (the virgin path).  Memoryless
        laws have no states.
        """
        return np.zeros((*_arr(x).shape, self.N_STATES))

    def static_force(self, x: ArrayLike) -> Array:
        """Force [N] after ``x`` [m] was applied slowly from rest (the virgin loading curve)."""
        x = _arr(x)
        return self.force(x, 0.0 * x)

    # -- JSON -------------------------------------------------------------------------
    def to_dict(self) -> dict[str, Any]:
        """The term as in the joint file: ``{"type": .., <params>.., "std": {..}}``."""
        d: dict[str, Any] = {"type": self.type, **self.params}
        if self.std:
            d["std"] = dict(self.std)
        return d


def term_labels(terms: Sequence[Term]) -> list[str]:
    """``type`` per term, with ``#2``, ``#3`` for a type repeated in a surface."""
    seen: dict[str, int] = {}
    out = []
    for t in terms:
        seen[t.type] = seen.get(t.type, 0) + 1
        out.append(t.type if seen[t.type] == 1 else f"{t.type}#{seen[t.type]}")
    return out


def law_class(type_: str, where: str = "term") -> type[Term]:
    """The registered class of a law type, with an error that lists the known ones."""
    if type_ not in TERM_TYPES:
        raise InputError(f"{where}: unknown term type {type_!r} (known: {', '.join(TERM_TYPES)})")
    return TERM_TYPES[type_]


def by_code() -> dict[int, type[Term]]:
    """Registered laws with a C implementation, by their ``C_CODE``."""
    return {cls.C_CODE: cls for cls in TERM_TYPES.values() if cls.C_CODE}


def term_from_dict(d: Mapping[str, Any], where: str = "term") -> Term:
    """Build a term from its joint-file object.

    Parameters
    ----------
    d : mapping
        ``{"type": .., <params>.., "std": {..}}``; missing parameters default to 0.
    where : str
        Location used in error messages (file and index).
    """
    if not isinstance(d, Mapping):
        raise InputError(f"{where}: a term must be an object, got {d!r}")
    kind = d.get("type")
    if not isinstance(kind, str) or kind not in TERM_TYPES:
        raise InputError(f"{where}: unknown term type {kind!r} (known: {', '.join(TERM_TYPES)})")
    cls = TERM_TYPES[kind]
    unknown = set(d) - set(cls.PARAMS) - {"type", "std"}
    if unknown:
        raise InputError(f"{where}: {kind} term has unknown field(s) {sorted(unknown)}")
    std = d.get("std", {})
    if not isinstance(std, Mapping):
        raise InputError(f"{where}: {kind} term: std must be an object, got {std!r}")
    try:
        return cls(**{p: d[p] for p in cls.PARAMS if p in d}, std=dict(std))
    except InputError as exc:
        raise InputError(f"{where}: {exc}") from None
