"""Held-out least squares over contiguous time blocks, from the blocks' sums.

Both the choice of terms (:mod:`joints.identify.select`, ``--terms auto``) and the effect
library (:mod:`joints.effects.library`, ``discover``) score a linear least-squares model
``y ~ X b`` by cross-validation over ``K`` contiguous time blocks: each block is predicted by
the coefficients fitted to the other blocks.  Neighbouring samples of a record are
correlated, so whole stretches are held out, never scattered samples.

Nothing is refitted on the raw samples.  Per block ``b`` the sufficient statistics

    G_b = X_b' X_b,   g_b = X_b' y_b,   yy_b = y_b' y_b

give the coefficients fitted without block ``b``, ``c_b = (G - G_b)^+ (g - g_b)`` (``G``, ``g``
the sums over the blocks), and its held-out sum of squares
``S_b = yy_b - 2 c_b' g_b + c_b' G_b c_b``: a model costs ``K`` solves of a ``p x p`` system
once its block sums are formed, and a model that adds columns ``C`` to known ones needs only
the blocks' ``X' C``, ``C' C`` and ``C' y`` (:meth:`BlockGram.extended`).  The columns are
scaled to unit rms first, so that the pseudo-inverse cut-off (``RCOND``) is relative to
comparable columns.

When the held-out residual is below ``CANCEL`` of ``y`` (a model that fits to rounding), the
sums cancel; :meth:`BlockGram.residual` then computes the held-out residual from the samples.

Examples
--------
>>> import numpy as np
>>> t = np.arange(400) * 1e-2
>>> X = np.column_stack([np.sin(t), np.cos(3 * t)])
>>> y = X @ [2.0, -1.0] + 0.01 * np.random.default_rng(0).normal(size=t.size)
>>> gram = BlockGram.of(X, y, block_spans(t, 4))
>>> r = gram.residual(X, y)
>>> bool(abs(gram.sse() - float(r @ r)) < 1e-9)
True
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

Array = NDArray[np.float64]

#: relative singular-value cut-off of the block solves (of the unit-rms columns)
RCOND = 1e-11
#: below this share of ``sum y^2`` the held-out sum of squares is recomputed from samples
CANCEL = 1e-9


def block_spans(t: Array, folds: int) -> tuple[slice, ...]:
    """``folds`` contiguous blocks of equal duration of increasing sample times ``t`` [s]."""
    t = np.asarray(t, dtype=float)
    span = t[-1] - t[0]
    blocks = np.minimum(((t - t[0]) / span * folds).astype(np.intp), folds - 1)
    starts = np.searchsorted(blocks, np.arange(folds + 1))
    return tuple(slice(int(starts[b]), int(starts[b + 1])) for b in range(folds))


def column_scale(X: Array) -> Array:
    """Root mean square of each column (1 for an all-zero column)."""
    s = np.sqrt(np.mean(X * X, axis=0)) if X.shape[1] else np.zeros(0)
    return np.where(s > 0, s, 1.0)


def solve(G: Array, g: Array) -> Array:
    """Least-squares solution of ``G c = g`` (pseudo-inverse cut at ``RCOND``)."""
    if G.shape[0] == 0:
        return np.zeros(0)
    return np.asarray(np.linalg.lstsq(G, g, rcond=RCOND)[0], dtype=float)


@dataclass(frozen=True, eq=False)
class BlockGram:
    """Per-block sums of the unit-rms columns ``Xs = X / scale`` and of ``y``.

    Parameters
    ----------
    G : ndarray (K, p, p)   ``Xs_b' Xs_b``
    g : ndarray (K, p)      ``Xs_b' y_b``
    yy : ndarray (K,)       ``y_b' y_b``  [N^2]
    scale : ndarray (p,)    column rms [units of each column]
    spans : tuple of slice  the blocks
    """

    G: Array
    g: Array
    yy: Array
    scale: Array
    spans: tuple[slice, ...]

    @classmethod
    def of(cls, X: Array, y: Array, spans: Sequence[slice],
           scale: Array | None = None) -> BlockGram:
        """The block sums of columns ``X`` (n, p) and target ``y`` (n,)."""
        sc = column_scale(X) if scale is None else scale
        Xs = X / sc
        K, p = len(spans), X.shape[1]
        G = np.zeros((K, p, p))
        g = np.zeros((K, p))
        for b, rows in enumerate(spans):
            Xb = Xs[rows]
            G[b] = Xb.T @ Xb
            g[b] = Xb.T @ y[rows]
        yy = np.array([y[sl] @ y[sl] for sl in spans])
        return cls(G, g, yy, sc, tuple(spans))

    @property
    def p(self) -> int:
        """Number of columns."""
        return int(self.G.shape[1])

    def extended(self, Xs: Array, C: Array, y: Array) -> BlockGram:
        """These sums with columns ``C`` (n, q) appended; ``Xs`` are the present columns
        already scaled (``X / scale``): only the cross terms are formed."""
        sc = column_scale(C)
        Cs = C / sc
        K, p0, pc = self.G.shape[0], self.p, Cs.shape[1]
        G = np.zeros((K, p0 + pc, p0 + pc))
        g = np.zeros((K, p0 + pc))
        for b, sl in enumerate(self.spans):
            Cb = Cs[sl]
            G[b, :p0, :p0] = self.G[b]
            G[b, :p0, p0:] = Xs[sl].T @ Cb
            G[b, p0:, :p0] = G[b, :p0, p0:].T
            G[b, p0:, p0:] = Cb.T @ Cb
            g[b, :p0] = self.g[b]
            g[b, p0:] = Cb.T @ y[sl]
        return BlockGram(G, g, self.yy, np.concatenate([self.scale, sc]), self.spans)

    def subset(self, keep: Array) -> BlockGram:
        """The sums of the columns ``keep`` (boolean or index array) only."""
        idx = np.flatnonzero(keep) if np.asarray(keep).dtype == bool else np.asarray(keep)
        return BlockGram(self.G[:, idx][:, :, idx], self.g[:, idx], self.yy, self.scale[idx],
                         self.spans)

    def fold_coefs(self) -> Array:
        """(K, p) coefficients of the unit-rms columns fitted without each block."""
        Gt, gt = self.G.sum(0), self.g.sum(0)
        return np.array([solve(Gt - self.G[b], gt - self.g[b])
                         for b in range(self.G.shape[0])]).reshape(self.G.shape[0], self.p)

    def coef(self) -> Array:
        """(p,) coefficients of the columns (in their own units) fitted to every block."""
        return solve(self.G.sum(0), self.g.sum(0)) / self.scale

    def sse(self, coefs: Array | None = None) -> float:
        """Held-out sum of squares from the sums [N^2] (``coefs``: :meth:`fold_coefs`)."""
        cs = self.fold_coefs() if coefs is None else coefs
        out = 0.0
        for b in range(self.G.shape[0]):
            c = cs[b]
            out += max(0.0, float(self.yy[b] - 2.0 * c @ self.g[b] + c @ self.G[b] @ c))
        return out

    def residual(self, X: Array, y: Array, coefs: Array | None = None) -> Array:
        """Held-out residual of every sample [N]: each block predicted without itself
        (``X`` the unscaled columns the sums were formed of)."""
        cs = self.fold_coefs() if coefs is None else coefs
        Xs = X / self.scale
        out = np.empty_like(y)
        for b, rows in enumerate(self.spans):
            out[rows] = y[rows] - Xs[rows] @ cs[b]
        return out

    def cancels(self, sse: float) -> bool:
        """True when ``sse`` is too small beside ``sum y^2`` to be trusted from the sums."""
        return sse < CANCEL * float(self.yy.sum())
