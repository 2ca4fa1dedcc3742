"""Fitting a force-state surface of named terms to measured net force, with uncertainties.

The joint force is a sum of terms (:mod:`joints.laws.terms`) whose parameters enter either
linearly (``k``, ``c``, ``k3``, ``fc``, ...: the columns of ``term.basis``) or nonlinearly
(the Coulomb microslip width ``v_slip``, the deadband ``gap``).  :func:`fit_surface` solves

    min  sum_t ( y_t - A(x_t, v_t; theta) beta )^2

by variable projection: for given nonlinear parameters ``theta`` the linear ones ``beta``
follow by linear least squares, and ``theta`` is found by a bounded trust-region
Levenberg-Marquardt search (``scipy.optimize.least_squares``, method "trf") on the
projected residual, started from a scan of the data (where the stiffness rises for a gap,
how wide the friction ramp is for a microslip).  ``y`` is the net force ``F - M a`` when the
test mass is known; when it is not, ``y = F`` and the acceleration ``a`` is one more linear
column, ``F = M a + f(x, v)`` (the mass is returned with its standard error).

The final solve runs over every sample with the normal equations accumulated in chunks, so
10^7 samples fit in memory and in about a second.  Standard errors come from a sandwich
``H^-1 (meat) H^-1`` over all parameters, linear and nonlinear together, at the optimum.  The
bread ``H`` is the full Hessian ``J^T J - sum_t r_t d^2 yhat_t / dp dp^T`` (half that of the
residual sum of squares): where a law meets the measured map only approximately near a
kink (a contact corner rounded by the instruments' filter), the residual is systematic where
the basis bends in a gap or a ramp width, and the Gauss-Newton ``J^T J`` alone understates
the scatter of those parameters and of the stiffnesses that trade with them.  The meat is
``s^2 J^T J`` for independent residuals (``s^2`` the residual variance); because
neighbouring samples of a test record are correlated (a filtered noise, an unmodelled
periodic force), that can be too optimistic, so the residual scores are also summed over
contiguous time blocks (batch means, ``sum_b g_b g_b^T`` with ``g_b = J_b^T r_b``) and each
parameter carries the larger of the two standard errors.

Bias that no standard error shows: noise on the regressors ``x``, ``v`` (errors in variables)
shrinks the estimates by ``var(noise) / var(signal)`` -- 2.5e-5 at 0.5 % noise, negligible --
while a time delay turns stiffness into damping: a displacement channel late by ``tau``
(``x_m(t) = x(t - tau)``, so ``x ~ x_m + tau v``) adds ``k tau`` to ``c`` -- 4.8 N s/m for
k = 9550 N/m and 0.5 ms, more than the damping itself (the instrument chain,
:mod:`joints.measure.calibration`, corrects delays).  Noise on ``v`` also blurs a *sharp* friction
step (``v_slip`` ~ 0) over the noise level: the fitted ramp absorbs most of it, but with 4 N
of friction, 0.5 % noise on ``v`` and a ramped sine, ``fc`` came out 0.8 % (2 % with the
benchmark's slower ramps) high and ``c`` 0.55 N s/m low (measured); a microslip ramp much
wider than the noise (the paper's 50 mm/s) removes the effect.

Examples
--------
>>> import numpy as np
>>> t = np.linspace(0.0, 2.0, 4001)
>>> x = 2e-3 * np.sin(2 * np.pi * 5 * t)
>>> v = 2e-3 * 2 * np.pi * 5 * np.cos(2 * np.pi * 5 * t)
>>> fit = fit_surface(x, v, 8000.0 * x + 5.0 * v, ["linear"])
>>> round(fit.surface.terms[0].k, 6), round(fit.surface.terms[0].c, 6)
(8000.0, 5.0)
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Collection, Sequence
from dataclasses import dataclass
from typing import Any, cast

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.optimize import least_squares

from joints.errors import InputError, NumericalError
from joints.identify import sortedsums
from joints.identify.fsmap import ForceStateMap
from joints.io.jointfile import TestMass
from joints.laws.base import term_labels
from joints.laws.surface import Surface
from joints.laws.terms import TERM_TYPES, Term

Array = NDArray[np.float64]
TermSpec = str | Term | type[Term]

#: samples per chunk of the accumulated normal equations (memory ~ chunk x columns x 8 B)
CHUNK = 1 << 18
#: the nonlinear search runs on at most this many samples (evenly strided), the final
#: linear solve and the covariance on all of them
SEARCH_SAMPLES = 200_000
#: contiguous time blocks for the batch-means standard errors, of at least MIN_BLOCK_SAMPLES
#: each (else only the independent-samples formula is used).  Each parameter takes
#: the larger of the two, so the blocks can only widen an interval.  Over 16 seeded rig
#: identifications of 2000 samples each (the boom study's quick joints), the Gauss-Newton
#: formula alone gave 0.33-0.70 of the scatter of the estimates for the stiffnesses of a
#: cubic and a bumper joint (filtered noise and the contact corner make the residuals
#: correlated and uneven); with blocks of 100 samples 0.76-0.87.  Over 40 such seeds with
#: the full-Hessian bread, 5, 10, 20 or 40 blocks gave the bumper joint's k, contact k and
#: gap a scatter over reported std of 0.84-1.03 alike (the block length was not what their
#: standard errors lacked); 40 blocks brought the cubic's k3 from 1.11 to 1.02
N_BLOCKS = 20
MIN_BLOCK_SAMPLES = 100
#: a record too short for N_BLOCKS blocks of MIN_BLOCK_SAMPLES gets as many such blocks as it
#: holds, down to this many (a record of 1742 samples, the boom study's quick joints after
#: the anti-alias filter is removed and the edges trimmed, fell back to the independent-
#: samples formula: its bumper joint's gap and stiffnesses then scattered 1.6-1.8x their
#: standard errors over 30 seeds; 17 blocks of 102 samples: 0.88-0.90)
MIN_BLOCKS = 10
#: from this many samples per block the normal equations themselves are summed block by
#: block (the values' rounding depends on that order, so it is kept apart from the above)
VALUE_BLOCK_SAMPLES = 500
#: the scaled design matrix is treated as singular above this condition number
COND_LIMIT = 1e10
#: an estimated mass whose variance inflation exceeds this is flagged in the message: at a
#: single drive frequency ``a = -w^2 x``, and 0.5 % noise on x then biases the mass by ~1 %
VIF_WARN = 50.0


@dataclass(frozen=True)
class SurfaceFit:
    """Result of fitting a surface of named terms.

    Parameters
    ----------
    surface : Surface      fitted terms, each with ``std``; ``valid`` = the data range
    mass : TestMass or None  [kg]   mass estimated with the joint (None when it was given)
    names : tuple of str   free parameters, ``"<type>.<param>"`` (``"mass"`` for the mass)
    values : ndarray (p,)  their values [SI units]
    cov : ndarray (p, p)   covariance whose diagonal gives the attached ``std``
    rms : float  [N]       root mean square residual
    r2 : float             coefficient of determination of the fitted force
    n : int                samples (or cells) fitted
    cond : float           condition number of the column-scaled Jacobian
    success : bool
    message : str          what was done and anything to watch (held parameters, ...)
    std_method : str       "blocks" (batch means over time blocks, or the independent-
                           residual sandwich when larger) or "iid" (independent residuals)
    method : str           "samples" (raw samples) or "cells" (cell means of a map)
    nfev : int             evaluations of the projected residual in the nonlinear search
    """

    surface: Surface
    mass: TestMass | None
    names: tuple[str, ...]
    values: Array
    cov: Array
    rms: float
    r2: float
    n: int
    cond: float
    success: bool
    message: str
    std_method: str = "iid"
    method: str = "samples"
    nfev: int = 0

    @property
    def std(self) -> Array:
        """Standard errors of ``values`` [SI units]."""
        return np.sqrt(np.clip(np.diag(self.cov), 0.0, None))

    @property
    def params(self) -> dict[str, tuple[float, float]]:
        """``{name: (value, std)}`` of the free parameters."""
        return {n: (float(v), float(s)) for n, v, s in zip(self.names, self.values, self.std,
                                                           strict=True)}

    def predict(self, x: ArrayLike, v: ArrayLike, a: ArrayLike | None = None) -> Array:
        """Fitted force [N]: ``f(x, v)``, plus ``M a`` when the mass was estimated."""
        f = self.surface.force(x, v)
        if self.mass is not None:
            if a is None:
                raise InputError("predict: the mass was fitted, so 'a' [m/s^2] is needed")
            f = f + self.mass.value * np.asarray(a, float)
        return f

    def replace(self, **changes: Any) -> SurfaceFit:
        """A copy with fields changed (``dataclasses.replace``)."""
        return dataclasses.replace(self, **changes)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready summary: terms with values and std, mass, and the fit quality."""
        d: dict[str, Any] = {
            "terms": [t.to_dict() for t in self.surface.terms],
            "mass": None if self.mass is None else {"value": self.mass.value,
                                                    "std": self.mass.std, "unit": "kg"},
            "quality": {"rms": self.rms, "r2": self.r2, "n": self.n, "cond": self.cond,
                        "std_method": self.std_method, "method": self.method,
                        "success": self.success, "message": self.message},
        }
        if self.surface.valid is not None:
            d["valid_range"] = {"x": list(self.surface.valid[0]), "v": list(self.surface.valid[1])}
        return d


