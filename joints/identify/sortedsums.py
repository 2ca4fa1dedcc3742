"""The projected residual along one kink parameter, from sorted sums of the samples.

A deadband's columns are zero inside its gap and a polynomial of ``x - gap`` outside it; a
microslip ramp's column is ``v / v_slip`` inside the ramp and ``sign(v)`` outside.  So once the
samples are sorted by ``|x|`` (or ``|v|``), every inner product of such a column with any other
column is a difference of cumulative sums taken at the sorted position of the gap (or the
ramp width), with the parameter as a polynomial coefficient:

* deadband, ``u = |x|``, ``s = sign(x)``, over the samples with ``u > gap``: penetration
  ``pen = x - s gap`` and contact damping ``von = v``, so ``c . pen = sum c x - gap sum c s``,
  ``pen . pen = sum u^2 - 2 gap sum u + gap^2 n``, ``pen . von = sum x v - gap sum s v``,
  ``von . von = sum v^2``;
* a microslip ramp (Coulomb, Stribeck), ``w = |v|``, ``s = sign(v)``: ``shape = s + [w <
  v_slip] (v / v_slip - s)``, and a column is ``shape h(v)`` (Coulomb ``h = 1``, Stribeck ``1 -
  e`` and ``e``, ``e = exp(-(v / vs)^2)``, with ``vs`` held), so ``c . shape h = sum c s h +
  (sum_in c v h) / v_slip - sum_in c s h`` and ``shape h . shape h' = sum s^2 h h' - sum_in s^2
  h h' + (sum_in v^2 h h') / v_slip^2`` (``sum_in`` over ``w < v_slip``).

A scan of the gap or a one-dimensional search along it then costs a binary search and a
small solve per value instead of a pass over the samples: the sums are built once per line
(``O(n m)`` for ``m`` other columns).  The deadband's samples are summed in descending
``|x|``, so that the few in contact are a prefix, not the difference of two large sums; a
ramp's are in ascending ``|v|``, its outside sums are totals less prefixes (their rounding,
about 1e-16 of the totals, is far below what a scan tells apart).  The answer is the
residual sum of squares that :class:`joints.identify.fit._Projector` computes, to rounding
(tested within 1e-9 of it).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import cast

import numpy as np
from numpy.typing import ArrayLike, NDArray

from joints.laws.base import Term
from joints.laws.terms import Coulomb, Deadband, Stribeck

Array = NDArray[np.float64]


def _prefix(K: Array, factors: list[Array], singles: list[Array],
            work: dict[str, Array] | None) -> Array:
    """Cumulative sums, all in one column-major array with a zero row first (``out[k, c]``:
    the sum of column ``c`` over samples ``:k``), of the columns of ``K * f[:, None]`` for
    each ``f`` in ``factors`` (``K.shape[1]`` columns each, in order), then of each array in
    ``singles`` (one column each).

    ``work`` (a dict) keeps the two arrays for the next call of the same shape: fresh arrays
    of this size cost a page fault per 4 kB on every call (measured on a Stribeck line at
    25,000 samples: 2,750 faults and 14.9 ms, against 600 faults and 8.1 ms with them
    reused)."""
    n, mk = K.shape
    cols = mk * len(factors) + len(singles)
    work = {} if work is None else work
    tmp, out = work.get("tmp"), work.get("out")
    if tmp is None or out is None or tmp.shape != (n, cols):
        tmp = work["tmp"] = np.empty((n, cols), order="F")
        out = work["out"] = np.empty((n + 1, cols), order="F")
    for j, f in enumerate(factors):
        np.multiply(K, f[:, None], out=tmp[:, j * mk:(j + 1) * mk])
    for j, a in enumerate(singles):
        tmp[:, mk * len(factors) + j] = a
    out[0] = 0.0
    np.cumsum(tmp, axis=0, out=out[1:])
    return out


class Line:
    """The residual sum of squares along one parameter (:func:`line`): ``line(value)`` at
    one value [m or m/s], ``line.many(values)`` at an array of them (one stacked solve)."""

    __slots__ = ("_one", "many")

    def __init__(self, one: Callable[[float], float], many: Callable[[ArrayLike], Array]):
        self._one = one
        self.many = many

    def __call__(self, value: float) -> float:
        return self._one(value)


def pinv_solve_many(G: Array, b: Array) -> Array:
    """``G_i^+ b_i`` for a stack of Gram matrices ``G`` (k, p, p) and right sides ``b`` (k, p),
    as :func:`joints.identify.fit._pinv_solve` solves one: column-scaled, eigenvalues below
    1e-12 of each matrix's largest dropped."""
    s = np.sqrt(np.diagonal(G, axis1=1, axis2=2)).copy()
    s[s == 0] = 1.0
    ev, evec = np.linalg.eigh(G / s[:, :, None] / s[:, None, :])
    c = np.einsum("ni,nij->nj", b / s, evec)
    keep = ev > 1e-12 * ev[:, -1:]
    with np.errstate(divide="ignore", invalid="ignore"):
        q = np.where(keep, c / ev, 0.0)
    return cast(Array, np.einsum("nij,nj->ni", evec, q) / s)


