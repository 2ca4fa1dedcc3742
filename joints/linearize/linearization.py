"""Linearize a joint law about a reference state: tangent slopes and describing-function secants.

The paper's Eq. 4 expands the joint force about a reference state ``(x0, v0)``::

    f(x, v) ~ f(x0, v0) + k (x - x0) + c (v - v0),   k = df/dx,  c = df/dv    (tangent)

valid for small motion.  For a finite amplitude the paper's "complex secant modulus" is the
first-harmonic (describing-function) balance over the harmonic orbit
``x = x0 + A cos(theta)``, ``v = -A w sin(theta)``, ``theta = w t``, ``w = 2 pi frequency``::

    k_eq = 1/(pi A)   * integral_0^2pi f cos(theta) dtheta                          (secant)
    c_eq = -1/(pi A w) * integral_0^2pi f sin(theta) dtheta
    E    = closed integral f dx = pi c_eq w A^2       [J]  energy dissipated per cycle
    eta  = E / (2 pi U),  U = k_eq A^2 / 2   ->  eta = c_eq w / k_eq   loss factor

Laws are :class:`~joints.laws.surface.Surface` (analytic slopes of every term),
:class:`~joints.laws.table.Table` (slopes of a local least-squares fit over the neighbouring cells) or
anything with ``force``, ``dfdx`` and ``dfdv``.

Quadrature of the secant
------------------------
The integrands are smooth between the orbit's break points (where it crosses a kink or a
step of the law: ``v = 0`` and ``|v| = v_slip`` of Coulomb terms, ``|x| = gap`` of deadbands,
the cell centres and range edges of a table).  The cycle is split there and each piece is
integrated by Gauss-Legendre (20 nodes) with a 10-node estimate of the error; pieces whose
error is too large are bisected until the total estimated error is below ``1e-11`` of
``integral |f - f(x0, 0)| dtheta`` (laws with kinks the code does not know of still converge,
only slower).  This reaches the closed forms to ~1e-12 relative.

Examples
--------
>>> from joints.laws.surface import Surface
>>> from joints.laws.terms import Linear, Cubic, Coulomb
>>> s = Surface((Linear(k=8000.0, c=5.0), Cubic(k3=1.0e8)))
>>> t = tangent(s, 0.01, 0.0)
>>> round(t.k, 6), round(t.c, 6)
(38000.0, 5.0)
>>> q = secant(s, 0.0, 0.01, 10.0)
>>> round(q.k, 6)      # k + (3/4) k3 A^2
15500.0
>>> f = Surface((Coulomb(fc=5.0),))
>>> tangent(f, 0.0, 0.0).differentiable
False
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from joints.errors import InputError, NumericalError, OutOfRangeError
from joints.io.jointfile import JointLaw
from joints.laws.surface import Surface
from joints.laws.table import Table, locate

Array = NDArray[np.float64]
Law = Surface | Table | JointLaw

#: relative tolerance of the secant quadrature (of integral |f - f(x0, 0)| over the cycle)
QUAD_RTOL = 1e-11
_MAX_ROUNDS = 80
_MAX_PIECES = 20000
_XI_HI, _W_HI = np.polynomial.legendre.leggauss(20)
_XI_LO, _W_LO = np.polynomial.legendre.leggauss(10)
_TWO_PI = 2.0 * math.pi


def _none_if_nan(v: float | None) -> float | None:
    if v is None or not math.isfinite(v):
        return None
    return float(v)


@dataclass(frozen=True)
class Linearization:
    """Equivalent linear stiffness and damping of a joint about a reference state.

    Parameters
    ----------
    k : float  [N/m]     tangent df/dx, or secant k_eq (NaN only where ``differentiable`` is False)
    c : float  [N s/m]   tangent df/dv, or secant c_eq (NaN only where ``differentiable`` is False)
    kind : str   "tangent" or "secant"
    x0 : float  [m]      reference displacement
    v0 : float  [m/s]    reference velocity (0 for a secant)
    f0 : float  [N]      force at (x0, v0) (tangent) or mean force over the cycle (secant)
    k_std, c_std : float  [N/m], [N s/m]   one standard uncertainty (from the term parameters'
        ``std`` or the table's cell statistics; 0 when the law states none; NaN when the
        law's statistics are unknown, as the message says)
    differentiable : bool   tangent only: False at a kink or step of the law, where the
        affected slope is NaN and ``k_sides`` / ``c_sides`` give the one-sided slopes
    k_sides, c_sides : (float, float)   one-sided slopes (below, above) in x and in v
    amplitude : float or None  [m]     secant amplitude A
    frequency : float or None  [Hz]    secant frequency
    energy_per_cycle : float or None  [J]   secant: energy dissipated per cycle
    loss_factor : float or None   secant: ``c_eq w / k_eq`` (NaN when k_eq <= 0, see message)
    in_range : bool   the state (tangent) or the whole orbit (secant) is inside the law's
        valid range
    message : str   what is not as it should be ("" when all is well)
    """

    k: float
    c: float
    kind: str
    x0: float
    v0: float = 0.0
    f0: float = 0.0
    k_std: float = 0.0
    c_std: float = 0.0
    differentiable: bool = True
    k_sides: tuple[float, float] = (math.nan, math.nan)
    c_sides: tuple[float, float] = (math.nan, math.nan)
    amplitude: float | None = None
    frequency: float | None = None
    energy_per_cycle: float | None = None
    loss_factor: float | None = None
    in_range: bool = True
    message: str = ""

    @property
    def ok(self) -> bool:
        """True when every number is meaningful and the state lies in the valid range."""
        return self.differentiable and self.in_range and not self.message

    @property
    def energy_std(self) -> float | None:
        """Uncertainty of the energy per cycle, ``pi w A^2 c_std`` [J] (secant only)."""
        if self.amplitude is None or self.frequency is None:
            return None
        return math.pi * _TWO_PI * self.frequency * self.amplitude**2 * self.c_std

    def replace(self, **changes: Any) -> Linearization:
        """A copy with fields changed (``dataclasses.replace``)."""
        return dataclasses.replace(self, **changes)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready form (SI units; NaN written as null)."""
        d: dict[str, Any] = {
            "k": _none_if_nan(self.k), "c": _none_if_nan(self.c),
            "k_std": _none_if_nan(self.k_std), "c_std": _none_if_nan(self.c_std),
            "x0": self.x0, "v0": self.v0, "f0": _none_if_nan(self.f0),
        }
        if self.kind == "tangent":
            d["differentiable"] = self.differentiable
            if not self.differentiable:
                d["k_sides"] = [_none_if_nan(s) for s in self.k_sides]
                d["c_sides"] = [_none_if_nan(s) for s in self.c_sides]
        else:
            d.update(amplitude=self.amplitude, frequency=self.frequency,
                     energy_per_cycle=_none_if_nan(self.energy_per_cycle),
                     energy_std=_none_if_nan(self.energy_std),
                     loss_factor=_none_if_nan(self.loss_factor))
        d["in_range"] = self.in_range
        d["message"] = self.message
        return d


@dataclass(frozen=True, eq=False)
class Sweep:
    """Secant linearization over amplitudes: k_eq(A), c_eq(A) at one frequency.

    Parameters
    ----------
    x0 : float  [m]
    frequency : float  [Hz]
    amplitude : ndarray (n,)  [m]
    k, c : ndarray (n,)  [N/m], [N s/m]
    k_std, c_std : ndarray (n,)
    energy_per_cycle : ndarray (n,)  [J]
    loss_factor : ndarray (n,)
    in_range : ndarray (n,) bool
    points : tuple of Linearization   the secants themselves
    """

    x0: float
    frequency: float
    amplitude: Array
    k: Array
    c: Array
    k_std: Array
    c_std: Array
    energy_per_cycle: Array
    loss_factor: Array
    in_range: NDArray[np.bool_]
    points: tuple[Linearization, ...] = field(default=(), repr=False)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready form (NaN written as null)."""
        def col(a: Array) -> list[float | None]:
            return [_none_if_nan(float(v)) for v in a]
        return {"x0": self.x0, "frequency": self.frequency, "amplitude": col(self.amplitude),
                "k": col(self.k), "c": col(self.c), "k_std": col(self.k_std), "c_std": col(self.c_std),
                "energy_per_cycle": col(self.energy_per_cycle), "loss_factor": col(self.loss_factor),
                "in_range": [bool(b) for b in self.in_range]}


# -- argument checks ------------------------------------------------------------------------
def _finite(name: str, value: Any) -> float:
    try:
        out = float(value)
    except (TypeError, ValueError):
        raise InputError(f"{name} must be a number, got {value!r}") from None
    if not math.isfinite(out):
        raise InputError(f"{name} must be finite, got {value!r}")
    return out


def _positive(name: str, value: Any, unit: str) -> float:
    out = _finite(name, value)
    if out <= 0.0:
        raise InputError(f"{name} must be > 0 {unit}, got {value!r}")
    return out


def _check_law(law: Any) -> None:
    if not all(callable(getattr(law, m, None)) for m in ("force", "dfdx", "dfdv")):
        raise InputError(f"law must be a Surface, a Table or have force/dfdx/dfdv, got {type(law).__name__}")


def valid_range(law: Law) -> tuple[tuple[float, float], tuple[float, float]] | None:
    """((xmin, xmax), (vmin, vmax)) the law is valid over [m, m/s], or None when not stated."""
    if isinstance(law, Table):
        return law.valid_range
    if isinstance(law, Surface):
        return law.valid
    vr = getattr(law, "valid_range", None)
    return vr if isinstance(vr, tuple) else None


# -- tangent --------------------------------------------------------------------------------
def tangent(law: Law, x0: float, v0: float = 0.0) -> Linearization:
    """Tangent linearization: the partial derivatives of the law at (x0, v0) (paper Eq. 4).

    ``k = df/dx (x0, v0)``, ``c = df/dv (x0, v0)``.  Surfaces: analytic slopes of each term;
    at a kink or step (a Coulomb step at ``v = 0`` without microslip, a deadband edge
    ``|x| = gap``) the affected slope is NaN, ``differentiable`` is False, the one-sided slopes
    are in ``k_sides`` / ``c_sides`` and the message names the term.  Tables: slopes of a local
    weighted least-squares fit over the neighbouring cells (see :func:`_table_tangent`).

    Parameters
    ----------
    law : Surface, Table or JointLaw
    x0 : float  [m]
    v0 : float  [m/s]

    Returns
    -------
    Linearization
        ``kind == "tangent"``; uncertainties propagated from the term parameters' ``std``
        (independent parameters assumed; the joint file stores no covariance) or from the cells.

    Examples
    --------
    >>> from joints.laws.terms import Deadband
    >>> t = tangent(Surface((Deadband(gap=0.001, k=5.0e4),)), 0.001, 0.0)
    >>> t.differentiable, t.k_sides
    (False, (0.0, 50000.0))
    """
    _check_law(law)
    x0 = _finite("x0", x0)
    v0 = _finite("v0", v0)
    if isinstance(law, Table):
        return _table_tangent(law, x0, v0)
    lin = _analytic_tangent(law, x0, v0)
    if isinstance(law, Surface):
        k_std, c_std = _surface_tangent_std(law, x0, v0)
        lin = lin.replace(k_std=k_std, c_std=c_std)
    rng = valid_range(law)
    if rng is not None and not (rng[0][0] <= x0 <= rng[0][1] and rng[1][0] <= v0 <= rng[1][1]):
        lin = lin.replace(in_range=False, message=_join(
            lin.message, f"state x0={x0:g} m, v0={v0:g} m/s is outside the valid range "
                         f"x in [{rng[0][0]:g}, {rng[0][1]:g}] m, v in [{rng[1][0]:g}, {rng[1][1]:g}] m/s"))
    return lin


def _join(*parts: str) -> str:
    return "; ".join(p for p in parts if p)


def _slope(law: Any, name: str, x0: float, v0: float) -> float:
    """``law.<name>(x0, v0)``, with a surface's huge parameters kept from giving inf * 0.

    A term's slopes are linear in its ``LINEAR`` parameters: where one overflows (``3 k3`` for
    ``k3 = 1e308``) at a state where the slope is finite (0 at x = 0), the term is evaluated
    with those parameters scaled down by a power of two and the slope scaled back, exactly.
    """
    if not isinstance(law, Surface):
        return float(getattr(law, name)(x0, v0))
    total = 0.0
    for t in law.terms:
        with np.errstate(over="ignore", invalid="ignore"):
            val = float(getattr(t, name)(x0, v0))
        if not math.isfinite(val) and t.LINEAR:
            scale = 2.0**-64
            small = t.replace(**{p: getattr(t, p) * scale for p in t.LINEAR})
            val = float(getattr(small, name)(x0, v0)) / scale
        total += val
    return total


def _analytic_tangent(law: Any, x0: float, v0: float) -> Linearization:
    k = _slope(law, "dfdx", x0, v0)
    c = _slope(law, "dfdv", x0, v0)
    f0 = float(law.force(x0, v0))
    kinks = getattr(law, "kinks", None)
    if kinks is None or not bool(kinks(x0, v0)):
        return Linearization(k, c, "tangent", x0, v0, f0, k_sides=(k, k), c_sides=(c, c))
    # At a kink, look at both sides one floating-point step away: a slope that differs
    # between the sides (a corner) or a force that jumps (a step) has no tangent.
    names = ([t.type for t in law.terms if bool(t.kinks(x0, v0))] if isinstance(law, Surface)
             else [type(law).__name__])
    notes = []
    k_out, k_sides, note = _one_sided(law, x0, v0, axis=0)
    if note:
        notes.append(note)
    c_out, c_sides, note = _one_sided(law, x0, v0, axis=1)
    if note:
        notes.append(note)
    k = k if k_out else math.nan
    c = c if c_out else math.nan
    ok = k_out and c_out
    msg = "" if ok else f"not differentiable at x0={x0:g} m, v0={v0:g} m/s ({', '.join(names)}): " + \
        "; ".join(notes)
    return Linearization(k, c, "tangent", x0, v0, f0, differentiable=ok,
                         k_sides=k_sides, c_sides=c_sides, message=msg)


def _one_sided(law: Any, x0: float, v0: float, axis: int) -> tuple[bool, tuple[float, float], str]:
    """(slope is defined, (slope below, slope above), note) along x (axis 0) or v (axis 1)."""
    q = x0 if axis == 0 else v0
    lo, hi = np.nextafter(q, -np.inf), np.nextafter(q, np.inf)
    pts = ((lo, v0), (hi, v0)) if axis == 0 else ((x0, lo), (x0, hi))
    slope = law.dfdx if axis == 0 else law.dfdv
    s_lo, s_hi = (float(slope(*p)) for p in pts)
    f_lo, f_hi = (float(law.force(*p)) for p in pts)
    sym, unit = ("x", "N/m") if axis == 0 else ("v", "N s/m")
    # rounding of the force one ulp apart is ~eps * |f|; anything much larger is a step
    allowed = 64.0 * np.finfo(float).eps * max(abs(f_lo), abs(f_hi), 1.0) + \
        (abs(s_lo) + abs(s_hi)) * float(hi - lo) * 4.0
    jump = f_hi - f_lo
    if abs(jump) > allowed:
        return False, (s_lo, s_hi), (f"the force steps by {jump:.6g} N across {sym} = {q:g}: df/d{sym} is "
                                     f"unbounded there (use a secant at a finite amplitude)")
    if not math.isclose(s_lo, s_hi, rel_tol=1e-9, abs_tol=1e-12 * max(abs(s_lo), abs(s_hi), 1e-300)):
        return False, (s_lo, s_hi), (f"df/d{sym} changes from {s_lo:.6g} to {s_hi:.6g} {unit} across "
                                     f"{sym} = {q:g} (a corner)")
    return True, (s_lo, s_hi), ""


def _param_steps(t: Any) -> list[tuple[str, float, float, float]]:
    """(name, value, std, step) for the parameters of term ``t`` that carry an uncertainty."""
    out = []
    for p, s in t.std.items():
        if s <= 0.0:
            continue
        val = getattr(t, p)
        h = max(1e-3 * s, 1e-8 * abs(val), 1e-12 * s + 1e-300)
        out.append((p, val, s, h))
    return out


def _perturbed(law: Surface, i: int, p: str, val: float, h: float) -> tuple[Surface, Surface, float]:
    """Surfaces with term i's parameter p at val+h and val-h (forward when it must stay >= 0)."""
    t = law.terms[i]
    lo = val - h
    if p in t.NONNEGATIVE and lo < 0.0:
        lo = val
    terms_hi = list(law.terms)
    terms_lo = list(law.terms)
    terms_hi[i] = t.replace(**{p: val + h})
    terms_lo[i] = t.replace(**{p: lo})
    return (dataclasses.replace(law, terms=tuple(terms_hi)),
            dataclasses.replace(law, terms=tuple(terms_lo)), val + h - lo)