# -- terms --------------------------------------------------------------------------------
@dataclass(frozen=True)
class _Nonlinear:
    """One nonlinear parameter being fitted."""

    term: int
    name: str
    start: float
    scale: float
    given: bool


def resolve_terms(terms: Sequence[TermSpec] | str) -> tuple[list[Term], list[bool]]:
    """Term instances for a list of term types, classes or instances.

    Returns the terms and, per term, whether it was given as an instance (its nonlinear
    parameters are then starting values; for types they are chosen from the data).

    Examples
    --------
    >>> ts, given = resolve_terms("linear,coulomb")
    >>> [t.type for t in ts], given
    (['linear', 'coulomb'], [False, False])
    """
    if isinstance(terms, str):
        terms = [s.strip() for s in terms.split(",") if s.strip()]
    out: list[Term] = []
    given: list[bool] = []
    for spec in terms:
        if isinstance(spec, Term):
            out.append(spec)
            given.append(True)
        elif isinstance(spec, type) and issubclass(spec, Term) and spec.type in TERM_TYPES:
            out.append(spec())
            given.append(False)
        elif isinstance(spec, str) and spec in TERM_TYPES:
            out.append(TERM_TYPES[spec]())
            given.append(False)
        else:
            raise InputError(f"unknown term {spec!r} (known: {', '.join(TERM_TYPES)})")
    if not out:
        raise InputError("terms: at least one term is needed")
    return out, given


def _names(terms: Sequence[Term]) -> list[str]:
    return term_labels(terms)


def _is_fixed(fixed: Collection[str], tname: str, pname: str) -> bool:
    return pname in fixed or f"{tname}.{pname}" in fixed


# -- kinks seen through noisy channels -------------------------------------------------------
def _ramp(u: Array, s: float) -> Array:
    """``E[max(u + n, 0)]`` for ``n ~ N(0, s^2)``: ``u Phi(u/s) + s phi(u/s)``."""
    from scipy.special import ndtr

    z = u / s
    return u * ndtr(z) + s * np.exp(-0.5 * z * z) / math.sqrt(2 * math.pi)


def smoothed_basis(term: Term, x: ArrayLike, v: ArrayLike, sigma_x: float = 0.0,
                   sigma_v: float = 0.0) -> Array:
    """A term's basis averaged over Gaussian noise of the measured state.

    A force law with a kink (a deadband's contact corner, a friction step) fitted to a
    measured ``x`` that carries noise of standard deviation ``sigma_x`` meets, on average,
    the law convolved with that noise: ``E[f(x_true) | x_meas] = (f * G_sigma)(x_meas)`` while
    the noise is narrow beside the spread of the motion.  Fitting the convolved basis leaves
    the parameters of the sharp law unbiased.  In closed form (``Phi``, ``phi`` the normal
    distribution and density, ``R(u) = u Phi(u / s) + s phi(u / s)`` the smoothed ramp):

    * deadband: penetration ``R(x - gap) - R(-x - gap)`` and contact ``Phi((x - gap) / s) +
      Phi((-x - gap) / s)`` (times ``v`` for the contact damping), ``s = sigma_x``;
    * Coulomb ramp: ``fc [R(v + v_slip) - R(v - v_slip)] / v_slip - fc`` (``s = sigma_v``),
      a step (``v_slip = 0``): ``fc (2 Phi(v / s) - 1)``.

    Other terms, and zero ``sigma``, give ``term.basis(x, v)`` unchanged.

    Parameters
    ----------
    term : Term
    x : array  [m]     measured displacement
    v : array  [m/s]   measured velocity
    sigma_x : float  [m]     noise standard deviation of x
    sigma_v : float  [m/s]   noise standard deviation of v

    Examples
    --------
    >>> import numpy as np
    >>> from joints.laws.terms import Deadband
    >>> db = Deadband(gap=1e-3, k=1e4)
    >>> x = np.array([0.0, 1e-3, 2e-3])
    >>> b = smoothed_basis(db, x, np.zeros(3), sigma_x=1e-5)
    >>> np.round(b[:, 0] * 1e6, 3).tolist()       # penetration [um]: the corner is rounded
    [0.0, 3.989, 1000.0]
    """
    from scipy.special import ndtr

    from joints.laws.terms import Coulomb, Deadband

    xa, va = np.broadcast_arrays(np.asarray(x, dtype=float), np.asarray(v, dtype=float))
    if isinstance(term, Deadband) and sigma_x > 0:
        g, s = term.gap, sigma_x
        pen = _ramp(xa - g, s) - _ramp(-xa - g, s)
        on = ndtr((xa - g) / s) + ndtr((-xa - g) / s)
        return np.stack([pen, va * on], axis=-1)
    if isinstance(term, Coulomb) and sigma_v > 0:
        vs, s = term.v_slip, sigma_v
        if vs > 0:
            shape = (_ramp(va + vs, s) - _ramp(va - vs, s)) / vs - 1.0
        else:
            shape = 2.0 * ndtr(va / s) - 1.0
        return shape[..., None]
    return term.basis(xa, va)