def sort_key(term: Term, x: Array, v: Array) -> Array:
    """The order :func:`line` sums ``term``'s samples in: descending ``|x|`` for a deadband
    (the samples in contact come first), ascending ``|v|`` for a ramp (those inside it)."""
    return -np.abs(x) if type(term) is Deadband else np.abs(v)


def supports(term: Term, name: str) -> bool:
    """Whether the residual along ``term``'s parameter ``name`` has sorted sums here."""
    return ((type(term) is Deadband and name == "gap")
            or (type(term) in (Coulomb, Stribeck) and name == "v_slip"))


def _ramp_factors(term: Term, v: Array) -> Array:
    """The factors ``h_j(v)`` of a ramp law's columns ``shape(v) h_j(v)``: Coulomb ``[1]``,
    Stribeck ``[1 - e, e]`` with ``e = exp(-(v / vs)^2)`` (0 for ``vs = 0``), as its basis."""
    if type(term) is Coulomb:
        return np.ones((v.size, 1))
    st = cast(Stribeck, term)
    e = np.exp(-(v / st.vs) ** 2) if st.vs > 0.0 else np.zeros(v.shape)
    return np.column_stack([1.0 - e, e])


def line(term: Term, active: NDArray[np.bool_], x: Array, v: Array, K: Array,
         solve: Callable[[Array, Array], Array],
         work: dict[str, Array] | None = None) -> Line:
    """The residual sum of squares of ``K[:, -1]`` projected on the other columns of ``K``
    and on ``term``'s active columns, as a function of the term's kink parameter (its gap [m]
    or ramp width [m/s]).

    Parameters
    ----------
    term : Deadband, Coulomb or Stribeck   (:func:`supports`)
    active : bool array   which of the term's linear columns are fitted
    x, v : arrays (n,)  [m], [m/s]   the samples, in the order of :func:`sort_key` (ascending)
    K : array (n, m + 1)   the other columns (held terms and the mass), then the target, which
        is best already orthogonal to them; column-major is fastest
    solve : callable   ``solve(G, b)``: the pseudo-inverse solve of a Gram system
    work : dict, optional   arrays reused from the last line built with it; that line is
        then no longer valid (its sums are overwritten)
    """
    m = K.shape[1] - 1
    KK = K.T @ K
    OO, Or, rr = KK[:m, :m], KK[:m, m], float(KK[m, m])
    if type(term) is Deadband:
        u = np.abs(x)              # descending: the samples in contact, u > gap, come first
        sgn = np.sign(x)
        mk = m + 1
        P = _prefix(K, [x, sgn, v], [u * u, u, np.ones_like(u), x * v, sgn * v, v * v], work)
        cx, cs, cv = (slice(j * mk, (j + 1) * mk) for j in range(3))
        u2, u1, n1, xv, sv, v2 = range(3 * mk, 3 * mk + 6)
        neg = -u

        def pieces(values: Array) -> tuple[Array, Array]:
            gap = values[:, None]
            k = np.searchsorted(neg, -values, side="left")     # u > gap
            row = P[k]
            KB = np.stack([row[:, cx] - gap * row[:, cs], row[:, cv]], axis=2)
            pp = row[:, u2] - 2.0 * values * row[:, u1] + values * values * row[:, n1]
            pv = row[:, xv] - values * row[:, sv]
            BB = np.stack([np.stack([pp, pv], axis=1), np.stack([pv, row[:, v2]], axis=1)],
                          axis=1)
            return KB, BB
    else:
        # a ramp (Coulomb, Stribeck): columns s h_j(v), s the ramp's shape; ascending |v|:
        # the samples inside the ramp, |v| < v_slip, come first
        H = _ramp_factors(term, v)
        w = np.abs(v)
        sgn = np.sign(v)
        J = H.shape[1]
        HH = [(j, i) for j in range(J) for i in range(j, J)]
        mk = m + 1
        P = _prefix(K, [sgn * H[:, j] for j in range(J)] + [v * H[:, j] for j in range(J)],
                    [sgn * sgn * H[:, j] * H[:, i] for j, i in HH]
                    + [v * v * H[:, j] * H[:, i] for j, i in HH], work)
        # column positions: KB's outside (s h_j) and inside (v h_j) sums, (m + 1, J); BB's
        # outside (s^2 h_j h_i) and inside (v^2 h_j h_i) sums, (J, J)
        ks = np.arange(J * mk).reshape(J, mk).T
        kv = ks + J * mk
        pair = np.empty((J, J), dtype=np.intp)
        for c, (j, i) in enumerate(HH):
            pair[j, i] = pair[i, j] = 2 * J * mk + c
        bs, bv = pair, pair + len(HH)
        total = P[-1]

        def pieces(values: Array) -> tuple[Array, Array]:
            k = np.where(values > 0, np.searchsorted(w, values, side="left"), 0)
            with np.errstate(divide="ignore"):
                inv = np.where(k > 0, 1.0 / values, 0.0)[:, None, None]
            row = P[k]
            out = total - row
            return out[:, ks] + inv * row[:, kv], out[:, bs] + (inv * inv) * row[:, bv]

    act = np.flatnonzero(active)
    every = act.size == active.size
    p = m + act.size
    G = np.empty((p, p))
    G[:m, :m] = OO
    b = np.empty(p)
    b[:m] = Or

    def rss(value: float) -> float:
        KB, BB = pieces(np.array([value], float))
        KB, BB = KB[0], BB[0]
        if not every:
            KB, BB = KB[:, act], BB[act][:, act]
        G[:m, m:] = KB[:m]
        G[m:, :m] = KB[:m].T
        G[m:, m:] = BB
        b[m:] = KB[m]
        z = solve(G, b)
        return max(rr - 2.0 * float(b @ z) + float(z @ (G @ z)), 0.0)

    def many(values: ArrayLike) -> Array:
        """``rss`` at every value of an array, the small solves done as one stack."""
        vals = np.asarray(values, float).reshape(-1)
        KB, BB = pieces(vals)
        if not every:
            KB, BB = KB[:, :, act], BB[:, act][:, :, act]
        Gs = np.empty((vals.size, p, p))
        Gs[:, :m, :m] = OO
        Gs[:, :m, m:] = KB[:, :m]
        Gs[:, m:, :m] = KB[:, :m].transpose(0, 2, 1)
        Gs[:, m:, m:] = BB
        bs = np.empty((vals.size, p))
        bs[:, :m] = Or
        bs[:, m:] = KB[:, m]
        z = pinv_solve_many(Gs, bs)
        quad = np.einsum("ni,nij,nj->n", z, Gs, z)
        return np.maximum(rr - 2.0 * np.einsum("ni,ni->n", bs, z) + quad, 0.0)

    return Line(rss, many)
