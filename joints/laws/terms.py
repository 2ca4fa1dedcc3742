"""Named terms of a force-state surface, each knowing its force, slopes and parameters.

A joint's force is ``f(x, v)`` [N] as a function of its relative displacement ``x`` [m]
and velocity ``v`` [m/s] (the paper's Eq. 3, ``f = F - M a``).  A :class:`~joints.laws.surface.Surface`
is a sum of the terms defined here.  Every term gives

* ``force(x, v)`` and the partial derivatives ``dfdx``, ``dfdv`` (vectorised),
* ``kinks(x, v)``: where the term is not differentiable (the tangent is meaningless there),
* ``basis(x, v)``: the columns in which its *linear* parameters enter, so that
  ``force == basis @ [p for p in LINEAR]`` and a least-squares fit is linear in them,
* its parameter names, units and JSON form (the joint file, ``docs/joint-file.md``),
* every other fact the product needs of it: its energy split and potential, step bounds,
  break points, closed-form secant, C code, effect-library entry (:mod:`joints.laws.base`).

Examples
--------
>>> t = Cubic(k3=2.0e8)
>>> round(float(t.force(0.01, 0.0)), 9)  # k3 x^3 [N] at x = 10 mm
200.0
>>> bool(Coulomb(fc=5.0).kinks(0.0, 0.0))
True
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import ClassVar

import numpy as np
from numpy.typing import ArrayLike, NDArray

from joints.laws.base import (
    TERM_TYPES,
    EffectInfo,
    Switch,
    Term,
    _arr,
    by_code,
    law_class,
    term_from_dict,
)

Array = NDArray[np.float64]
__all__ = ["TERM_TYPES", "Term", "by_code", "law_class", "term_from_dict", "Linear", "Cubic",
           "Coulomb", "Stribeck", "Deadband", "QuadraticDamping", "SaturatingDamping", "Constant",
           "QuadraticStiffness"]


def _slip_shape(v: Array, v_slip: float) -> Array:
    """The sign of a friction force: ``sign(v)``, or a microslip ramp ``clip(v / v_slip)``."""
    if v_slip > 0.0:
        return np.clip(v / v_slip, -1.0, 1.0)
    return np.sign(v)


def _contact(x: Array, gap: float) -> tuple[Array, Array]:
    """Penetration beyond a symmetric gap and the contact indicator.

    ``x - clip(x, -gap, gap)`` is ``x - gap``, ``x + gap`` or exactly 0, as the nested
    ``where`` it replaces, and 11x faster here (measured: 106 us against 1.2 ms on 25,000
    samples)."""
    pen = x - np.clip(x, -gap, gap)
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
    C_CODE: ClassVar[int] = 1
    C_CASE: ClassVar[str] = """
        *cons = p[0] * d;
        *diss = p[1] * w;"""
    EFFECT: ClassVar[EffectInfo | None] = EffectInfo(
        "linear spring and damper", "a plane: a slope in x (a spring) or in v (a viscous damper)")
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

    def split(self) -> tuple[Term | None, Term | None]:
        return Linear(k=self.k), Linear(c=self.c)

    def potential(self, d: ArrayLike) -> Array:
        return 0.5 * self.k * _arr(d) ** 2

    def step_bounds(self, d0: float, w0: float, d_ref: float, w_ref: float) -> tuple[float, float]:
        return abs(self.k), abs(self.c)

    def secant(self, amplitude: float, omega: float) -> tuple[float, float]:
        return self.k, self.c

    def evidence(self, x: Array, v: Array) -> str:
        return f"plane: k = {self.k:.4g} N/m, c = {self.c:.4g} N s/m"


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
    C_CODE: ClassVar[int] = 2
    C_CASE: ClassVar[str] = """
        *cons = p[0] * (d * d * d);
        *diss = 0.0;"""
    EFFECT: ClassVar[EffectInfo | None] = EffectInfo(
        "cubic spring (hardening or softening)",
        "a cubic in x and flat in v: the residual bends up (hardening) or down at large |x|")
    AUTO: ClassVar[int] = 1
    k3: float = 0.0

    def force(self, x: ArrayLike, v: ArrayLike) -> Array:
        x = _arr(x)
        return self.k3 * (x * x * x) + 0.0 * _arr(v)    # as the C law; x**3 calls pow

    def dfdx(self, x: ArrayLike, v: ArrayLike) -> Array:
        x = _arr(x)
        return 3.0 * self.k3 * x**2 + 0.0 * _arr(v)

    def dfdv(self, x: ArrayLike, v: ArrayLike) -> Array:
        return np.zeros(np.broadcast(_arr(x), _arr(v)).shape)

    def basis(self, x: ArrayLike, v: ArrayLike) -> Array:
        x, _ = np.broadcast_arrays(_arr(x), _arr(v))
        return (x * x * x)[..., None]    # as the C law (x**3 calls pow: ~90x slower here)

    def split(self) -> tuple[Term | None, Term | None]:
        return self, None

    def potential(self, d: ArrayLike) -> Array:
        d2 = np.square(_arr(d))   # (d^2)^2: numpy's d**4 calls pow, several times slower
        return 0.25 * self.k3 * (d2 * d2)

    def step_bounds(self, d0: float, w0: float, d_ref: float, w_ref: float) -> tuple[float, float]:
        return 3 * abs(self.k3) * d_ref**2, 0.0

    def secant(self, amplitude: float, omega: float) -> tuple[float, float]:
        # first harmonic of k3 A^3 cos^3 = (3/4) k3 A^3 cos + ...
        return 0.75 * self.k3 * amplitude**2, 0.0

    def evidence(self, x: Array, v: Array) -> str:
        xm = float(np.max(np.abs(x)))
        kind = "hardening" if self.k3 > 0 else "softening"
        return f"{kind} cubic, {self.k3 * xm ** 3:.3g} N at |x| = {xm:.3g} m"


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
    SMOOTH: ClassVar[bool] = False
    SWITCH: ClassVar[Switch | None] = Switch("v", "v_slip", "friction")
    C_CODE: ClassVar[int] = 3
    C_CASE: ClassVar[str] = """
        *cons = 0.0;
        if (mode == FS_MODE_STATE) {
            if (p[1] > 0.0) {
                r = w / p[1];
                r = r > 1.0 ? 1.0 : (r < -1.0 ? -1.0 : r);
            } else {
                r = (double)((w > 0.0) - (w < 0.0));
            }
            *diss = p[0] * r;
        } else {
            *diss = mode > 0 ? p[0] : (mode < 0 ? -p[0] : (p[0] / (p[1] > 0.0 ? p[1] : reg)) * w);
        }"""
    EFFECT: ClassVar[EffectInfo | None] = EffectInfo(
        "Coulomb friction",
        "a step across v = 0: the force jumps by 2 fc where the velocity changes sign")
    #: a rig rubs in more than one place (the device and the velocity transducer: two
    #: levels, two microslip widths), so ``--terms auto`` may add it twice
    AUTO: ClassVar[int] = 2
    fc: float = 0.0
    v_slip: float = 0.0

    def _shape(self, v: Array) -> Array:
        return _slip_shape(v, self.v_slip)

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

    def breaks(self) -> tuple[tuple[float, ...], tuple[float, ...]]:
        return (), ((self.v_slip, -self.v_slip) if self.v_slip > 0.0 else ())

    def split(self) -> tuple[Term | None, Term | None]:
        return None, self

    def step_bounds(self, d0: float, w0: float, d_ref: float, w_ref: float) -> tuple[float, float]:
        return 0.0, (self.fc / self.v_slip if self.v_slip > 0 else 0.0)

    def nominals(self) -> tuple[tuple[float, ...], tuple[float, ...]]:
        return (), ((self.v_slip,) if self.v_slip > 0 else ())

    def secant(self, amplitude: float, omega: float) -> tuple[float, float]:
        vamp = amplitude * omega
        if self.v_slip <= 0.0:
            return 0.0, 4.0 * self.fc / (math.pi * vamp)
        if vamp <= self.v_slip:
            return 0.0, self.fc / self.v_slip
        # describing function of a saturation of slope fc / v_slip, in the velocity
        r = self.v_slip / vamp
        return 0.0, (2.0 / math.pi) * (self.fc / self.v_slip) * (math.asin(r) + r * math.sqrt(1 - r * r))

    def evidence(self, x: Array, v: Array) -> str:
        s = f"step of {2 * self.fc:.3g} N across v = 0"
        if self.v_slip > 0:
            s += f", ramping over |v| < {self.v_slip:.3g} m/s"
        return s

    @classmethod
    def search_grid(cls, x: Array, v: Array, t: Array) -> Array:
        vmax = float(np.max(np.abs(v)))
        return np.concatenate([[0.0], vmax * np.geomspace(1e-3, 0.3, 24)])


@dataclass(frozen=True)
class Stribeck(Term):
    """Stribeck friction: a static level above the sliding level, falling with speed.

    ``f = s(v) (fc + (fs - fc) exp(-(v / vs)^2))`` with ``s(v) = sign(v)`` for ``v_slip == 0``
    and ``s(v) = clip(v / v_slip, -1, 1)`` otherwise (microslip, as for :class:`Coulomb`).
    The friction law of ball screws and sliding joints: the force needed to break loose,
    ``fs``, exceeds the Coulomb level ``fc`` it settles to beyond the Stribeck velocity ``vs``.
    ``vs = 0`` is Coulomb friction at ``fc``.

    Parameters
    ----------
    fc : float  [N]      Coulomb (sliding) level, >= 0
    fs : float  [N]      static (breakaway) level, >= 0
    vs : float  [m/s]    Stribeck velocity, >= 0
    v_slip : float  [m/s]   microslip ramp width, >= 0
    """

    type: ClassVar[str] = "stribeck"
    PARAMS: ClassVar[tuple[str, ...]] = ("fc", "fs", "vs", "v_slip")
    LINEAR: ClassVar[tuple[str, ...]] = ("fc", "fs")
    UNITS: ClassVar[dict[str, str]] = {"fc": "N", "fs": "N", "vs": "m/s", "v_slip": "m/s"}
    NONNEGATIVE: ClassVar[tuple[str, ...]] = ("fc", "fs", "vs", "v_slip")
    SMOOTH: ClassVar[bool] = False
    SWITCH: ClassVar[Switch | None] = Switch("v", "v_slip", "friction")
    C_CODE: ClassVar[int] = 8
    C_CASE: ClassVar[str] = """
        const double q = p[2] > 0.0 ? w / p[2] : 0.0;
        const double g = p[0] + (p[1] - p[0]) * (p[2] > 0.0 ? exp(-q * q) : 0.0);
        if (mode == FS_MODE_STATE) {
            if (p[3] > 0.0) {
                r = w / p[3];
                r = r > 1.0 ? 1.0 : (r < -1.0 ? -1.0 : r);
            } else {
                r = (double)((w > 0.0) - (w < 0.0));
            }
        } else {
            r = mode > 0 ? 1.0 : (mode < 0 ? -1.0 : w / (p[3] > 0.0 ? p[3] : reg));
        }
        *cons = 0.0;
        *diss = r * g;"""
    EFFECT: ClassVar[EffectInfo | None] = EffectInfo(
        "Stribeck friction",
        "a step across v = 0 that is highest at low speed: the force falls from fs to fc as "
        "|v| passes vs")
    AUTO: ClassVar[int] = 1
    #: Coulomb friction is Stribeck friction with vs = 0: tried where a Coulomb term is
    REFINES: ClassVar[str | None] = "coulomb"
    fc: float = 0.0
    fs: float = 0.0
    vs: float = 0.0
    v_slip: float = 0.0

    def _shape(self, v: Array) -> Array:
        return _slip_shape(v, self.v_slip)

    def _decay(self, v: Array) -> Array:
        if self.vs > 0.0:
            return np.exp(-(v / self.vs) ** 2)
        return np.zeros(v.shape)

    def force(self, x: ArrayLike, v: ArrayLike) -> Array:
        x, v = np.broadcast_arrays(_arr(x), _arr(v))
        return self._shape(v) * (self.fc + (self.fs - self.fc) * self._decay(v))

    def dfdx(self, x: ArrayLike, v: ArrayLike) -> Array:
        return np.zeros(np.broadcast(_arr(x), _arr(v)).shape)

    def dfdv(self, x: ArrayLike, v: ArrayLike) -> Array:
        x, v = np.broadcast_arrays(_arr(x), _arr(v))
        e = self._decay(v)
        g = self.fc + (self.fs - self.fc) * e
        dg = (self.fs - self.fc) * e * (-2.0 * v / self.vs**2) if self.vs > 0.0 else 0.0 * v
        ds = (np.where(np.abs(v) < self.v_slip, 1.0 / self.v_slip, 0.0) if self.v_slip > 0.0
              else np.zeros(v.shape))
        return ds * g + self._shape(v) * dg

    def kinks(self, x: ArrayLike, v: ArrayLike) -> NDArray[np.bool_]:
        x, v = np.broadcast_arrays(_arr(x), _arr(v))
        if self.fc == 0.0 and self.fs == 0.0:
            return np.zeros(v.shape, dtype=bool)
        if self.v_slip > 0.0:
            return np.abs(v) == self.v_slip
        return v == 0.0

    def basis(self, x: ArrayLike, v: ArrayLike) -> Array:
        x, v = np.broadcast_arrays(_arr(x), _arr(v))
        s, e = self._shape(v), self._decay(v)
        return np.stack([s * (1.0 - e), s * e], axis=-1)

    def breaks(self) -> tuple[tuple[float, ...], tuple[float, ...]]:
        return (), ((self.v_slip, -self.v_slip) if self.v_slip > 0.0 else ())

    def split(self) -> tuple[Term | None, Term | None]:
        return None, self

    def step_bounds(self, d0: float, w0: float, d_ref: float, w_ref: float) -> tuple[float, float]:
        # the ramp's slope at its steepest, plus the steepest fall of the Stribeck curve
        # (|d/dv exp(-(v/vs)^2)| peaks at v = vs / sqrt(2) with sqrt(2 / e) / vs)
        c = max(self.fc, self.fs) / self.v_slip if self.v_slip > 0 else 0.0
        if self.vs > 0:
            c += abs(self.fs - self.fc) * math.sqrt(2.0 / math.e) / self.vs
        return 0.0, c

    def nominals(self) -> tuple[tuple[float, ...], tuple[float, ...]]:
        return (), tuple(s for s in (self.v_slip, self.vs) if s > 0)

    def problem(self) -> str:
        if self.fs < self.fc:
            return (f"stribeck: the static level fs = {self.fs:.4g} N is below the sliding level "
                    f"fc = {self.fc:.4g} N (not Stribeck friction)")
        return ""

    def evidence(self, x: Array, v: Array) -> str:
        return (f"friction {self.fs:.3g} N at rest falling to {self.fc:.3g} N beyond "
                f"|v| ~ {self.vs:.3g} m/s")

    @classmethod
    def search_param(cls) -> str | None:
        return "vs"

    @classmethod
    def search_grid(cls, x: Array, v: Array, t: Array) -> Array:
        vmax = float(np.max(np.abs(v)))
        return vmax * np.geomspace(3e-3, 0.6, 24)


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
    SMOOTH: ClassVar[bool] = False
    SWITCH: ClassVar[Switch | None] = Switch("x", "gap", "contact")
    C_CODE: ClassVar[int] = 4
    C_CASE: ClassVar[str] = """
        if (mode == FS_MODE_STATE ? d > p[0] : mode > 0) {
            *cons = p[1] * (d - p[0]);
            *diss = p[2] * w;
        } else if (mode == FS_MODE_STATE ? d < -p[0] : mode < 0) {
            *cons = p[1] * (d + p[0]);
            *diss = p[2] * w;
        } else {
            *cons = 0.0;
            *diss = 0.0;
        }"""
    EFFECT: ClassVar[EffectInfo | None] = EffectInfo(
        "deadband with contact (impact, bumpers)", "flat inside a gap |x| < gap, then steep beyond it")
    AUTO: ClassVar[int] = 1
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

    def breaks(self) -> tuple[tuple[float, ...], tuple[float, ...]]:
        return (self.gap, -self.gap), ()

    def split(self) -> tuple[Term | None, Term | None]:
        return Deadband(gap=self.gap, k=self.k), Deadband(gap=self.gap, c=self.c)

    def potential(self, d: ArrayLike) -> Array:
        pen, _ = _contact(_arr(d), self.gap)
        return 0.5 * self.k * pen**2

    def step_bounds(self, d0: float, w0: float, d_ref: float, w_ref: float) -> tuple[float, float]:
        return abs(self.k), abs(self.c)

    def nominals(self) -> tuple[tuple[float, ...], tuple[float, ...]]:
        return ((self.gap,) if self.gap > 0 else ()), ()

    def secant(self, amplitude: float, omega: float) -> tuple[float, float]:
        if amplitude <= self.gap:
            return 0.0, 0.0
        # in contact over |theta| < th0 and |theta - pi| < th0 of the cycle x = A cos(theta)
        th0 = math.acos(self.gap / amplitude)
        share = (2.0 / math.pi) * (th0 - math.sin(th0) * math.cos(th0))
        return self.k * share, self.c * share

    def evidence(self, x: Array, v: Array) -> str:
        return (f"flat for |x| < {self.gap:.3g} m, slope {self.k:.3g} N/m beyond "
                f"({np.mean(np.abs(x) > self.gap):.0%} of samples in contact)")

    @classmethod
    def search_grid(cls, x: Array, v: Array, t: Array) -> Array:
        # gaps where contact still holds enough samples to fit its stiffness
        return np.quantile(np.abs(x), np.linspace(0.0, 0.97, 40))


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
    #: smooth force but a kink in its slope at v = 0: RK4 loses its fourth order there
    SMOOTH: ClassVar[bool] = False
    C_CODE: ClassVar[int] = 5
    C_CASE: ClassVar[str] = """
        *cons = 0.0;
        *diss = p[0] * w * fabs(w);"""
    EFFECT: ClassVar[EffectInfo | None] = EffectInfo(
        "quadratic (drag-like) damping", "a slope in v that grows with |v|: odd in v, flat in x")
    AUTO: ClassVar[int] = 1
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

    def split(self) -> tuple[Term | None, Term | None]:
        return None, self

    def step_bounds(self, d0: float, w0: float, d_ref: float, w_ref: float) -> tuple[float, float]:
        return 0.0, 2 * abs(self.c2) * w_ref

    def secant(self, amplitude: float, omega: float) -> tuple[float, float]:
        return 0.0, 8.0 * self.c2 * amplitude * omega / (3.0 * math.pi)

    def evidence(self, x: Array, v: Array) -> str:
        vm = float(np.max(np.abs(v)))
        return f"slope in v growing with |v|: {self.c2 * vm ** 2:.3g} N at |v| = {vm:.3g} m/s"


@dataclass(frozen=True)
class SaturatingDamping(Term):
    """Saturating damper: ``f = cs vs tanh(v / vs)``.

    Viscous with the rate ``cs`` at low speed, its force levels off at ``cs vs`` beyond the
    speed ``vs``: a damper with a blow-off (relief) valve, a viscous element whose drive
    saturates.  Beside a linear damper ``c`` the joint's rate goes from ``c + cs`` at rest to
    ``c`` at speeds well above ``vs``; ``cs`` of either sign (``cs < 0``: damping that grows
    with the speed and levels off, as in the Silverbox circuit).  Smooth (a rounded microslip
    friction of level ``cs vs``).  ``vs = 0`` carries no force.

    Parameters
    ----------
    cs : float  [N s/m]   rate at rest (either sign)
    vs : float  [m/s]     saturation speed, >= 0
    """

    type: ClassVar[str] = "saturating_damping"
    PARAMS: ClassVar[tuple[str, ...]] = ("cs", "vs")
    LINEAR: ClassVar[tuple[str, ...]] = ("cs",)
    SCAN_BEYOND: ClassVar[tuple[str, ...]] = ("vs",)
    UNITS: ClassVar[dict[str, str]] = {"cs": "N s/m", "vs": "m/s"}
    NONNEGATIVE: ClassVar[tuple[str, ...]] = ("vs",)
    C_CODE: ClassVar[int] = 13
    C_CASE: ClassVar[str] = """
        *cons = 0.0;
        *diss = p[1] > 0.0 ? p[0] * p[1] * tanh(w / p[1]) : 0.0;"""
    EFFECT: ClassVar[EffectInfo | None] = EffectInfo(
        "saturating damping (a damping rate that changes with the speed and levels off)",
        "a slope in v near v = 0 that differs from the slope at high |v|, smoothly: odd in v, "
        "flat in x",
        # a saturating damper with a small vs is a rounded Coulomb step: ranked only when
        # named, so that friction is named friction
        default=False)
    cs: float = 0.0
    vs: float = 0.0

    def force(self, x: ArrayLike, v: ArrayLike) -> Array:
        x, v = np.broadcast_arrays(_arr(x), _arr(v))
        if self.vs <= 0.0:
            return np.zeros(v.shape)
        return self.cs * self.vs * np.tanh(v / self.vs)

    def dfdx(self, x: ArrayLike, v: ArrayLike) -> Array:
        return np.zeros(np.broadcast(_arr(x), _arr(v)).shape)

    def dfdv(self, x: ArrayLike, v: ArrayLike) -> Array:
        x, v = np.broadcast_arrays(_arr(x), _arr(v))
        if self.vs <= 0.0:
            return np.zeros(v.shape)
        return self.cs / np.cosh(np.minimum(np.abs(v / self.vs), 350.0)) ** 2

    def basis(self, x: ArrayLike, v: ArrayLike) -> Array:
        x, v = np.broadcast_arrays(_arr(x), _arr(v))
        if self.vs <= 0.0:
            return np.zeros((*v.shape, 1))
        return (self.vs * np.tanh(v / self.vs))[..., None]

    def split(self) -> tuple[Term | None, Term | None]:
        return None, self

    def step_bounds(self, d0: float, w0: float, d_ref: float, w_ref: float) -> tuple[float, float]:
        return 0.0, (abs(self.cs) if self.vs > 0.0 else 0.0)

    def nominals(self) -> tuple[tuple[float, ...], tuple[float, ...]]:
        return (), ((self.vs,) if self.vs > 0 else ())

    def evidence(self, x: Array, v: Array) -> str:
        return (f"damping rate {self.cs:+.3g} N s/m at rest, levelling off at "
                f"{self.cs * self.vs:+.3g} N beyond {self.vs:.3g} m/s")

    @classmethod
    def search_grid(cls, x: Array, v: Array, t: Array) -> Array:
        vmax = float(np.max(np.abs(v)))
        return vmax * np.geomspace(1e-2, 1.0, 24)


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
    C_CODE: ClassVar[int] = 6
    C_CASE: ClassVar[str] = """
        *cons = p[0];
        *diss = 0.0;"""
    EFFECT: ClassVar[EffectInfo | None] = EffectInfo(
        "constant force (preload, offset)", "a uniform offset over the whole map")
    AUTO: ClassVar[int] = 1
    f0: float = 0.0

    def force(self, x: ArrayLike, v: ArrayLike) -> Array:
        return np.full(np.broadcast(_arr(x), _arr(v)).shape, self.f0)

    def dfdx(self, x: ArrayLike, v: ArrayLike) -> Array:
        return np.zeros(np.broadcast(_arr(x), _arr(v)).shape)

    def dfdv(self, x: ArrayLike, v: ArrayLike) -> Array:
        return np.zeros(np.broadcast(_arr(x), _arr(v)).shape)

    def basis(self, x: ArrayLike, v: ArrayLike) -> Array:
        return np.ones(np.broadcast(_arr(x), _arr(v)).shape)[..., None]

    def split(self) -> tuple[Term | None, Term | None]:
        return self, None

    def potential(self, d: ArrayLike) -> Array:
        return self.f0 * _arr(d)

    def step_bounds(self, d0: float, w0: float, d_ref: float, w_ref: float) -> tuple[float, float]:
        return 0.0, 0.0

    def secant(self, amplitude: float, omega: float) -> tuple[float, float]:
        return 0.0, 0.0   # a constant has no first harmonic

    def evidence(self, x: Array, v: Array) -> str:
        return f"uniform offset of {self.f0:.3g} N"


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
    C_CODE: ClassVar[int] = 7
    C_CASE: ClassVar[str] = """
        *cons = p[0] * (d * d);
        *diss = 0.0;"""
    EFFECT: ClassVar[EffectInfo | None] = EffectInfo(
        "asymmetric (quadratic) spring", "a parabola in x, flat in v: one side stiffer than the other")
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

    def split(self) -> tuple[Term | None, Term | None]:
        return self, None

    def potential(self, d: ArrayLike) -> Array:
        d = _arr(d)
        return self.k2 * (d * d * d) / 3.0

    def secant(self, amplitude: float, omega: float) -> tuple[float, float]:
        return 0.0, 0.0   # k2 A^2 cos^2 has no first harmonic

    def evidence(self, x: Array, v: Array) -> str:
        xm = float(np.max(np.abs(x)))
        return f"asymmetric spring: {self.k2 * xm ** 2:.3g} N at |x| = {xm:.3g} m, even in x"