# -- the design matrix -----------------------------------------------------------------------
class _Design:
    """Linear columns of a list of terms for given nonlinear parameters."""

    def __init__(self, terms: Sequence[Term], nonlinear: Sequence[_Nonlinear], with_mass: bool,
                 active: NDArray[np.bool_] | None = None,
                 smoothing: tuple[float, float] = (0.0, 0.0)):
        self.terms = list(terms)
        self.smoothing = smoothing
        self.nonlinear = list(nonlinear)
        self.with_mass = with_mass
        self.widths = [len(t.LINEAR) for t in terms]
        self.offsets = np.concatenate([[0], np.cumsum(self.widths)]).astype(int)
        self.p = int(self.offsets[-1]) + int(with_mass)
        self.active = np.ones(self.p, bool) if active is None else active

    def with_theta(self, theta: Array) -> list[Term]:
        ts = list(self.terms)
        for q, nl in zip(self.nonlinear, theta, strict=True):
            ts[q.term] = ts[q.term].replace(**{q.name: float(nl)})
        return ts

    def columns(self, terms: Sequence[Term], x: Array, v: Array, a: Array | None,
                cache: dict[int, Array] | None = None) -> Array:
        """The active linear columns; ``cache`` holds the bases that do not change."""
        cache = cache or {}
        cols = [cache[i] if i in cache else self.basis(t, x, v) for i, t in enumerate(terms)]
        if self.with_mass:
            cols.append(a[:, None])  # type: ignore[index]
        A = np.concatenate(cols, axis=1)
        return A if self.active.all() else A[:, self.active]

    def derivative_columns(self, terms: Sequence[Term], x: Array, v: Array) -> list[Array]:
        """d(basis of its term)/d theta_q per nonlinear parameter, by central differences.

        The step is 1e-3 of the parameter's data scale: long enough that a jump of the term
        (the contact damping switching on at the gap) is smeared over a band of samples
        instead of hitting none or one with an infinite slope.
        """
        out = []
        for q in self.nonlinear:
            t = terms[q.term]
            th = getattr(t, q.name)
            h = 1e-3 * q.scale
            lo = max(th - h, 0.0) if q.name in t.NONNEGATIVE else th - h
            hi = th + h
            bp = self.basis(dataclasses.replace(t, **{q.name: hi}), x, v)
            bm = self.basis(dataclasses.replace(t, **{q.name: lo}), x, v)
            out.append((bp - bm) / (hi - lo))
        return out

    def curvature(self, terms: Sequence[Term], x: Array, v: Array, beta_full: Array
                  ) -> dict[tuple[int, int], Array]:
        """``d^2 (basis . beta) / d theta_q d theta_q'`` per pair of nonlinear parameters of
        one term (``q <= q'``), by central differences with the steps of
        :meth:`derivative_columns`; ``beta_full`` holds every linear column (held ones 0).
        """
        out: dict[tuple[int, int], Array] = {}
        nls = self.nonlinear

        def steps(i: int) -> tuple[float, float]:
            q = nls[i]
            t = terms[q.term]
            th = getattr(t, q.name)
            h = 1e-3 * q.scale
            lo = max(th - h, 0.0) if q.name in t.NONNEGATIVE else th - h
            return lo, th + h

        def force(term_i: int, values: dict[str, float]) -> Array:
            t = terms[term_i].replace(**values)
            b = beta_full[self.offsets[term_i]:self.offsets[term_i + 1]]
            return _matvec(self.basis(t, x, v), b)

        for i, q in enumerate(nls):
            lo, hi = steps(i)
            th = getattr(terms[q.term], q.name)
            hp, hm = hi - th, th - lo
            if hm < 0.5 * hp:
                # at (or next to) its bound at 0: a forward stencil th, th + h, th + 2 h
                f0, f1, f2 = (force(q.term, {q.name: th + m * hp}) for m in (0, 1, 2))
                out[(i, i)] = (f2 - 2.0 * f1 + f0) / (hp * hp)
            else:
                # unequal steps where the lower one is clipped at 0
                fp, f0, fm = (force(q.term, {q.name: val}) for val in (hi, th, lo))
                out[(i, i)] = 2.0 * (hm * fp - (hp + hm) * f0 + hp * fm) / (hp * hm * (hp + hm))
            for j in range(i + 1, len(nls)):
                qj = nls[j]
                if qj.term != q.term:
                    continue
                lo2, hi2 = steps(j)
                f_pp, f_pm, f_mp, f_mm = (force(q.term, {q.name: a, qj.name: b})
                                          for a, b in ((hi, hi2), (hi, lo2), (lo, hi2), (lo, lo2)))
                out[(i, j)] = (f_pp - f_pm - f_mp + f_mm) / ((hi - lo) * (hi2 - lo2))
        return out

    def basis(self, term: Term, x: Array, v: Array) -> Array:
        """The term's basis, seen through the noise of the channels when smoothing is set."""
        return smoothed_basis(term, x, v, *self.smoothing)

    def linear_index(self, q: _Nonlinear) -> NDArray[np.intp]:
        """Active-column positions of the linear parameters of q's term."""
        full = np.arange(self.offsets[q.term], self.offsets[q.term + 1])
        pos = np.cumsum(self.active) - 1
        return np.array([pos[j] for j in full if self.active[j]], dtype=np.intp)

    def linear_active(self, q: _Nonlinear) -> NDArray[np.bool_]:
        return self.active[self.offsets[q.term]:self.offsets[q.term + 1]]


def _check_arrays(x: ArrayLike, v: ArrayLike, f: ArrayLike, a: ArrayLike | None,
                  weights: ArrayLike | None) -> tuple[Array, Array, Array, Array | None,
                                                       Array | None]:
    arrs = {"x": np.asarray(x, float), "v": np.asarray(v, float), "f": np.asarray(f, float)}
    if a is not None:
        arrs["a"] = np.asarray(a, float)
    if weights is not None:
        arrs["weights"] = np.asarray(weights, float)
    n = arrs["x"].shape
    for name, arr in arrs.items():
        if arr.ndim != 1 or arr.shape != n:
            raise InputError(f"fit: {name!r} must be 1-D with the length of 'x' {n}, "
                             f"got shape {arr.shape}")
        if not np.all(np.isfinite(arr)):
            i = int(np.flatnonzero(~np.isfinite(arr))[0])
            raise InputError(f"fit: {name!r} has a non-finite value {float(arr[i])!r} at sample {i}")
    if weights is not None and np.any(arrs["weights"] < 0):
        raise InputError("fit: 'weights' must be >= 0")
    return arrs["x"], arrs["v"], arrs["f"], arrs.get("a"), arrs.get("weights")


# -- the nonlinear search -------------------------------------------------------------------
def _matvec(A: Array, b: Array) -> Array:
    """``A @ b`` for a tall matrix: einsum, because a threaded BLAS matrix-vector product of
    a C-ordered tall matrix stalls (10x slower) when the cores are shared."""
    return np.einsum("ij,j->i", A, b)


