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


def _omega_max(pb: Problem) -> float:
    lam = np.linalg.eigvals(pb.K_lin / pb.m[:, None])
    return float(np.sqrt(max(np.max(np.abs(lam)), 1e-300)))


def floquet_multipliers(pb: Problem, Q: Array, w: float) -> NDArray[np.inexact[Any]] | None:
    """The ``2 n_dof`` Floquet multipliers (module notes); None for laws with memory.

    A real array when every multiplier is real (``numpy.linalg.eigvals``), else complex.
    """
    kxs, kvs = link_slopes(pb, Q, w)
    if any(k.ndim != 1 for k in (*kxs, *kvs)):
        return None
    kx, kv = np.array(kxs), np.array(kvs)            # (N, Nt)
    Bm = incidence(pb)
    nd, nt = pb.n_dof, pb.basis.n_time
    K = np.einsum("jn,ja,jb->nab", kx, Bm, Bm)
    C = np.einsum("jn,ja,jb->nab", kv, Bm, Bm)
    A = np.zeros((nt + 1, 2 * nd, 2 * nd))
    A[:nt, :nd, nd:] = np.eye(nd)
    A[:nt, nd:, :nd] = -K / pb.m[None, :, None]
    A[:nt, nd:, nd:] = -C / pb.m[None, :, None]
    A[nt] = A[0]
    T = 2.0 * math.pi / w
    dt = T / nt
    # the fastest rate of the perturbation: the stiffness and the damping along the orbit
    rate = max(_omega_max(pb), float(np.max(np.abs(A[:, nd:, nd:]).sum(axis=2))),
               float(np.sqrt(np.max(np.abs(A[:, nd:, :nd]).sum(axis=2)))))
    Phi = np.eye(2 * nd)
    if nt % 2 == 0 and rate * 2 * dt <= OMEGA_H:
        # steps of two sample intervals, the sample between them as the midpoint
        h = 2 * dt
        for n in range(0, nt, 2):
            a, am, b = A[n], A[n + 1], A[n + 2]
            k1 = a @ Phi
            k2 = am @ (Phi + 0.5 * h * k1)
            k3 = am @ (Phi + 0.5 * h * k2)
            k4 = b @ (Phi + h * k3)
            Phi = Phi + (h / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
        return np.linalg.eigvals(Phi)
    m = max(1, math.ceil(rate * dt / OMEGA_H))
    h = dt / m
    for n in range(nt):
        A0, A1 = A[n], A[n + 1]
        for i in range(m):
            a = A0 + (A1 - A0) * (i / m)
            am = A0 + (A1 - A0) * ((i + 0.5) / m)
            b = A0 + (A1 - A0) * ((i + 1) / m)
            k1 = a @ Phi
            k2 = am @ (Phi + 0.5 * h * k1)
            k3 = am @ (Phi + 0.5 * h * k2)
            k4 = b @ (Phi + h * k3)
            Phi = Phi + (h / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
    return np.linalg.eigvals(Phi)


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


def stability(pb: Problem, Q: Array, w: float, F: float, method: str = "auto"
              ) -> tuple[bool, NDArray[np.complex128]]:
    """(stable, Floquet exponents [1/s]) of a solution by ``"floquet"``, ``"hill"`` or ``"auto"``.

    ``"auto"`` takes Hill's method for small problems (``2 n_dof (2H+1) <= HILL_MAX``), where
    it is cheap and consistent with the truncated balance (its fold is the harmonic
    balance's own fold, also at one harmonic), and the Floquet multipliers otherwise.
    """
    from structure.harmonic.solve import evaluate_point

    if method == "auto":
        method = "hill" if 2 * pb.n_unknowns <= HILL_MAX else "floquet"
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
