"""Stability of a periodic harmonic-balance solution: Floquet multipliers, or Hill's method.

A perturbation ``p`` of the periodic motion obeys the linear periodic system
``M p'' + C(t) p' + K(t) p = 0``, ``K(t) = sum_j kx_j(t) b_j b_j'``, ``C(t)`` likewise with
``kv_j``, the links' slopes sampled along the periodic motion (``solve.link_slopes``).

**Floquet multipliers** (default, :func:`floquet_multipliers`): the monodromy matrix
``Phi(T)`` of ``y' = A(t) y``, ``A = [[0, I], [-M^-1 K, -M^-1 C]]``, integrated over one period
by classical RK4 over steps of two sample intervals (the sample between them the midpoint),
or, where that step is too long, with ``A`` linear between the AFT samples and enough
sub-steps per sample interval that ``omega_max h <= 1`` (``omega_max`` from the tangent
stiffness): the motion is
asymptotically stable when every multiplier lies inside the unit circle.  This costs a few
hundred small matrix products, against an eigenproblem of size ``2 n_dof (2H + 1)`` for
Hill's method, so it is what the continuation uses at every point.

**Hill's method** (:func:`hill_exponents`): ``p = e^{s t} u(tau)`` with ``u`` in the Fourier basis::

    s^2 (M (x) I) u + s (2 w M (x) D + Cv) u + J u = 0,      J = w^2 M (x) D^2 + Kx + w Cv (I (x) D)

a quadratic eigenproblem (von Groll & Ewins 2001); of the copies ``s + i k w`` the ``2 n_dof``
with the smallest ``|Im s|`` are kept (Lazarus & Thomas 2010); stable when all have
``Re s < 0``.  It is also the method for laws with memory, whose sensitivities are full
``(Nt, Nt)`` matrices (``structure.harmonic.aft``) and have no local-in-time form.

A free base adds the rigid-body multipliers ``mu = 1`` (exponents ``s = 0``), a neutral drift
of the whole chain: the two nearest 1 (nearest 0) are left out.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import scipy.linalg
from numpy.typing import NDArray

from joints.errors import InputError
from structure.harmonic.solve import Evaluation, Problem, incidence, link_slopes

Array = NDArray[np.float64]
#: a multiplier with |mu| above 1 + this counts as unstable (integration and rounding error)
MULTIPLIER_TOL = 1e-6
#: an exponent with Re s above this fraction of w counts as unstable
UNSTABLE_TOL = 1e-7
#: largest Hill eigenproblem of stability(method="auto")
HILL_MAX = 120
#: largest omega_max h of the monodromy's RK4
OMEGA_H = 1.0
#: RK4 steps of the monodromy formed at once
MONODROMY_CHUNK = 32


def _omega_max(pb: Problem) -> float:
    lam = np.linalg.eigvals(pb.K_lin / pb.m[:, None])
    return float(np.sqrt(max(np.max(np.abs(lam)), 1e-300)))


class _Chain:
    """``A(t) X`` for ``A = [[0, I], [-M^-1 K, -M^-1 C]]``, ``K = Bm' diag(kx) Bm``, batched.

    A batch of ``n`` matrices ``X`` is held as (2d, n, 2d) so that the incidence products
    are two matrix products over the whole batch: ``M^-1 K X_top = (Bm' / m) (kx * (Bm X_top))``.
    """

    def __init__(self, pb: Problem) -> None:
        self.Bm = incidence(pb)                              # (N, d)
        self.BtM = self.Bm.T / pb.m[:, None]                 # (d, N)
        self.d = pb.n_dof

    def apply(self, kx: Array, kv: Array, X: Array) -> Array:
        """``A X`` for slopes ``kx``, ``kv`` (N, n) and ``X`` (2d, n, 2d)."""
        d = self.d
        n, c = X.shape[1], X.shape[2]
        top = X[:d].reshape(d, n * c)
        bot = X[d:].reshape(d, n * c)
        fk = (self.Bm @ top).reshape(-1, n, c) * kx[:, :, None]
        fc = (self.Bm @ bot).reshape(-1, n, c) * kv[:, :, None]
        acc = -(self.BtM @ (fk + fc).reshape(-1, n * c))
        return np.concatenate([X[d:], acc.reshape(d, n, c)], axis=0)

    def propagators(self, ka: tuple[Array, Array], km: tuple[Array, Array],
                    kb: tuple[Array, Array], h: float) -> Array:
        """One classical RK4 step of ``Phi' = A(t) Phi`` from ``Phi = I``, for every step at once.

        ``ka``, ``km``, ``kb``: the slopes ``(kx, kv)`` (N, n) at the start, middle and end of
        each of ``n`` steps.  The step maps ``Phi`` to ``S Phi`` (RK4 is linear in ``Phi``),
        so that integrating step after step is the product of the ``S``, returned (n, 2d, 2d).
        """
        n, d2 = ka[0].shape[1], 2 * self.d
        eye = np.broadcast_to(np.eye(d2)[:, None, :], (d2, n, d2))
        k1 = self.apply(*ka, eye)
        k2 = self.apply(*km, eye + (0.5 * h) * k1)
        k3 = self.apply(*km, eye + (0.5 * h) * k2)
        k4 = self.apply(*kb, eye + h * k3)
        S = eye + (h / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
        return np.ascontiguousarray(S.transpose(1, 0, 2))

    def monodromy(self, ka: tuple[Array, Array], km: tuple[Array, Array],
                  kb: tuple[Array, Array], h: float) -> Array:
        """The product of the :meth:`propagators` of all steps in order, formed
        ``MONODROMY_CHUNK`` steps at a time (small working arrays that stay in cache)."""
        n = ka[0].shape[1]
        out = None
        for s in range(0, n, MONODROMY_CHUNK):
            sl = slice(s, min(s + MONODROMY_CHUNK, n))
            S = self.propagators((ka[0][:, sl], ka[1][:, sl]), (km[0][:, sl], km[1][:, sl]),
                                 (kb[0][:, sl], kb[1][:, sl]), h)
            P = _ordered_product(S)
            out = P if out is None else P @ out
        assert out is not None
        return out


def _ordered_product(S: Array) -> Array:
    """``S[n-1] @ .. @ S[1] @ S[0]`` by pairwise (tree) products."""
    while S.shape[0] > 1:
        if S.shape[0] % 2:
            S = np.concatenate([S, np.eye(S.shape[-1])[None]])
        S = S[1::2] @ S[0::2]
    return S[0]


def floquet_multipliers(pb: Problem, Q: Array, w: float) -> NDArray[np.inexact[Any]] | None:
    """The ``2 n_dof`` Floquet multipliers (module notes); None for laws with memory.

    A real array when every multiplier is real (``numpy.linalg.eigvals``), else complex.

    The RK4 steps are independent linear maps ``Phi -> S_n Phi``: all ``S_n`` are formed at
    once (batched products) and multiplied in order, the same arithmetic as stepping.
    """
    kxs, kvs = link_slopes(pb, Q, w)
    if any(k.ndim != 1 for k in (*kxs, *kvs)):
        return None
    nt = pb.basis.n_time
    kx, kv = np.array(kxs), np.array(kvs)            # (N, Nt)
    kx = np.concatenate([kx, kx[:, :1]], axis=1)     # the sample after the last = the first
    kv = np.concatenate([kv, kv[:, :1]], axis=1)
    ch = _Chain(pb)
    T = 2.0 * math.pi / w
    dt = T / nt
    # the fastest rate of the perturbation: the stiffness and the damping along the orbit
    # (row sums of |M^-1 K| and |M^-1 C|: |Bm'| diag(|k|) |Bm| / m)
    aB = np.abs(ch.Bm)
    rows_k = (np.abs(ch.BtM) @ (np.abs(kx) * aB.sum(axis=1)[:, None]))
    rows_c = (np.abs(ch.BtM) @ (np.abs(kv) * aB.sum(axis=1)[:, None]))
    rate = max(_omega_max(pb), float(np.max(rows_c)), float(np.sqrt(np.max(rows_k))))
    if nt % 2 == 0 and rate * 2 * dt <= OMEGA_H:
        # steps of two sample intervals, the sample between them as the midpoint
        return np.linalg.eigvals(ch.monodromy(
            (kx[:, 0:nt:2], kv[:, 0:nt:2]), (kx[:, 1:nt:2], kv[:, 1:nt:2]),
            (kx[:, 2:nt + 1:2], kv[:, 2:nt + 1:2]), 2 * dt))
    # slopes linear between the samples, m RK4 steps per sample interval
    m = max(1, math.ceil(rate * dt / OMEGA_H))
    h = dt / m

    def at(k: Array, c: Array) -> Array:
        k0, dk = k[:, :nt, None], (k[:, 1:] - k[:, :nt])[:, :, None]
        return (k0 + dk * c[None, None, :]).reshape(k.shape[0], -1)

    start, mid, end = (np.arange(m) / m, (np.arange(m) + 0.5) / m, (np.arange(m) + 1.0) / m)
    return np.linalg.eigvals(ch.monodromy((at(kx, start), at(kv, start)),
                                          (at(kx, mid), at(kv, mid)), (at(kx, end), at(kv, end)), h))


def hill_exponents(pb: Problem, ev: Evaluation, w: float) -> NDArray[np.complex128]:
    """The ``2 n_dof`` Floquet exponents [1/s] by Hill's method (module notes).

    Parameters
    ----------
    pb : Problem
    ev : Evaluation   from ``solve.evaluate_point(.., hill=True)`` at the solution
    w : float  [rad/s]
    """
    if ev.Kx is None or ev.Kv is None:
        raise InputError("hill_exponents: the evaluation has no Kx, Kv (evaluate with hill=True)")
    b = pb.basis
    nc, nd = b.n_coeff, pb.n_dof
    Dk = np.kron(np.eye(nd), b.D)
    J = np.kron(np.diag(pb.m), w * w * b.D @ b.D) + ev.Kx + w * ev.Kv @ Dk
    A1 = np.kron(np.diag(pb.m), 2.0 * w * b.D) + ev.Kv
    minv = np.repeat(1.0 / pb.m, nc)
    nu = nd * nc
    S = np.zeros((2 * nu, 2 * nu))
    S[:nu, nu:] = np.eye(nu)
    S[nu:, :nu] = -minv[:, None] * J
    S[nu:, nu:] = -minv[:, None] * A1
    lam = scipy.linalg.eigvals(S, overwrite_a=True, check_finite=False)
    keep = np.argsort(np.abs(lam.imag), kind="stable")[:2 * nd]
    return lam[keep]


def stable_multipliers(pb: Problem, mu: NDArray[np.inexact[Any]]) -> bool:
    """True when every multiplier (a free base's two rigid-body ones left out) has ``|mu| < 1``."""
    mu = np.asarray(mu)
    if pb.free:
        mu = mu[np.argsort(np.abs(mu - 1.0))[2:]]
    return bool(np.all(np.abs(mu) < 1.0 + MULTIPLIER_TOL))


def stable_exponents(pb: Problem, s: NDArray[np.complex128], w: float) -> bool:
    """True when every exponent (a free base's two rigid-body ones left out) has ``Re s < 0``."""
    s = np.asarray(s)
    if pb.free:
        s = s[np.argsort(np.abs(s))[2:]]
    return bool(np.all(s.real < UNSTABLE_TOL * w))


def resolve(pb: Problem, method: str) -> str:
    """The method ``"auto"`` stands for on this problem: "hill" or "floquet" (:func:`stability`)."""
    if method == "auto":
        return "hill" if 2 * pb.n_unknowns <= HILL_MAX else "floquet"
    return method


def spectral_radius(pb: Problem, s: NDArray[np.complex128], w: float) -> float:
    """Largest ``|mu| = exp(Re s T)`` of the exponents ``s`` [1/s], a free base's two rigid-body
    ones left out (NaN exponents, of a law whose stability is unknown, ignored)."""
    s = np.asarray(s)
    s = s[np.isfinite(s)]
    if pb.free:
        s = s[np.argsort(np.abs(s))[2:]]
    if s.size == 0:
        return float("nan")
    with np.errstate(over="ignore"):
        return float(np.max(np.exp(s.real * 2.0 * math.pi / w)))


def stability(pb: Problem, Q: Array, w: float, F: float, method: str = "auto"
              ) -> tuple[bool, NDArray[np.complex128]]:
    """(stable, Floquet exponents [1/s]) of a solution by ``"floquet"``, ``"hill"`` or ``"auto"``.

    ``"auto"`` takes Hill's method for small problems (``2 n_dof (2H+1) <= HILL_MAX``), where
    it is cheap and consistent with the truncated balance (its fold is the harmonic
    balance's own fold, also at one harmonic), and the Floquet multipliers otherwise.
    """
    from structure.harmonic.solve import evaluate_point

    method = resolve(pb, method)
    if method == "floquet":
        mu = floquet_multipliers(pb, Q, w)
        if mu is not None:
            T = 2.0 * math.pi / w
            with np.errstate(divide="ignore"):
                s = np.log(mu.astype(complex)) / T
            return stable_multipliers(pb, mu), s
    ev = evaluate_point(pb, Q, w, F, hill=True)
    s = hill_exponents(pb, ev, w)
    return stable_exponents(pb, s, w), s