class _Projector:
    """Residual after the linear parameters are solved for (variable projection).

    Only the terms with a free nonlinear parameter change from one call to the next, so the
    rest is reduced once to sufficient statistics: the fixed columns ``F`` (weighted), their
    least-squares residual ``r0 = y - F beta0``, their Gram matrix ``F^T F`` and ``r0 . r0``.  A
    call forms the moving columns ``M`` and only the products that involve them (``F^T M``,
    ``r0 . M``, ``M^T M``): ``n (p_F + p_M) p_M`` operations instead of ``n (p_F + p_M)^2``.
    Projecting ``r0`` instead of ``y`` gives the same residual (the fixed columns' share is
    solved for again) and keeps the residual sum of squares ``r0 . r0 - b . delta`` clear of
    the cancellation it would meet at the scale of ``y . y``.

    The columns live side by side in one column-major array ``W = [F, r0, M]`` (a moving
    column is written in place, contiguously) and the products run over blocks of
    ``_GRAM_ROWS`` samples that stay in cache: a tall-skinny product in one call streams the
    columns from memory once per output entry and was 3-5x slower (measured).
    """

    def __init__(self, design: _Design, x: Array, v: Array, y: Array, a: Array | None,
                 w: Array | None):
        self.design, self.x, self.v, self.a = design, x, v, a
        self.sw: Array | None = None if w is None else np.sqrt(w)
        yw = y if self.sw is None else y * self.sw
        self.moving = sorted({q.term for q in design.nonlinear})
        moving = set(self.moving)
        # the owner term of every full column (-1: the mass column)
        owner = np.concatenate([np.full(wd, i) for i, wd in enumerate(design.widths)]
                               + ([np.array([-1])] if design.with_mass else [])).astype(int)
        is_moving = np.isin(owner, list(moving))
        self.m_active = [design.active[design.offsets[i]:design.offsets[i + 1]]
                         for i in self.moving]
        fixed = [design.basis(t, x, v) for i, t in enumerate(design.terms) if i not in moving]
        if design.with_mass:
            fixed.append(cast(Array, a)[:, None])
        f_active = design.active[~is_moving]
        pf, pm = int(f_active.sum()), int(design.active[is_moving].sum())
        self.pf = pf
        W = np.zeros((x.size, pf + 1 + pm), order="F")
        if pf:
            W[:, :pf] = np.concatenate(fixed, axis=1)[:, f_active]
            if self.sw is not None:
                W[:, :pf] *= self.sw[:, None]
        F = W[:, :pf]
        self.FF = _gram(F, 0, pf)
        if pf:
            W[:, pf] = yw - _matvec(F, _pinv_solve(self.FF, yw @ F))
        else:
            W[:, pf] = yw
        self.W = W
        self.bf = W[:, pf] @ F
        self.rr = float(W[:, pf] @ W[:, pf])
        self.nfev = 0
        self._orders: dict[str, NDArray[np.intp] | None] = {}
        self._lines: dict[int, tuple[bytes, sortedsums.Line]] = {}
        self._work: dict[int, dict[str, Array]] = {}

    def _fill(self, theta: Array) -> list[tuple[int, int, int]]:
        """Write the moving columns at ``theta`` into ``W``; (term, first, end) column of each."""
        d, W = self.design, self.W
        terms = d.with_theta(theta)
        col = self.pf + 1
        spans = []
        for i, act in zip(self.moving, self.m_active, strict=True):
            B = d.basis(terms[i], self.x, self.v)
            c0 = col
            for j in np.flatnonzero(act):
                if self.sw is None:
                    W[:, col] = B[:, j]
                else:
                    np.multiply(B[:, j], self.sw, out=W[:, col])
                col += 1
            spans.append((i, c0, col))
        return spans

    def _solve(self, theta: Array) -> tuple[Array, Array, Array]:
        """(coefficients of F and M on r0, their right side b, their Gram matrix G)."""
        self.nfev += 1
        W, pf = self.W, self.pf
        self._fill(theta)
        P = _gram(W, pf + 1, W.shape[1])       # [F, r0, M]^T M
        FM, bm, MM = P[:pf], P[pf], P[pf + 1:]
        G = np.block([[self.FF, FM], [FM.T, MM]])
        b = np.concatenate([self.bf, bm])
        return _pinv_solve(G, b), b, G

    def line(self, theta: Array, i: int) -> sortedsums.Line | None:
        """The residual sum of squares as a function of nonlinear parameter ``i`` alone, the
        others held at ``theta``, from sorted sums (:mod:`joints.identify.sortedsums`); None
        where that parameter's law has none (or the fit is weighted or smoothed)."""
        d = self.design
        q = d.nonlinear[i]
        term = d.with_theta(theta)[q.term]
        act = d.linear_active(q)
        if (self.sw is not None or any(d.smoothing) or not act.any()
                or not sortedsums.supports(term, q.name)):
            return None
        # the line depends on the other parameters only: the last one per parameter is kept
        key = np.delete(theta, i).tobytes()
        hit = self._lines.get(i)
        if hit is not None and hit[0] == key:
            return hit[1]
        spans = self._fill(theta)
        own = next((c0, c1) for t, c0, c1 in spans if t == q.term)
        cols = [j for j in range(self.W.shape[1]) if j != self.pf and not own[0] <= j < own[1]]
        cols.append(self.pf)
        order = self._order(term)
        K = np.empty((self.x.size, len(cols)), order="F")
        for j, c in enumerate(cols):
            K[:, j] = self.W[:, c] if order is None else self.W[order, c]
        self.nfev += 1
        x, v = (self.x, self.v) if order is None else (self.x[order], self.v[order])
        # the sums' arrays are reused per parameter: the line they held is replaced here
        f = sortedsums.line(term, act, x, v, K, _pinv_solve, self._work.setdefault(i, {}))
        self._lines[i] = (key, f)
        return f

    def _order(self, term: Term) -> NDArray[np.intp] | None:
        """The permutation that puts the samples in ``term``'s sorted order (None: they are)."""
        key = sortedsums.sort_key(term, self.x, self.v)
        kind = type(term).__name__
        if kind not in self._orders:
            self._orders[kind] = (None if np.all(key[1:] >= key[:-1])
                                  else np.argsort(key, kind="stable"))
        return self._orders[kind]

    def __call__(self, theta: Array) -> Array:
        """The projected residual (weighted) at nonlinear parameters ``theta``."""
        beta, _, _ = self._solve(theta)
        c = np.concatenate([beta[:self.pf], [-1.0], beta[self.pf:]])
        return cast(Array, -(self.W @ c))

    def rss(self, theta: Array) -> float:
        """The projected residual's sum of squares, from the Gram sums alone."""
        beta, b, G = self._solve(theta)
        return max(self.rr - 2.0 * float(b @ beta) + float(beta @ G @ beta), 0.0)


#: samples per block of the projector's Gram products (11 columns of 8192 doubles: 720 kB)
_GRAM_ROWS = 8192


def _gram(W: Array, j0: int, j1: int) -> Array:
    """``W^T W[:, j0:j1]`` of a column-major tall array, summed over row blocks."""
    out = np.zeros((W.shape[1], j1 - j0))
    for i in range(0, W.shape[0], _GRAM_ROWS):
        blk = W[i:i + _GRAM_ROWS]
        out += blk.T @ blk[:, j0:j1]
    return out


def _pinv_solve(G: Array, b: Array) -> Array:
    """``G^+ b`` for a Gram matrix, column-scaled, eigenvalues below 1e-12 of the largest
    dropped: one small eigendecomposition instead of LAPACK's SVD of the tall design, whose
    many small threaded calls stall under load."""
    s = np.sqrt(G.diagonal())
    s[s == 0] = 1.0
    ev, evec = np.linalg.eigh(G / s[:, None] / s)
    c = (b / s) @ evec
    keep = ev > 1e-12 * ev[-1]
    if keep.all():
        return cast(Array, (evec @ (c / ev)) / s)
    return cast(Array, (evec[:, keep] @ (c[keep] / ev[keep])) / s)


