"""Named terms of a force-state surface, each knowing its force, slopes and parameters.

A joint's force is ``f(x, v)`` [N] as a function of its relative displacement ``x`` [m]
and velocity ``v`` [m/s] (the paper's Eq. 3, ``f = F - M a``).  A :class:`~joints.laws.surface.Surface`
is a sum of the terms defined here.  Every term gives

* ``force(x, v)`` and the partial derivatives ``dfdx``, ``dfdv`` (vectorised),
* ``kinks(x, v)``: where the term is not differentiable (the tangent is meaningless there),
* ``basis(x, v)``: the columns in which its *linear* parameters enter, so that
  ``force == basis @ [p for p in LINEAR]`` and a least-squares fit is linear in them,
* its parameter names, units and JSON form (DESIGN.md joint file).

Examples
--------
>>> t = Cubic(k3=2.0e8)
>>> round(float(t.force(0.01, 0.0)), 9)  # k3 x^3 [N] at x = 10 mm
200.0
>>> bool(Coulomb(fc=5.0).kinks(0.0, 0.0))
True
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any, ClassVar

import numpy as np
from numpy.typing import ArrayLike, NDArray

from joints.errors import InputError

Array = NDArray[np.float64]


def _arr(a: ArrayLike) -> Array:
    return np.asarray(a, dtype=float)


@dataclass(frozen=True)
class Term:
    """Base of all terms.  Subclasses set the class variables and the four methods."""

    type: ClassVar[str] = ""
    PARAMS: ClassVar[tuple[str, ...]] = ()
    LINEAR: ClassVar[tuple[str, ...]] = ()
    UNITS: ClassVar[dict[str, str]] = {}
    #: parameters that must be >= 0
    NONNEGATIVE: ClassVar[tuple[str, ...]] = ()
    #: True when f(-x, -v) == -f(x, v)
    ODD: ClassVar[bool] = True

    std: Mapping[str, float] = field(default_factory=dict, kw_only=True, compare=False)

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

    def replace(self, **changes: float) -> Term:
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

    # -- JSON -------------------------------------------------------------------------
    def to_dict(self) -> dict[str, Any]:
        """The term as in the joint file: ``{"type": .., <params>.., "std": {..}}``."""
        d: dict[str, Any] = {"type": self.type, **self.params}
        if self.std:
            d["std"] = dict(self.std)
        return d


def _contact(x: Array, gap: float) -> tuple[Array, Array]:
    """Penetration beyond a symmetric gap and the contact indicator."""
    pen = np.where(x > gap, x - gap, np.where(x < -gap, x + gap, 0.0))
    return pen, (np.abs(x) > gap).astype(float)


@dataclass(frozen=True)
class Linear(Term):
    """Linear spring and viscous damper: ``f = k x + c v``.

    Parameters
    ----------
    k : float  [N/m]
    c : float  [N s/m]
    """

    type: ClassVar[str] = "linear"
    PARAMS: ClassVar[tuple[str, ...]] = ("k", "c")
    LINEAR: ClassVar[tuple[str, ...]] = ("k", "c")
    UNITS: ClassVar[dict[str, str]] = {"k": "N/m", "c": "N s/m"}
    k: float = 0.0
    c: float = 0.0

    def force(self, x: ArrayLike, v: ArrayLike) -> Array:
        return self.k * _arr(x) + self.c * _arr(v)

    def dfdx(self, x: ArrayLike, v: ArrayLike) -> Array:
        return np.full(np.broadcast(_arr(x), _arr(v)).shape, self.k)

    def dfdv(self, x: ArrayLike, v: ArrayLike) -> Array:
        return np.full(np.broadcast(_arr(x), _arr(v)).shape, self.c)

    def basis(self, x: ArrayLike, v: ArrayLike) -> Array:
        x, v = np.broadcast_arrays(_arr(x), _arr(v))
        return np.stack([x, v], axis=-1)


@dataclass(frozen=True)
class Cubic(Term):
    """Cubic (hardening for ``k3 > 0``) spring: ``f = k3 x^3``.

    Parameters
    ----------
    k3 : float  [N/m^3]
    """

    type: ClassVar[str] = "cubic"
    PARAMS: ClassVar[tuple[str, ...]] = ("k3",)
    LINEAR: ClassVar[tuple[str, ...]] = ("k3",)
    UNITS: ClassVar[dict[str, str]] = {"k3": "N/m^3"}
    k3: float = 0.0

    def force(self, x: ArrayLike, v: ArrayLike) -> Array:
        x = _arr(x)
        return self.k3 * x**3 + 0.0 * _arr(v)

    def dfdx(self, x: ArrayLike, v: ArrayLike) -> Array:
        x = _arr(x)
        return 3.0 * self.k3 * x**2 + 0.0 * _arr(v)

    def dfdv(self, x: ArrayLike, v: ArrayLike) -> Array:
        return np.zeros(np.broadcast(_arr(x), _arr(v)).shape)

    def basis(self, x: ArrayLike, v: ArrayLike) -> Array:
        x, _ = np.broadcast_arrays(_arr(x), _arr(v))
        return (x**3)[..., None]


@dataclass(frozen=True)
class Coulomb(Term):
    """Coulomb friction with optional microslip.

    ``f = fc * sign(v)`` for ``v_slip == 0``; otherwise the force ramps linearly to its
    level over ``|v| < v_slip`` (the paper saw it ramp "over the first 50 mm/s"):
    ``f = fc * clip(v / v_slip, -1, 1)``.

    Parameters
    ----------
    fc : float  [N]     friction level, >= 0
    v_slip : float  [m/s]   microslip ramp width, >= 0
    """

    type: ClassVar[str] = "coulomb"
    PARAMS: ClassVar[tuple[str, ...]] = ("fc", "v_slip")
    LINEAR: ClassVar[tuple[str, ...]] = ("fc",)
    UNITS: ClassVar[dict[str, str]] = {"fc": "N", "v_slip": "m/s"}
    NONNEGATIVE: ClassVar[tuple[str, ...]] = ("fc", "v_slip")
    fc: float = 0.0
    v_slip: float = 0.0

    def _shape(self, v: Array) -> Array:
        if self.v_slip > 0.0:
            return np.clip(v / self.v_slip, -1.0, 1.0)
        return np.sign(v)

    def force(self, x: ArrayLike, v: ArrayLike) -> Array:
        x, v = np.broadcast_arrays(_arr(x), _arr(v))
        return self.fc * self._shape(v)

    def dfdx(self, x: ArrayLike, v: ArrayLike) -> Array:
        return np.zeros(np.broadcast(_arr(x), _arr(v)).shape)

    def dfdv(self, x: ArrayLike, v: ArrayLike) -> Array:
        x, v = np.broadcast_arrays(_arr(x), _arr(v))
        if self.v_slip > 0.0:
            return np.where(np.abs(v) < self.v_slip, self.fc / self.v_slip, 0.0)
        return np.zeros(v.shape)

    def kinks(self, x: ArrayLike, v: ArrayLike) -> NDArray[np.bool_]:
        x, v = np.broadcast_arrays(_arr(x), _arr(v))
        if self.fc == 0.0:
            return np.zeros(v.shape, dtype=bool)
        if self.v_slip > 0.0:
            return np.abs(v) == self.v_slip
        return v == 0.0

    def basis(self, x: ArrayLike, v: ArrayLike) -> Array:
        x, v = np.broadcast_arrays(_arr(x), _arr(v))
        return self._shape(v)[..., None]


@dataclass(frozen=True)
class Deadband(Term):
    """Symmetric deadband with contact stiffness and damping (bumpers, impact).

    ``f = k (x - gap) + c v`` for ``x > gap``, ``k (x + gap) + c v`` for ``x < -gap``,
    zero inside the clearance ``|x| <= gap``.

    Parameters
    ----------
    gap : float  [m]   half clearance, >= 0
    k : float  [N/m]   contact stiffness
    c : float  [N s/m] contact damping
    """

    type: ClassVar[str] = "deadband"
    PARAMS: ClassVar[tuple[str, ...]] = ("gap", "k", "c")
    LINEAR: ClassVar[tuple[str, ...]] = ("k", "c")
    UNITS: ClassVar[dict[str, str]] = {"gap": "m", "k": "N/m", "c": "N s/m"}
    NONNEGATIVE: ClassVar[tuple[str, ...]] = ("gap",)
    gap: float = 0.0
    k: float = 0.0
    c: float = 0.0

    def force(self, x: ArrayLike, v: ArrayLike) -> Array:
        x, v = np.broadcast_arrays(_arr(x), _arr(v))
        pen, on = _contact(x, self.gap)
        return self.k * pen + self.c * v * on

    def dfdx(self, x: ArrayLike, v: ArrayLike) -> Array:
        x, v = np.broadcast_arrays(_arr(x), _arr(v))
        return self.k * _contact(x, self.gap)[1]

    def dfdv(self, x: ArrayLike, v: ArrayLike) -> Array:
        x, v = np.broadcast_arrays(_arr(x), _arr(v))
        return self.c * _contact(x, self.gap)[1]

    def kinks(self, x: ArrayLike, v: ArrayLike) -> NDArray[np.bool_]:
        x, v = np.broadcast_arrays(_arr(x), _arr(v))
        if self.k == 0.0 and self.c == 0.0:
            return np.zeros(x.shape, dtype=bool)
        return np.abs(x) == self.gap

    def basis(self, x: ArrayLike, v: ArrayLike) -> Array:
        x, v = np.broadcast_arrays(_arr(x), _arr(v))
        pen, on = _contact(x, self.gap)
        return np.stack([pen, v * on], axis=-1)


@dataclass(frozen=True)
class QuadraticDamping(Term):
    """Quadratic (drag-like) damping: ``f = c2 v |v|``.

    Parameters
    ----------
    c2 : float  [N s^2/m^2]
    """

    type: ClassVar[str] = "quadratic_damping"
    PARAMS: ClassVar[tuple[str, ...]] = ("c2",)
    LINEAR: ClassVar[tuple[str, ...]] = ("c2",)
    UNITS: ClassVar[dict[str, str]] = {"c2": "N s^2/m^2"}
    c2: float = 0.0

    def force(self, x: ArrayLike, v: ArrayLike) -> Array:
        x, v = np.broadcast_arrays(_arr(x), _arr(v))
        return self.c2 * v * np.abs(v)

    def dfdx(self, x: ArrayLike, v: ArrayLike) -> Array:
        return np.zeros(np.broadcast(_arr(x), _arr(v)).shape)

    def dfdv(self, x: ArrayLike, v: ArrayLike) -> Array:
        x, v = np.broadcast_arrays(_arr(x), _arr(v))
        return 2.0 * self.c2 * np.abs(v)

    def basis(self, x: ArrayLike, v: ArrayLike) -> Array:
        x, v = np.broadcast_arrays(_arr(x), _arr(v))
        return (v * np.abs(v))[..., None]


@dataclass(frozen=True)
class Constant(Term):
    """Constant force, a preload or offset: ``f = f0``.

    Parameters
    ----------
    f0 : float  [N]
    """

    type: ClassVar[str] = "constant"
    PARAMS: ClassVar[tuple[str, ...]] = ("f0",)
    LINEAR: ClassVar[tuple[str, ...]] = ("f0",)
    UNITS: ClassVar[dict[str, str]] = {"f0": "N"}
    ODD: ClassVar[bool] = False
    f0: float = 0.0

    def force(self, x: ArrayLike, v: ArrayLike) -> Array:
        return np.full(np.broadcast(_arr(x), _arr(v)).shape, self.f0)

    def dfdx(self, x: ArrayLike, v: ArrayLike) -> Array:
        return np.zeros(np.broadcast(_arr(x), _arr(v)).shape)

    def dfdv(self, x: ArrayLike, v: ArrayLike) -> Array:
        return np.zeros(np.broadcast(_arr(x), _arr(v)).shape)

    def basis(self, x: ArrayLike, v: ArrayLike) -> Array:
        return np.ones(np.broadcast(_arr(x), _arr(v)).shape)[..., None]


@dataclass(frozen=True)
class QuadraticStiffness(Term):
    """Quadratic (asymmetric) spring: ``f = k2 x^2``.

    Even in x: one side of the spring is stiffer than the other (with a cubic, the general
    cubic polynomial spring, e.g. a hardening spring whose centre is off the sensor's zero).

    Parameters
    ----------
    k2 : float  [N/m^2]
    """

    type: ClassVar[str] = "quadratic_stiffness"
    PARAMS: ClassVar[tuple[str, ...]] = ("k2",)
    LINEAR: ClassVar[tuple[str, ...]] = ("k2",)
    UNITS: ClassVar[dict[str, str]] = {"k2": "N/m^2"}
    ODD: ClassVar[bool] = False
    k2: float = 0.0

    def force(self, x: ArrayLike, v: ArrayLike) -> Array:
        x, v = np.broadcast_arrays(_arr(x), _arr(v))
        return self.k2 * x * x

    def dfdx(self, x: ArrayLike, v: ArrayLike) -> Array:
        x, v = np.broadcast_arrays(_arr(x), _arr(v))
        return 2.0 * self.k2 * x

    def dfdv(self, x: ArrayLike, v: ArrayLike) -> Array:
        return np.zeros(np.broadcast(_arr(x), _arr(v)).shape)

    def basis(self, x: ArrayLike, v: ArrayLike) -> Array:
        x, v = np.broadcast_arrays(_arr(x), _arr(v))
        return (x * x)[..., None]


#: term classes by their ``type`` string in the joint file
TERM_TYPES: dict[str, type[Term]] = {
    cls.type: cls for cls in (Linear, Cubic, Coulomb, Deadband, QuadraticDamping, Constant,
                              QuadraticStiffness)
}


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
    if kind not in TERM_TYPES:
        raise InputError(f"{where}: unknown term type {kind!r} (known: {', '.join(TERM_TYPES)})")
    cls = TERM_TYPES[kind]
    unknown = set(d) - set(cls.PARAMS) - {"type", "std"}
    if unknown:
        raise InputError(f"{where}: {kind} term has unknown field(s) {sorted(unknown)}")
    try:
        return cls(**{p: d[p] for p in cls.PARAMS if p in d}, std=dict(d.get("std", {})))
    except InputError as exc:
        raise InputError(f"{where}: {exc}") from None
