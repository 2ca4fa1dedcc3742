"""Stability of a periodic harmonic-balance solution by Hill's method (Floquet exponents).

A perturbation ``p(t) = e^{s t} u(tau)`` of the periodic motion, ``u`` in the same Fourier
basis, obeys the linearized balance (the links' slopes ``Kx``, ``Kv`` sampled along the
periodic motion, ``structure.harmonic.solve``)::

    s^2 (M (x) I) u + s (2 w M (x) D + Cv) u + J u = 0,      J = w^2 M (x) D^2 + Kx + w Cv (I (x) D)

a quadratic eigenproblem of size ``n_dof (2H + 1)`` (Hill's matrices; von Groll & Ewins 2001,
Lazarus & Thomas 2010).  Each Floquet exponent appears with copies shifted by ``i k w``;
the ``2 n_dof`` exponents kept are those with the smallest ``|Im s|`` (the copies whose
eigenvectors are dominated by the low harmonics).  The motion is asymptotically stable when
every kept exponent has ``Re s < 0``; a free base's rigid-body exponents (``s = 0``, a
neutral drift of the whole chain) are left out.
"""

from __future__ import annotations

import numpy as np
import scipy.linalg
from numpy.typing import NDArray

from structure.harmonic.solve import Evaluation, Problem

Array = NDArray[np.float64]
#: an exponent with Re s above this fraction of w counts as unstable (rounding of the eigensolver)
UNSTABLE_TOL = 1e-7
#: |s| below this fraction of w is a rigid-body exponent of a free base
RIGID_TOL = 1e-7


def floquet_exponents(pb: Problem, ev: Evaluation, w: float) -> NDArray[np.complex128]:
    """The ``2 n_dof`` Floquet exponents [1/s] of a solution (module notes).

    Parameters
    ----------
    pb : Problem
    ev : Evaluation   from ``solve.evaluate_point(.., hill=True)`` at the solution
    w : float  [rad/s]
    """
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


def is_stable(pb: Problem, exponents: NDArray[np.complex128], w: float) -> bool:
    """True when every exponent (rigid-body ones left out) has ``Re s < 0`` (module notes)."""
    s = np.asarray(exponents)
    if pb.free:
        s = s[np.abs(s) > RIGID_TOL * w]
    return bool(np.all(s.real < UNSTABLE_TOL * w))