def _surface_tangent_std(law: Surface, x0: float, v0: float) -> tuple[float, float]:
    var_k = var_c = 0.0
    for i, t in enumerate(law.terms):
        for p, val, s, h in _param_steps(t):
            hi, lo, dp = _perturbed(law, i, p, val, h)
            dk = (float(hi.dfdx(x0, v0)) - float(lo.dfdx(x0, v0))) / dp
            dc = (float(hi.dfdv(x0, v0)) - float(lo.dfdv(x0, v0))) / dp
            var_k += (dk * s) ** 2
            var_c += (dc * s) ** 2
    return math.sqrt(var_k), math.sqrt(var_c)


# -- table tangent --------------------------------------------------------------------------
def _stencil(c: Array, q: float, width: int = 3) -> NDArray[np.intp]:
    """Indices of the (up to) ``width`` cell centres nearest ``q``, shifted inward at the edges."""
    n = c.size
    if n <= width:
        return np.arange(n)
    i = int(np.clip(np.argmin(np.abs(c - q)) - width // 2, 0, n - width))
    return np.arange(i, i + width)


def _local_design(t: Table, xe: float, ve: float, width: int) -> tuple[Any, ...]:
    """Cells of a width x width stencil about (xe, ve) and the quadratic design over them."""
    ii, jj = _stencil(t.x, xe, width), _stencil(t.v, ve, width)
    hx = float(np.mean(np.diff(t.x[ii]))) if ii.size > 1 else float(t.x[1] - t.x[0])
    hv = float(np.mean(np.diff(t.v[jj]))) if jj.size > 1 else float(t.v[1] - t.v[0])
    I, J = np.meshgrid(ii, jj, indexing="ij")
    use = t.valid[I, J] & (t.count[I, J] > 0)
    X = (t.x[I][use] - xe) / hx
    V = (t.v[J][use] - ve) / hv
    cols = [np.ones(X.size), X, V]
    if np.unique(X).size >= 3:
        cols.append(X**2)
    if np.unique(V).size >= 3:
        cols.append(V**2)
    cols.append(X * V)
    A = np.column_stack(cols)
    full = X.size >= A.shape[1] and np.linalg.matrix_rank(A) == A.shape[1] and A.shape[1] == 6
    return I, J, use, hx, hv, A, full


def _table_tangent(t: Table, x0: float, v0: float) -> Linearization:
    """Slopes of a local weighted least-squares fit over the 3 x 3 neighbouring cells.

    The cell means ``F_ij`` (valid cells only, weights = counts ``n_ij``) around the state are
    fitted by ``F = b0 + bx X + bv V + bxx X^2 + bvv V^2 + bxv X V`` with ``X = (x - x0)/hx``,
    ``V = (v - v0)/hv``; the tangent plane at (x0, v0) is ``b0 + bx X + bv V`` and
    ``k = bx/hx``, ``c = bv/hv``.  A plane alone would give the slope at the stencil centre,
    off by ``f_xx (x0 - x_centre)`` (up to half a cell of curvature); with the quadratic terms
    the error is ``<= max|f_xxx| hx^2 / 6`` (``<= k3 hx^2`` for a cubic spring; twice that in
    the edge cells where the stencil is one-sided), and ``max|f_vvv| hv^2 / 6`` in ``c``.

    Uncertainty: the sandwich covariance of the weighted fit with cell variances
    ``std_ij^2 / n_ij``; when the table has no cell std, the per-sample variance is estimated
    from the fit residuals (``sum n r^2 / (N - p)``).
    """
    (xa, xb), (va, vb) = t.x_range, t.v_range
    outside_x, outside_v = not (xa <= x0 <= xb), not (va <= v0 <= vb)
    if t.extrapolation == "error" and (outside_x or outside_v):
        raise OutOfRangeError(f"table: state x0={x0!r} m, v0={v0!r} m/s is outside the measured range "
                              f"x in [{xa:g}, {xb:g}] m, v in [{va:g}, {vb:g}] m/s")
    xe, ve = min(max(x0, xa), xb), min(max(v0, va), vb)
    notes: list[str] = []
    # masked cells in the 3 x 3 block: widen it until the valid cells can tell the curvature
    for width in (3, 5, 7):
        I, J, use, hx, hv, A, full = _local_design(t, xe, ve, width)
        if full:
            break
    if width > 3:
        notes.append(f"unmeasured cells near the state: fitted over a {width} x {width} block")
    y = t.force_grid[I, J][use]
    w = t.count[I, J][use]
    var_cell = t.std[I, J][use] ** 2 / w
    n = y.size
    if n < A.shape[1] or np.linalg.matrix_rank(A) < A.shape[1]:
        A = A[:, :3]  # too few valid cells for curvature: a plane is what they can tell
        notes.append(f"only {n} valid cells near the state: plane fit without curvature")
    p = A.shape[1]
    if n < 3 or np.linalg.matrix_rank(A) < 3:
        raise NumericalError(f"table: too few valid cells ({n}) around x0={x0:g} m, v0={v0:g} m/s "
                             f"for a tangent plane")
    AtW = A.T * w
    N = AtW @ A
    beta = np.linalg.solve(N, AtW @ y)
    r = y - A @ beta
    if np.all(np.isfinite(var_cell)):
        var = var_cell
        dof = n - p
        if dof > 0 and np.all(var > 0):
            from scipy.stats import chi2
            stat = float(np.sum(r**2 / var))
            if stat > chi2.ppf(0.999, dof):
                notes.append(f"cells near the state are not locally smooth (chi2={stat:.3g} on {dof} dof): "
                             f"a step or edge may lie within the stencil")
    elif n > p:
        var = np.full(n, float(np.sum(w * r**2)) / (n - p)) / w
        notes.append("cell std unknown: uncertainty from the fit residuals")
    else:
        var = np.full(n, math.nan)
        notes.append("cell std unknown and no residual degrees of freedom: uncertainty unknown")
    Ninv = np.linalg.inv(N)
    cov = Ninv @ ((AtW * var) @ AtW.T) @ Ninv
    k, c = float(beta[1] / hx), float(beta[2] / hv)
    k_std, c_std = math.sqrt(max(cov[1, 1], 0.0)) / hx, math.sqrt(max(cov[2, 2], 0.0)) / hv
    if np.isnan(cov[1, 1]):
        k_std = c_std = math.nan
    f0 = float(t.force(x0, v0))
    in_range = not (outside_x or outside_v)
    if not in_range:
        if t.extrapolation == "clamp":
            # the law is flat beyond the measured range: that is what a simulation would feel
            if outside_x:
                k, k_std = 0.0, 0.0
            if outside_v:
                c, c_std = 0.0, 0.0
            notes.append("state outside the measured range: the table is clamped there (slope 0 across)")
        else:
            notes.append("state outside the measured range: slopes of the nearest cells, extrapolated")
    return Linearization(k, c, "tangent", x0, v0, f0, k_std, c_std, True, (k, k), (c, c),
                         in_range=in_range, message=_join(*notes))


# -- secant ---------------------------------------------------------------------------------
def _breaks(law: Any) -> tuple[list[float], list[float]]:
    """Displacements and velocities [m], [m/s] at which the law has a kink or a step."""
    xb: list[float] = []
    vb: list[float] = [0.0]
    if isinstance(law, Table):
        xb += [*law.x.tolist(), *law.x_range]
        vb += [*law.v.tolist(), *law.v_range]
    elif isinstance(law, Surface):
        for t in law.terms:
            tx, tv = t.breaks()
            xb += tx
            vb += tv
    return xb, vb


def _orbit_breaks(law: Any, x0: float, A: float, V: float) -> Array:
    """Phase angles in [0, 2 pi] where x0 + A cos(theta), -V sin(theta) cross a break point."""
    th = [0.0, 0.5 * math.pi, math.pi, 1.5 * math.pi, _TWO_PI]
    xb, vb = _breaks(law)
    for b in xb:
        cth = (b - x0) / A
        if -1.0 < cth < 1.0:
            a = math.acos(cth)
            th += [a, _TWO_PI - a]
    for b in vb:
        sth = -b / V
        if -1.0 < sth < 1.0:
            a = math.asin(sth)
            th += [a % _TWO_PI, math.pi - a]
    return np.unique(np.array(th))


@dataclass(frozen=True, eq=False)
class _Cycle:
    """Quadrature nodes over one cycle and the law's force at them."""

    theta: Array
    weight: Array
    f: Array          # force minus f_ref [N]
    f_ref: float
    converged: bool
    error: float      # estimated absolute error of the cos / sin integrals [N rad]


def _cycle(force: Callable[[Array, Array], Array], x0: float, A: float, V: float,
           edges: Array, f_ref: float) -> _Cycle:
    """Adaptive piecewise Gauss-Legendre over the cycle (see module docstring)."""
    a, b = edges[:-1], edges[1:]
    keep_t: list[Array] = []
    keep_w: list[Array] = []
    keep_f: list[Array] = []
    err_kept = 0.0
    scale = None
    converged = False
    for rnd in range(_MAX_ROUNDS):
        mid, half = 0.5 * (a + b), 0.5 * (b - a)
        xi = np.concatenate([_XI_HI, _XI_LO])
        th = mid[:, None] + half[:, None] * xi
        f = np.asarray(force(x0 + A * np.cos(th), -V * np.sin(th)), float) - f_ref
        if not np.all(np.isfinite(f)):
            raise NumericalError("secant: the law's force is not finite on the orbit")
        fh, fl = f[:, :20], f[:, 20:]
        th_h, th_l = th[:, :20], th[:, 20:]
        wh, wl = _W_HI * half[:, None], _W_LO * half[:, None]
        ic_h = np.sum(wh * fh * np.cos(th_h), 1)
        is_h = np.sum(wh * fh * np.sin(th_h), 1)
        ic_l = np.sum(wl * fl * np.cos(th_l), 1)
        is_l = np.sum(wl * fl * np.sin(th_l), 1)
        err = np.maximum(np.abs(ic_h - ic_l), np.abs(is_h - is_l))
        if scale is None:
            scale = float(np.sum(wh * np.abs(fh)))
        tol = QUAD_RTOL * scale + 1e-300
        good = err <= tol * (b - a) / _TWO_PI
        total = err_kept + float(np.sum(err))
        if total <= tol or len(a) > _MAX_PIECES or rnd == _MAX_ROUNDS - 1:
            good[:] = True
            converged = total <= tol
        keep_t.append(th_h[good].ravel())
        keep_w.append(wh[good].ravel())
        keep_f.append(fh[good].ravel())
        err_kept += float(np.sum(err[good]))
        if good.all():
            break
        a, b = a[~good], b[~good]
        m = 0.5 * (a + b)
        a, b = np.concatenate([a, m]), np.concatenate([m, b])
    return _Cycle(np.concatenate(keep_t), np.concatenate(keep_w), np.concatenate(keep_f), f_ref,
                  converged, err_kept)


def _harmonic_law(law: Any, x0: float, A: float, w: float) -> tuple[float, float, float, _Cycle]:
    """(k_eq, c_eq, mean force, cycle) of the first harmonic over the orbit."""
    V = A * w
    f_ref = float(law.force(x0, 0.0))
    cyc = _cycle(law.force, x0, A, V, _orbit_breaks(law, x0, A, V), f_ref)
    ic = float(np.sum(cyc.weight * cyc.f * np.cos(cyc.theta)))
    is_ = float(np.sum(cyc.weight * cyc.f * np.sin(cyc.theta)))
    mean = f_ref + float(np.sum(cyc.weight * cyc.f)) / _TWO_PI
    return ic / (math.pi * A), -is_ / (math.pi * A * w), mean, cyc


def secant(law: Law, x0: float, amplitude: float, frequency: float) -> Linearization:
    """Secant (describing-function) linearization for harmonic motion about x0.

    For ``x = x0 + A cos(theta)``, ``v = -A w sin(theta)``, ``w = 2 pi frequency``, the first
    harmonic of the force gives (see the module docstring for the quadrature)::

        k_eq = (1/(pi A)) int f cos(theta),   c_eq = -(1/(pi A w)) int f sin(theta)
        E = pi c_eq w A^2  [J],   eta = c_eq w / k_eq

    Closed forms it reproduces: cubic ``k3 x^3``: ``k_eq = 3 k3 x0^2 + (3/4) k3 A^2``;
    Coulomb ``fc sign(v)``: ``c_eq = 4 fc / (pi A w)``; deadband at x0 = 0, A > gap:
    ``k_eq = k (1 - (2/pi)(asin(g/A) + (g/A) sqrt(1 - (g/A)^2)))``; quadratic damping
    ``c2 v|v|``: ``c_eq = 8 c2 A w / (3 pi)``.

    Parameters
    ----------
    law : Surface, Table or JointLaw
    x0 : float  [m]   centre of the orbit (the reference state; v0 = 0)
    amplitude : float  [m]   A > 0
    frequency : float  [Hz]  > 0

    Returns
    -------
    Linearization
        ``kind == "secant"``, with ``energy_per_cycle``, ``loss_factor`` and ``f0`` the mean
        force over the cycle.  ``in_range`` is False (and the message says so) when the orbit
        leaves the law's valid range (``|x - x0| <= A``, ``|v| <= A w``).

    Raises
    ------
    InputError
        Amplitude or frequency not finite and > 0.
    OutOfRangeError
        A table with extrapolation "error" and an orbit outside its measured range.

    Examples
    --------
    >>> from joints.laws.terms import Coulomb
    >>> q = secant(Surface((Coulomb(fc=5.0),)), 0.0, 0.002, 20.0)
    >>> round(q.c * math.pi * 0.002 * 2 * math.pi * 20.0 / (4 * 5.0), 9)   # c_eq / (4 fc/(pi A w))
    1.0
    """
    _check_law(law)
    x0 = _finite("x0", x0)
    A = _positive("amplitude", amplitude, "m")
    freq = _positive("frequency", frequency, "Hz")
    w = _TWO_PI * freq
    if isinstance(law, Surface) and any(t.N_STATES for t in law.terms):
        return _memory_secant(law, x0, A, freq)
    k, c, mean, cyc = _harmonic_law(law, x0, A, w)
    notes = []
    if not cyc.converged:
        notes.append(f"secant quadrature did not reach its tolerance "
                     f"(error ~{cyc.error / (math.pi * A):.3g} N/m)")
    k_std = c_std = 0.0
    if isinstance(law, Surface):
        k_std, c_std = _surface_secant_std(law, x0, A, w, cyc)
    elif isinstance(law, Table):
        k_std, c_std, note = _table_secant_std(law, x0, A, w, cyc)
        if note:
            notes.append(note)
    energy = math.pi * c * w * A**2
    if k > 0.0:
        eta = c * w / k
    else:
        eta = math.nan
        notes.append(f"loss factor undefined: k_eq = {k:.6g} N/m <= 0 stores no elastic energy")
    rng = valid_range(law)
    in_range = True
    if rng is not None:
        (xa, xb), (va, vb) = rng
        in_range = xa <= x0 - A and x0 + A <= xb and va <= -A * w and A * w <= vb
        if not in_range:
            notes.append(f"orbit x in [{x0 - A:g}, {x0 + A:g}] m, |v| <= {A * w:g} m/s leaves the "
                         f"valid range x in [{xa:g}, {xb:g}] m, v in [{va:g}, {vb:g}] m/s")
    return Linearization(k, c, "secant", x0, 0.0, mean, k_std, c_std, True, (k, k), (c, c),
                         A, freq, energy, eta, in_range, _join(*notes))


def _memory_secant(law: Surface, x0: float, A: float, freq: float) -> Linearization:
    """Describing function of a surface holding laws with memory (``joints.laws.memory``).

    About ``x0 = 0`` every memory term with a closed form (``Term.secant``: Maxwell, Jenkins,
    the discretised Iwan) uses it and the memoryless terms their quadrature; otherwise the
    internal states are integrated cycle after cycle until periodic
    (:func:`joints.laws.memory.describing_function`), from the state reached by loading
    ``x0`` slowly from rest.  Standard uncertainties are not propagated (0).
    """
    from joints.laws.memory import describing_function

    w = _TWO_PI * freq
    mem = [t for t in law.terms if t.N_STATES]
    closed = [t.secant(A, w) for t in mem] if x0 == 0.0 else [None]
    pairs = [cf for cf in closed if cf is not None]
    notes = []
    if len(pairs) == len(closed):
        rest = Surface(tuple(t for t in law.terms if not t.N_STATES))
        k = sum((cf[0] for cf in pairs), 0.0)
        c = sum((cf[1] for cf in pairs), 0.0)
        mean = 0.0
        if rest.terms:
            kr, cr, mean, _ = _harmonic_law(rest, x0, A, w)
            k, c = k + kr, c + cr
        notes.append("closed-form describing function of the memory law(s)")
    else:
        df = describing_function(law.terms, x0, A, w)
        k, c = df["k_eq"], df["c_eq"]
        mean = math.nan
        notes.append(f"memory law(s): states integrated over {df['cycles']} cycles to the "
                     "periodic state")
    energy = math.pi * c * w * A**2
    eta = c * w / k if k > 0.0 else math.nan
    return Linearization(k, c, "secant", x0, 0.0, mean, 0.0, 0.0, True, (k, k), (c, c), A, freq,
                         energy, eta, True, _join(*notes))


def _surface_secant_std(law: Surface, x0: float, A: float, w: float, cyc: _Cycle) -> tuple[float, float]:
    """Uncertainty of (k_eq, c_eq) from the terms' parameter std (independent parameters).

    Parameters entering linearly have exact sensitivities: the harmonics of their basis
    column on the same nodes.  The others (a gap, a slip velocity) move the break points, so
    their sensitivity is a central difference of whole secants.
    """
    var_k = var_c = 0.0
    x = x0 + A * np.cos(cyc.theta)
    v = -A * w * np.sin(cyc.theta)
    for i, t in enumerate(law.terms):
        steps = _param_steps(t)
        if not steps:
            continue
        lin = [p for p, *_ in steps if p in t.LINEAR]
        if lin:
            B = np.asarray(t.basis(x, v), float)
            for p, _, s, _ in steps:
                if p in t.LINEAR:
                    col = B[:, t.LINEAR.index(p)]
                    dk = float(np.sum(cyc.weight * col * np.cos(cyc.theta))) / (math.pi * A)
                    dc = -float(np.sum(cyc.weight * col * np.sin(cyc.theta))) / (math.pi * A * w)
                    var_k += (dk * s) ** 2
                    var_c += (dc * s) ** 2
        for p, val, s, h in steps:
            if p in t.LINEAR:
                continue
            hi, lo, dp = _perturbed(law, i, p, val, h)
            k_hi, c_hi, _, _ = _harmonic_law(hi, x0, A, w)
            k_lo, c_lo, _, _ = _harmonic_law(lo, x0, A, w)
            var_k += ((k_hi - k_lo) / dp * s) ** 2
            var_c += ((c_hi - c_lo) / dp * s) ** 2
    return math.sqrt(var_k), math.sqrt(var_c)


def bilinear_weights(t: Table, x: ArrayLike,
                     v: ArrayLike) -> tuple[NDArray[np.intp], NDArray[np.intp], Array]:
    """Cells and weights of the table's interpolation: ``force = sum_c W[..., c] F[I[..., c], J[..., c]]``.

    Follows :meth:`joints.laws.table.Table.force` exactly (clamping under "clamp", linear
    continuation otherwise).  Returns ``I, J, W`` each of shape ``(n, 4)``.
    """
    x, v = np.broadcast_arrays(np.asarray(x, float).ravel(), np.asarray(v, float).ravel())
    if t.extrapolation == "clamp":
        x = np.clip(x, *t.x_range)
        v = np.clip(v, *t.v_range)
    i, tx = locate(t.x, x)
    j, tv = locate(t.v, v)
    I = np.stack([i, i + 1, i, i + 1], axis=1)
    J = np.stack([j, j, j + 1, j + 1], axis=1)
    W = np.stack([(1 - tx) * (1 - tv), tx * (1 - tv), (1 - tx) * tv, tx * tv], axis=1)
    return I, J, W


def _table_secant_std(t: Table, x0: float, A: float, w: float, cyc: _Cycle) -> tuple[float, float, str]:
    """Uncertainty of (k_eq, c_eq): both are linear in the cell forces, so
    ``var k_eq = sum_ij (dk/dF_ij)^2 std_ij^2 / n_ij`` over the measured cells the orbit uses."""
    x = x0 + A * np.cos(cyc.theta)
    v = -A * w * np.sin(cyc.theta)
    I, J, W = bilinear_weights(t, x, v)
    gk = (cyc.weight * np.cos(cyc.theta) / (math.pi * A))[:, None] * W
    gc = (-cyc.weight * np.sin(cyc.theta) / (math.pi * A * w))[:, None] * W
    dk = np.zeros(t.force_grid.shape)
    dc = np.zeros(t.force_grid.shape)
    np.add.at(dk, (I, J), gk)
    np.add.at(dc, (I, J), gc)
    used = (np.abs(dk) + np.abs(dc)) > 0
    notes = []
    filled = used & ~t.valid
    if filled.any():
        notes.append(f"the orbit uses {int(filled.sum())} unmeasured (filled) cells, not counted in "
                     f"the uncertainty")
    meas = used & t.valid & (t.count > 0)
    var = np.where(meas, t.std**2 / np.where(t.count > 0, t.count, 1.0), 0.0)
    if np.any(meas & ~np.isfinite(t.std)):
        notes.append("table has no cell std: uncertainty unknown")
        return math.nan, math.nan, _join(*notes)
    return (math.sqrt(float(np.sum(dk**2 * var))), math.sqrt(float(np.sum(dc**2 * var))),
            _join(*notes))


def secant_sweep(law: Law, x0: float, amplitudes: Sequence[float] | ArrayLike, frequency: float) -> Sweep:
    """Secant linearizations over amplitudes: the curves k_eq(A), c_eq(A) at one frequency.

    Parameters
    ----------
    law : Surface, Table or JointLaw
    x0 : float  [m]
    amplitudes : array (n,)  [m]   each > 0
    frequency : float  [Hz]

    Examples
    --------
    >>> from joints.laws.terms import Cubic
    >>> sw = secant_sweep(Surface((Cubic(k3=4.0e8),)), 0.0, [0.001, 0.002], 5.0)
    >>> [round(float(k), 6) for k in sw.k]      # (3/4) k3 A^2
    [300.0, 1200.0]
    """
    amps = np.atleast_1d(np.asarray(amplitudes, float))
    if amps.ndim != 1 or amps.size == 0:
        raise InputError(f"amplitudes must be a non-empty 1-D list, got shape {amps.shape}")
    pts = tuple(secant(law, x0, float(a), frequency) for a in amps)

    def arr(name: str) -> Array:
        return np.array([math.nan if getattr(p, name) is None else getattr(p, name) for p in pts], float)
    return Sweep(float(x0), float(frequency), amps, arr("k"), arr("c"), arr("k_std"), arr("c_std"),
                 arr("energy_per_cycle"), arr("loss_factor"),
                 np.array([p.in_range for p in pts], bool), pts)


def parse_sweep(spec: str) -> Array:
    """Amplitudes [m] from ``"A1:A2:N"``: N >= 2 evenly spaced values from A1 to A2 (0 < A1 < A2).

    >>> parse_sweep("0.001:0.003:3").tolist()
    [0.001, 0.002, 0.003]
    """
    parts = str(spec).split(":")
    if len(parts) != 3:
        raise InputError(f"sweep must be A1:A2:N (amplitudes in m, N points), got {spec!r}")
    try:
        a1, a2 = float(parts[0]), float(parts[1])
        n = int(parts[2])
    except ValueError:
        raise InputError(f"sweep must be A1:A2:N with numbers A1, A2 [m] and an integer N, "
                         f"got {spec!r}") from None
    if not (math.isfinite(a1) and math.isfinite(a2) and 0.0 < a1 < a2):
        raise InputError(f"sweep amplitudes must satisfy 0 < A1 < A2 [m], got {spec!r}")
    if n < 2:
        raise InputError(f"sweep needs N >= 2 points, got {spec!r}")
    if n > MAX_SWEEP:
        raise InputError(f"sweep: at most {MAX_SWEEP} amplitudes (each is a describing-function "
                         f"integral), got N = {n}")
    return np.linspace(a1, a2, n)


#: most amplitudes of a secant sweep
MAX_SWEEP = 2000