def _scan_candidates(nl: _Nonlinear, unit: str, beyond: bool = False) -> Array:
    """Starting values to try: fractions of the data scale of the parameter (``beyond``:
    and multiples of it, for a parameter in the term's ``SCAN_BEYOND``)."""
    if unit == "m":  # a gap: where the stiffness rises, anywhere up to 0.9 of the stroke
        return nl.scale * np.linspace(0.05, 0.9, 18)
    if unit == "m/s":  # a microslip ramp: from none to most of the velocity range
        return nl.scale * np.array([0.0, 0.0025, 0.005, 0.01, 0.02, 0.04, 0.08, 0.16, 0.32,
                                    0.5, 0.7, 0.9] + ([1.5, 3.0, 10.0] if beyond else []))
    return np.array([nl.start])


def _search(design: _Design, x: Array, v: Array, y: Array, a: Array | None,
            w: Array | None, polish_gain: float = 1e-6) -> tuple[Array, int, str]:
    """Nonlinear parameters: scans for the basin, a 1-D refinement, then trust-region LM.

    The projected residual is not smooth in a gap or a ramp width (every sample that
    crosses the contact edge or the ramp's end makes a small jump), so a gradient method
    started a scan step away can stop in a nearby dip.  Coordinate scans (two rounds, so
    that each parameter is chosen knowing the others), then a bounded scalar search of each
    inside its scan bracket, bring it to the bottom of the basin first; LM then polishes all
    of them together, and is kept only if it improved the fit.
    """
    from scipy.optimize import minimize_scalar

    nls = design.nonlinear
    theta = np.array([q.start for q in nls], float)
    scale = np.array([q.scale for q in nls], float)
    # the scans use a thinner subsample: they only have to find the right basin
    stride = max(1, x.size // 50_000)
    # in ascending |v| (their sum does not depend on the order): the sorted sums along a
    # ramp width then need no gather (sortedsums)
    o = np.argsort(np.abs(v[::stride]), kind="stable")
    scan = _Projector(design, x[::stride][o], v[::stride][o], y[::stride][o],
                      None if a is None else a[::stride][o],
                      None if w is None else w[::stride][o])

    def rss(th: Array) -> float:
        return scan.rss(th)

    def rss_of(th: Array, members: list[int], combos: Array) -> Array:
        """The scan's residual sums of squares at values ``combos`` (one row per point) of
        ``members``, the rest held at ``th``: along the last member by sorted sums where its
        law has them (one line per value of the others), else one projection per point."""
        out = np.empty(len(combos))
        todo = np.ones(len(combos), bool)
        for k in range(len(combos)):
            if not todo[k]:
                continue
            same = todo & np.all(combos[:, :-1] == combos[k, :-1], axis=1)
            t = th.copy()
            t[members[:-1]] = combos[k, :-1]
            f = scan.line(t, members[-1])
            if f is not None:
                out[same] = f.many(combos[same, -1])
            else:
                for j in np.flatnonzero(same):
                    t[members[-1]] = combos[j, -1]
                    out[j] = rss(t)
            todo &= ~same
        return out

    grids = {i: _scan_candidates(q, design.terms[q.term].UNITS.get(q.name, ""),
                                 q.name in design.terms[q.term].SCAN_BEYOND)
             for i, q in enumerate(nls) if not q.given}
    grids = {i: g for i, g in grids.items() if g.size >= 2}
    # the scanned parameters of one term are scanned together (a law with two nonlinear
    # parameters, e.g. Stribeck's vs and v_slip, can trade one against the other: scanned one
    # at a time it would stop in the basin the first scan fell into); terms one at a time
    groups: dict[int, list[int]] = {}
    for i in grids:
        groups.setdefault(nls[i].term, []).append(i)
    # (a second round only when there are other groups to have moved: with one group it
    # would score the same combinations again)
    for _round in range(2 if len(groups) > 1 else 1):
        for members in groups.values():
            combos = np.array(np.meshgrid(*(grids[i] for i in members), indexing="ij"))
            combos = combos.reshape(len(members), -1).T
            scores = rss_of(theta, members, combos)
            theta[members] = combos[int(np.argmin(scores))]
    # coordinate descent: each parameter to the bottom of its bracket of grid neighbours,
    # the others held, until nothing moves
    for _round in range(4):
        moved = 0.0
        for i, cands in grids.items():
            j = int(np.searchsorted(cands, theta[i]))
            lo = float(cands[max(j - 1, 0)])
            hi = float(cands[min(j + 1, cands.size - 1)])
            if hi <= lo:
                continue

            f = scan.line(theta, i)

            def along(val: float, i: int = i, f: sortedsums.Line | None = f) -> float:
                if f is not None:
                    return f(val)
                th = theta.copy()
                th[i] = val
                return rss(th)

            res = minimize_scalar(along, bounds=(lo, hi), method="bounded",
                                  options={"xatol": 1e-5 * scale[i]})
            if res.fun < along(theta[i]):
                moved = max(moved, abs(float(res.x) - theta[i]) / scale[i])
                theta[i] = float(res.x)
        if moved < 1e-4:
            break

    lower = np.array([0.0 if q.name in design.terms[q.term].NONNEGATIVE else -np.inf
                      for q in nls])
    proj = _Projector(design, x, v, y, a, w)

    last: list[tuple[bytes, Array]] = []

    def fun(p: Array) -> Array:
        # least_squares evaluates its start again: the last point's residual is kept
        key = p.tobytes()
        if not last or last[0][0] != key:
            last[:] = [(key, proj(p * scale))]
        return last[0][1]

    p0 = np.maximum(theta / scale, lower)
    r0 = fun(p0)
    cost0 = 0.5 * float(r0 @ r0)
    opts = {"bounds": (lower, np.full(len(nls), np.inf)), "method": "trf", "x_scale": 1.0,
            "diff_step": 1e-3, "xtol": 1e-8, "ftol": 1e-10}
    # A probe first: the refined start is most often at the bottom already, to within the
    # kinks' noise, where the forward-difference step (1e-3) misjudges the slope and every
    # trial step fails; the trust region would then shrink by 4 per evaluation until xtol
    # (about 8 evaluations on every sample, for nothing).  Two trial steps that gain less
    # than ``polish_gain`` of the residual sum of squares (1e-6: a change of 5e-7 in the
    # rms) end the polish; otherwise the full run goes on from where they got to.
    sol = least_squares(fun, p0, max_nfev=3, **opts)
    msg = ""
    if cost0 - sol.cost > polish_gain * cost0 and sol.status == 0:
        sol = least_squares(fun, sol.x, max_nfev=200, **opts)
        msg = "" if sol.success else f"nonlinear search: {sol.message}"
    best = sol.x if sol.cost <= cost0 else p0
    return best * scale, scan.nfev + proj.nfev, msg


# -- the accumulated final solve ----------------------------------------------------------------
@dataclass
class _Sums:
    """Normal-equation sums of the extended columns Z = [A, dA/dtheta] per time block."""

    ZZ: list[Array]
    Zy: list[Array]
    yy: list[float]
    n: list[float]
    ysum: list[float]
    yss: list[float]


def _accumulate(design: _Design, terms: Sequence[Term], x: Array, v: Array, y: Array,
                a: Array | None, w: Array | None, n_blocks: int, chunk: int,
                y_shift: float) -> _Sums:
    bounds = np.linspace(0, x.size, n_blocks + 1).astype(int)
    sums = _Sums([], [], [], [], [], [])
    for b0, b1 in zip(bounds[:-1], bounds[1:], strict=True):
        ZZ = Zy = None
        yy = ysum = yss = nn = 0.0
        for c0 in range(b0, b1, chunk):
            s = slice(c0, min(c0 + chunk, b1))
            xc, vc, yc = x[s], v[s], y[s]
            A = design.columns(terms, xc, vc, None if a is None else a[s])
            Z = np.concatenate([A, *design.derivative_columns(terms, xc, vc)], axis=1)
            if w is not None:
                sw = np.sqrt(w[s])
                Zw, yw = Z * sw[:, None], yc * sw
                ysh = (yc - y_shift)
                ysum += float(w[s] @ ysh)
                yss += float(w[s] @ (ysh * ysh))
                nn += float(w[s].sum())
            else:
                Zw, yw = Z, yc
                ysh = yc - y_shift
                ysum += float(ysh.sum())
                yss += float(ysh @ ysh)
                nn += yc.size
            zz, zy = Zw.T @ Zw, yw @ Zw
            ZZ = zz if ZZ is None else ZZ + zz
            Zy = zy if Zy is None else Zy + zy
            yy += float(yw @ yw)
        sums.ZZ.append(ZZ)  # type: ignore[arg-type]
        sums.Zy.append(Zy)  # type: ignore[arg-type]
        sums.yy.append(yy)
        sums.n.append(nn)
        sums.ysum.append(ysum)
        sums.yss.append(yss)
    return sums


def _solve_scaled(G: Array, b: Array, labels: Sequence[str]) -> tuple[Array, Array, float]:
    """Solve ``G beta = b`` with column scaling; return beta, G^-1 and cond of the design."""
    d = np.sqrt(np.diag(G))
    zero = d <= 0
    if np.any(zero):
        raise NumericalError(
            f"fit: column(s) {[labels[int(i)] for i in np.flatnonzero(zero)]} are zero over the "
            "data, so their parameters cannot be identified (a gap wider than every |x|, "
            "a term the motion never exercises?)")
    Gs = G / np.outer(d, d)
    ev, evec = np.linalg.eigh(Gs)
    cond = float(np.sqrt(ev[-1] / ev[0])) if ev[0] > 0 else math.inf
    if not cond < COND_LIMIT:
        worst = np.argsort(-np.abs(evec[:, 0]))[:2]
        raise NumericalError(
            f"fit: the columns {[labels[i] for i in worst]} are nearly collinear over the data "
            f"(condition number {cond:.3g}); drop one of their terms or excite the joint more")
    Ginv_s = (evec / ev) @ evec.T
    beta = (Ginv_s @ (b / d)) / d
    return beta, Ginv_s / np.outer(d, d), cond


def _full_hessian_inverse(design: _Design, terms: Sequence[Term], x: Array, v: Array,
                          y: Array, a: Array | None, w: Array | None, chunk: int, beta: Array,
                          ZZ: Array, Zy: Array, JJ: Array) -> Array | None:
    """Inverse of the full Hessian ``J^T J - sum_t r_t d^2 yhat_t / dp dp^T`` (half of the
    residual sum of squares' Hessian) over the linear and nonlinear parameters.

    The Gauss-Newton ``J^T J`` drops the second term, which vanishes when the residual is
    noise independent of the model's curvature.  Where the law meets the measured map only
    approximately (a contact corner or a friction ramp rounded by the instruments' filter
    more than by their noise), the residual is systematic exactly where the basis bends in
    its nonlinear parameters (a gap, a ramp width), the second term is not small, and the
    Gauss-Newton bread understates the estimates' scatter (measured: a bumper joint's gap and
    stiffnesses scattered 1.6-2x their sandwich standard errors over seeded rig records; with
    the full Hessian 0.9-1.1x).  Its pieces: ``sum r dA_i / d theta_q`` (the linear columns'
    derivatives, already in the normal-equation sums) and ``sum r (d^2 A / d theta^2) beta``
    (one more pass over the samples).  None when the full Hessian is not positive definite
    (a kink so sharp that its curvature is not resolved): the Gauss-Newton bread stands.
    """
    P = int(design.active.sum())
    nls = design.nonlinear
    Q = len(nls)
    zr = Zy - ZZ[:, :P] @ beta  # Z^T r: the gradient of every column of Z
    C = np.zeros((P + Q, P + Q))
    col = P
    for i, q in enumerate(nls):
        width = design.widths[q.term]
        act = design.linear_active(q)
        C[design.linear_index(q), P + i] = zr[col:col + width][act]
        col += width
    beta_full = np.zeros(design.active.size)
    beta_full[design.active] = beta
    curv = np.zeros((Q, Q))
    for c0 in range(0, x.size, chunk):
        s = slice(c0, min(c0 + chunk, x.size))
        xc, vc = x[s], v[s]
        r = y[s] - _matvec(design.columns(terms, xc, vc, None if a is None else a[s]), beta)
        if w is not None:
            r = r * w[s]
        for (i, j), d2 in design.curvature(terms, xc, vc, beta_full).items():
            curv[i, j] += float(r @ d2)
    curv = np.triu(curv) + np.triu(curv, 1).T
    C[P:, P:] = curv
    C = np.triu(C) + np.triu(C, 1).T
    H = JJ - C
    d = np.sqrt(np.diag(JJ))
    Hs = H / np.outer(d, d)
    if not np.all(np.isfinite(Hs)):
        return None
    ev, evec = np.linalg.eigh(0.5 * (Hs + Hs.T))
    if not ev[0] > 1e-12 * ev[-1]:
        return None
    return cast(Array, ((evec / ev) @ evec.T) / np.outer(d, d))


def _final(design: _Design, theta: Array, x: Array, v: Array, y: Array, a: Array | None,
           w: Array | None, chunk: int, blocks: bool, labels: list[str],
           hessian: bool = True) -> dict[str, Any]:
    terms = design.with_theta(theta)
    n = x.size
    n_blocks = N_BLOCKS if blocks and n >= N_BLOCKS * VALUE_BLOCK_SAMPLES else 1
    y_shift = float(y[: min(n, 10_000)].mean())
    S = _accumulate(design, terms, x, v, y, a, w, n_blocks, chunk, y_shift)
    S_cov = S
    n_cov = min(N_BLOCKS, n // MIN_BLOCK_SAMPLES)
    if n_blocks == 1 and blocks and n_cov >= MIN_BLOCKS:
        # a short record: the block scores come from a second pass, the values from the first
        S_cov = _accumulate(design, terms, x, v, y, a, w, n_cov, chunk, y_shift)
    # the block lists are never empty, so each sum is an array
    ZZ, Zy = cast(Array, sum(S.ZZ)), cast(Array, sum(S.Zy))
    P = int(design.active.sum())
    Q = len(design.nonlinear)
    beta, Ginv, cond_lin = _solve_scaled(ZZ[:P, :P], Zy[:P], labels[:P])
    nw = sum(S.n)
    yy = sum(S.yy)
    rss = float(yy - 2.0 * beta @ Zy[:P] + beta @ ZZ[:P, :P] @ beta)
    if rss < 1e-9 * yy:  # the sums cancel to noise: recompute the residual explicitly
        r = y - _matvec(design.columns(terms, x, v, a), beta)
        rss = float(r @ r) if w is None else float(w @ (r * r))
    rss = max(float(rss), 0.0)
    ysum, yss = sum(S.ysum), sum(S.yss)
    tss = yss - ysum * ysum / nw
    r2 = 1.0 - rss / tss if tss > 0 else (1.0 if rss == 0 else 0.0)

    # Jacobian J = Z T: columns for beta are A; for theta_q, (dA_q/dtheta) beta_q
    ncols = ZZ.shape[0]
    T = np.zeros((ncols, P + Q))
    T[:P, :P] = np.eye(P)
    col = P
    for i, q in enumerate(design.nonlinear):
        width = design.widths[q.term]
        idx = design.linear_index(q)
        act = design.linear_active(q)
        bq = np.zeros(width)
        bq[act] = beta[idx]
        T[col:col + width, P + i] = bq
        col += width
    JJ = T.T @ ZZ @ T
    if Q:
        _, JJinv, cond = _solve_scaled(JJ, np.zeros(P + Q), labels)
    else:
        JJinv, cond = Ginv, cond_lin
    # residual variance per sample (per unit weight for count-weighted cell means)
    s2 = rss / max(x.size - (P + Q), 1)
    # the sandwich's bread: the full Hessian where there are nonlinear parameters
    Hfull = _full_hessian_inverse(design, terms, x, v, y, a, w, chunk, beta, ZZ, Zy, JJ) \
        if Q and hessian else None
    Hinv = JJinv if Hfull is None else Hfull
    cov_iid = s2 * JJinv if Hfull is None else s2 * (Hfull @ JJ @ Hfull)
    cov = cov_iid
    method = "iid"
    if len(S_cov.ZZ) > 1:
        nb = len(S_cov.ZZ)
        g = np.array([T.T @ (Zy_b - ZZ_b[:, :P] @ beta) for ZZ_b, Zy_b in zip(S_cov.ZZ, S_cov.Zy,
                                                                             strict=True)])
        g -= g.mean(axis=0)  # the block scores sum to ~0 at the optimum; centre exactly
        meat = g.T @ g * nb / (nb - 1)
        cov_blocks = Hinv @ meat @ Hinv
        # the larger standard error of the two, with the correlations of the block estimate
        sd = np.sqrt(np.maximum(np.diag(cov_iid), np.diag(cov_blocks)))
        db = np.sqrt(np.clip(np.diag(cov_blocks), 1e-300, None))
        with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
            corr = cov_blocks / np.outer(db, db)
        bad = ~np.isfinite(corr)
        if bad.any():
            # near-collinear terms leave the block estimate numerically indefinite: where its
            # correlations are not finite, those of the iid estimate stand in
            di = np.sqrt(np.clip(np.diag(cov_iid), 1e-300, None))
            with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
                c_iid = cov_iid / np.outer(di, di)
            corr = np.where(bad, np.nan_to_num(c_iid, nan=0.0, posinf=1.0, neginf=-1.0), corr)
        with np.errstate(over="ignore", invalid="ignore"):
            # a parameter the data leave undetermined (two collinear dampings) has an
            # unbounded error: inf, not an overflow warning
            cov = corr * np.outer(sd, sd)
        method = "blocks"
    rms = math.sqrt(rss / nw)
    # variance inflation of each parameter: how much its collinearity with the others
    # multiplies its variance (and any bias of the regressors, such as noise on x)
    vif = np.diag(JJinv) * np.diag(JJ)
    return {"terms": terms, "beta": beta, "cov": cov, "rms": rms, "r2": float(r2),
            "cond": cond, "std_method": method, "vif": vif}


def _ranges(x: Array, v: Array) -> tuple[tuple[float, float], tuple[float, float]] | None:
    xr, vr = (float(x.min()), float(x.max())), (float(v.min()), float(v.max()))
    if xr[0] < xr[1] and vr[0] < vr[1]:
        return (xr, vr)
    return None


def _fit(x: Array, v: Array, y: Array, a: Array | None, w: Array | None,
         terms: Sequence[TermSpec] | str, fixed: Collection[str], chunk: int, blocks: bool,
         search_samples: int, method: str,
         valid: tuple[tuple[float, float], tuple[float, float]] | None,
         smoothing: tuple[float, float] = (0.0, 0.0), hessian: bool = True,
         polish_gain: float = 1e-6) -> SurfaceFit:
    ts, given = resolve_terms(terms)
    if x.size < 2:
        raise InputError(f"fit: need at least 2 samples, got {x.size}")
    tnames = _names(ts)
    fixed = set(fixed)
    known = {p for t in ts for p in t.nonlinear_params} | {
        f"{tn}.{p}" for tn, t in zip(tnames, ts, strict=True) for p in t.nonlinear_params}
    unknown = fixed - known
    if unknown:
        raise InputError(f"fit: fixed parameter(s) {sorted(unknown)} are not nonlinear "
                         f"parameters of the terms (have: {sorted(known) or 'none'})")
    xmax, vmax = float(np.max(np.abs(x))), float(np.max(np.abs(v)))
    nonlinear = []
    for i, (t, tn) in enumerate(zip(ts, tnames, strict=True)):
        for p in t.nonlinear_params:
            if _is_fixed(fixed, tn, p):
                continue
            unit = t.UNITS.get(p, "")
            scale = {"m": xmax, "m/s": vmax}.get(unit, max(abs(getattr(t, p)), 1.0))
            nonlinear.append(_Nonlinear(i, p, float(getattr(t, p)), scale or 1.0, given[i]))
    with_mass = a is not None
    labels_lin = [f"{tn}.{p}" for tn, t in zip(tnames, ts, strict=True) for p in t.LINEAR]
    labels_lin += ["mass"] if with_mass else []
    design = _Design(ts, nonlinear, with_mass, smoothing=smoothing)

    notes: list[str] = []
    nfev = 0
    theta = np.array([q.start for q in nonlinear], float)
    if nonlinear:
        stride = max(1, x.size // search_samples)
        sub = slice(None, None, stride)
        theta, nfev, msg = _search(design, x[sub], v[sub], y[sub],
                                   None if a is None else a[sub], None if w is None else w[sub],
                                   polish_gain)
        if msg:
            notes.append(msg)
        if stride > 1:
            notes.append(f"nonlinear parameters searched on every {stride}th sample")

    # a parameter that must be >= 0 (a friction level) and comes out negative is held at 0
    while True:
        labels = [lb for lb, act in zip(labels_lin, design.active, strict=True) if act]
        labels += [f"{tnames[q.term]}.{q.name}" for q in nonlinear]
        out = _final(design, theta, x, v, y, a, w, chunk, blocks, labels, hessian)
        beta = out["beta"]
        bad = None
        for j, lb in enumerate(labels[: len(beta)]):
            tn, _, pn = lb.partition(".")
            owner = ts[tnames.index(tn)] if tn in tnames else None
            if owner is not None and pn in owner.NONNEGATIVE and beta[j] < 0:
                bad = lb
                break
        if bad is None:
            break
        full = labels_lin.index(bad)
        active = design.active.copy()
        active[full] = False
        if not active.any():
            raise NumericalError("fit: every parameter was held at 0")
        notes.append(f"{bad} came out negative and is held at 0 (the data show no such effect)")
        # a term with no linear parameter left has no force, so its nonlinear ones go too
        keep = [i for i, q in enumerate(nonlinear)
                if active[design.offsets[q.term]:design.offsets[q.term + 1]].any()]
        nonlinear = [nonlinear[i] for i in keep]
        theta = theta[keep]
        design = _Design(ts, nonlinear, with_mass, active, smoothing)

    # build the fitted terms with their standard errors
    std = np.sqrt(np.clip(np.diag(out["cov"]), 0.0, None))
    P = int(design.active.sum())
    values_full = np.zeros(len(labels_lin))
    std_full = np.zeros(len(labels_lin))
    values_full[design.active] = beta
    std_full[design.active] = std[:P]
    fitted = []
    k = 0
    for i, t in enumerate(out["terms"]):
        lin = {p: float(values_full[k + j]) for j, p in enumerate(t.LINEAR)}
        sd = {p: float(std_full[k + j]) for j, p in enumerate(t.LINEAR)
              if design.active[k + j]}
        k += len(t.LINEAR)
        for qi, q in enumerate(nonlinear):
            if q.term == i:
                sd[q.name] = float(std[P + qi])
        fitted.append(dataclasses.replace(t, **lin, std=sd))
    mass = None
    if with_mass:
        if not design.active[-1]:
            raise NumericalError("fit: the mass column was dropped")
        mass = TestMass(float(values_full[-1]), float(std_full[-1]))
    success = True
    if mass is not None and not mass.value > 0:
        success = False
        notes.append(f"the estimated mass {mass.value:.4g} kg is not positive: the record "
                     "does not determine the mass (drive nearer resonance or give the mass)")
    if mass is not None and out["vif"][P - 1] > VIF_WARN:
        notes.append(f"the mass is nearly collinear with the joint terms (variance inflation "
                     f"{out['vif'][P - 1]:.0f}, as at a single drive frequency, where a = "
                     "-w^2 x): noise on x biases it and the stiffness (errors in variables); "
                     "give the mass or drive broadband")
    if any("nonlinear search" in s for s in notes):
        success = False
    values = np.concatenate([beta, theta])
    surface = Surface(tuple(fitted), valid if valid is not None else _ranges(x, v))
    return SurfaceFit(surface, mass, tuple(labels), values, out["cov"], out["rms"], out["r2"],
                      int(x.size), out["cond"], success, "; ".join(notes) or "ok",
                      out["std_method"], method, nfev)


def fit_surface(x: ArrayLike, v: ArrayLike, f: ArrayLike, terms: Sequence[TermSpec] | str,
                *, a: ArrayLike | None = None, fixed: Collection[str] = (),
                chunk: int = CHUNK, search_samples: int = SEARCH_SAMPLES,
                noise: tuple[float, float] | None = None,
                uncertainty: bool = True, polish_gain: float = 1e-6) -> SurfaceFit:
    """Fit a sum of named terms to force samples over the state (x, v).

    Without ``a``:  ``f_t = sum_i basis_i(x_t, v_t; theta_i) . beta_i + r_t``
    (``f`` is the net force ``F - M a`` of the paper's Eq. 3).

    With ``a``:  ``F_t = M a_t + sum_i basis_i(x_t, v_t; theta_i) . beta_i + r_t``
    (``f`` is the applied force ``F``; the mass ``M`` is estimated with the joint).

    Parameters
    ----------
    x : array (n,)  [m]       displacement samples
    v : array (n,)  [m/s]     velocity samples
    f : array (n,)  [N]       net force, or the applied force when ``a`` is given
    terms : sequence or comma-separated str
        Term types (``"linear"``, ``"coulomb"``, ...), classes, or :class:`~joints.laws.terms.Term`
        instances whose nonlinear parameters (``gap``, ``v_slip``) are the starting values.
    a : array (n,), optional  [m/s^2]   acceleration: estimate the mass too
    fixed : collection of str
        Nonlinear parameters held at their given value (``"v_slip"`` or ``"coulomb.v_slip"``).
    chunk : int             samples per chunk of the accumulated normal equations
    search_samples : int    at most this many (strided) samples in the nonlinear search
    noise : (float, float) or None  [m, m/s]
        Standard deviations of the noise on ``x`` and ``v``: deadband corners and friction
        steps are then fitted as the measured map shows them, smoothed by that noise
        (:func:`smoothed_basis`), and their parameters come out as those of the sharp law.
    uncertainty : bool
        False: the values, rms and R^2 only, with the Gauss-Newton standard errors for
        independent residuals (one pass over the samples; no time-block scores, no full
        Hessian).  For a caller that needs the parameter values alone (model selection).
    polish_gain : float
        The Levenberg-Marquardt polish of the nonlinear parameters (after their scans and
        1-D searches) goes on only if its first two trial steps gain more than this
        fraction of the residual sum of squares (0 <= polish_gain < 1).

    Returns
    -------
    SurfaceFit
        Terms with values and ``std``, the mass (with ``a``), residual rms, R^2, condition
        number, ``success`` and ``message``.

    Raises
    ------
    InputError
        Bad arrays (shapes, NaN), an unknown term.
    NumericalError
        A parameter the data cannot determine (a zero or collinear column).
    """
    xa, va, fa, aa, _ = _check_arrays(x, v, f, a, None)
    if isinstance(chunk, bool) or not isinstance(chunk, (int, np.integer)) or chunk < 16:
        raise InputError(f"fit: chunk must be an integer >= 16, got {chunk!r}")
    sm = (0.0, 0.0)
    if noise is not None:
        try:
            sm = (float(noise[0]), float(noise[1]))
        except (TypeError, ValueError, IndexError):
            raise InputError(f"fit: noise must be (sigma_x [m], sigma_v [m/s]), got "
                             f"{noise!r}") from None
        if not all(math.isfinite(q) and q >= 0 for q in sm):
            raise InputError(f"fit: noise must be finite and >= 0, got {noise!r}")
    if not (isinstance(polish_gain, (int, float)) and 0.0 <= polish_gain < 1.0):
        raise InputError(f"fit: polish_gain must be a number in [0, 1), got {polish_gain!r}")
    return _fit(xa, va, fa, aa, None, terms, fixed, int(chunk), bool(uncertainty),
                int(search_samples), "samples", None, sm, hessian=bool(uncertainty),
                polish_gain=float(polish_gain))


def fit_map(fsmap: ForceStateMap, terms: Sequence[TermSpec] | str, *,
            fixed: Collection[str] = (), weighted: bool = True) -> SurfaceFit:
    """Fit a sum of named terms to the cell means of a force-state map (the paper's way).

    ``mean_ij = f(x_i, v_j) + r_ij`` over the valid cells, each weighted by its sample
    count (``weighted``) so that a mean of many samples counts as much as those samples.

    Parameters
    ----------
    fsmap : ForceStateMap
    terms, fixed : see :func:`fit_surface`
    weighted : bool   weight the cells by their counts (else equally)
    """
    ok = fsmap.valid
    if ok.sum() < 2:
        raise InputError(f"fit_map: the map has {int(ok.sum())} valid cell(s); need >= 2")
    X, V = np.meshgrid(fsmap.x, fsmap.v, indexing="ij")
    w = fsmap.count[ok].astype(float) if weighted else None
    return _fit(X[ok], V[ok], fsmap.mean[ok], None, w, terms, fixed, CHUNK, False,
                SEARCH_SAMPLES, "cells", (fsmap.x_range, fsmap.v_range))
