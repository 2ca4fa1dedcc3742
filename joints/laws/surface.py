"""A fitted force-state surface: a sum of named terms (linear, cubic, Coulomb, ...).

Examples
--------
>>> from joints.laws.terms import Linear, Cubic
>>> s = Surface((Linear(k=8000.0, c=5.0),)) + Cubic(k3=1e8)
>>> float(s.force(0.01, 0.1))
180.5
>>> [t.type for t in s.terms]
['linear', 'cubic']
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from joints.errors import InputError
from joints.laws.terms import Term, term_from_dict

Array = NDArray[np.float64]
Range = tuple[tuple[float, float], tuple[float, float]]


def _check_range(valid: Any, where: str) -> Range | None:
    if valid is None:
        return None
    try:
        (x0, x1), (v0, v1) = valid
        out = ((float(x0), float(x1)), (float(v0), float(v1)))
    except (TypeError, ValueError):
        raise InputError(
            f"{where}: valid range must be ((xmin, xmax), (vmin, vmax)), got {valid!r}") from None
    for name, (lo, hi) in zip(("x", "v"), out, strict=True):
        if not (math.isfinite(lo) and math.isfinite(hi) and lo < hi):
            raise InputError(f"{where}: valid range of {name} must be finite with min < max, got {(lo, hi)}")
    return out


@dataclass(frozen=True)
class Surface:
    """Force-state surface ``f(x, v) = sum of terms``.

    Parameters
    ----------
    terms : sequence of Term
        The named terms; their forces add.
    valid : ((xmin, xmax), (vmin, vmax)) or None  [m, m/s]
        Range of states the surface was identified over (None: not stated).
    """

    terms: tuple[Term, ...] = ()
    valid: Range | None = None

    def __post_init__(self) -> None:
        terms = tuple(self.terms)
        for i, t in enumerate(terms):
            if not isinstance(t, Term):
                raise InputError(f"surface term {i}: expected a Term, got {t!r}")
        object.__setattr__(self, "terms", terms)
        object.__setattr__(self, "valid", _check_range(self.valid, "surface"))

    def __add__(self, other: Surface | Term) -> Surface:
        extra = other.terms if isinstance(other, Surface) else (other,)
        return dataclasses.replace(self, terms=self.terms + tuple(extra))

    # -- physics -------------------------------------------------------------------------
    def force(self, x: ArrayLike, v: ArrayLike) -> Array:
        """Joint force [N] at displacement ``x`` [m] and velocity ``v`` [m/s]."""
        x, v = np.asarray(x, float), np.asarray(v, float)
        out = np.zeros(np.broadcast(x, v).shape)
        for t in self.terms:
            out = out + t.force(x, v)
        return out

    def dfdx(self, x: ArrayLike, v: ArrayLike) -> Array:
        """Tangent stiffness df/dx [N/m]."""
        out = np.zeros(np.broadcast(np.asarray(x, float), np.asarray(v, float)).shape)
        for t in self.terms:
            out = out + t.dfdx(x, v)
        return out

    def dfdv(self, x: ArrayLike, v: ArrayLike) -> Array:
        """Tangent damping df/dv [N s/m]."""
        out = np.zeros(np.broadcast(np.asarray(x, float), np.asarray(v, float)).shape)
        for t in self.terms:
            out = out + t.dfdv(x, v)
        return out

    def kinks(self, x: ArrayLike, v: ArrayLike) -> NDArray[np.bool_]:
        """True where some term is not differentiable."""
        out = np.zeros(np.broadcast(np.asarray(x, float), np.asarray(v, float)).shape, bool)
        for t in self.terms:
            out = out | t.kinks(x, v)
        return out

    @property
    def has_memory(self) -> bool:
        """True when some term has internal states (its force depends on the history)."""
        return any(t.N_STATES for t in self.terms)

    def periodic_force(self, x: ArrayLike, v: ArrayLike, period: float
                       ) -> tuple[Array, Array, Array]:
        """Force [N] over one period of a periodic motion and its (Nt, Nt) sensitivities.

        ``x`` [m], ``v`` [m/s]: equally spaced samples of one period ``period`` [s]; see
        :func:`joints.laws.periodic.periodic_force` (the states carried round until they repeat).
        """
        from joints.laws.periodic import periodic_force

        return periodic_force(self.terms, np.asarray(x, float), np.asarray(v, float), period)

    @property
    def is_odd(self) -> bool:
        """True when ``f(-x, -v) == -f(x, v)`` for every term."""
        return all(t.ODD for t in self.terms)

    # -- lookup ------------------------------------------------------------------------
    def find(self, type_: str) -> list[int]:
        """Indices of the terms of a type (``"linear"``, ``"coulomb"``, ...)."""
        return [i for i, t in enumerate(self.terms) if t.type == type_]

    def types(self) -> list[str]:
        """Term types in order."""
        return [t.type for t in self.terms]

    # -- JSON --------------------------------------------------------------------------
    def to_dict(self) -> dict[str, Any]:
        """The ``"surface"`` object of the joint file."""
        d: dict[str, Any] = {"terms": [t.to_dict() for t in self.terms]}
        if self.valid is not None:
            d["valid_range"] = {"x": list(self.valid[0]), "v": list(self.valid[1])}
        return d

    @classmethod
    def from_dict(cls, d: Mapping[str, Any], where: str = "surface") -> Surface:
        """Read the ``"surface"`` object of the joint file."""
        if not isinstance(d, Mapping) or not isinstance(d.get("terms"), Sequence):
            raise InputError(f"{where}: expected an object with a list 'terms'")
        terms = tuple(term_from_dict(t, f"{where}.terms[{i}]") for i, t in enumerate(d["terms"]))
        vr = d.get("valid_range")
        valid = None
        if vr is not None:
            if not isinstance(vr, Mapping) or "x" not in vr or "v" not in vr:
                raise InputError(f"{where}.valid_range: expected {{'x': [lo, hi], 'v': [lo, hi]}}")
            valid = (vr["x"], vr["v"])
        return cls(terms, _check_range(valid, f"{where}.valid_range"))
