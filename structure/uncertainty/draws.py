"""Seeded draws of a boom's joint parameters from their covariance (correlated across terms).

``theta_s = theta_hat + L z_s``, ``z_s ~ N(0, I)``, with ``L = V sqrt(W)`` from the
eigen-decomposition ``cov = V W V^T`` (a positive semi-definite covariance -- a parameter
with no uncertainty, or two exactly correlated ones -- has no Cholesky factor).

Examples
--------
>>> import numpy as np
>>> cov = np.array([[4.0, 1.8], [1.8, 1.0]])
>>> th = draw(np.zeros(2), cov, 20000, seed=1)
>>> np.round(np.cov(th.T), 1).tolist()
[[4.0, 1.8], [1.8, 1.0]]
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from joints.errors import InputError

Array = NDArray[np.float64]


def draw(mean: ArrayLike, cov: ArrayLike, n: int,
         seed: int | np.random.Generator | None = None) -> Array:
    """``n`` draws from ``N(mean, cov)``, shaped ``(n, p)``.

    Parameters
    ----------
    mean : array (p,)  [SI units]
    cov : array (p, p)   symmetric positive semi-definite
    n : int   number of draws (>= 1)
    seed : int or numpy.random.Generator   the only source of randomness

    Raises
    ------
    InputError
        On shapes that do not match, ``n < 1``, or a covariance with a clearly negative
        eigenvalue.
    """
    mu = np.asarray(mean, float)
    C = np.asarray(cov, float)
    p = mu.size
    if mu.shape != (p,) or C.shape != (p, p):
        raise InputError(f"draw: mean (p,) and cov (p, p) needed, got {mu.shape} and {C.shape}")
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 1:
        raise InputError(f"draw: n must be an integer >= 1, got {n!r}")
    rng = seed if isinstance(seed, np.random.Generator) else np.random.default_rng(seed)
    if p == 0:
        return np.zeros((int(n), 0))
    # scale to a correlation-like matrix first: parameters differ by 10 orders of magnitude
    d = np.sqrt(np.clip(np.diag(C), 0.0, None))
    ds = np.where(d > 0, d, 1.0)
    R = 0.5 * (C + C.T) / np.outer(ds, ds)
    w, V = np.linalg.eigh(R)
    if w[0] < -1e-8 * max(w[-1], 1e-300):
        raise InputError(f"draw: the covariance is not positive semi-definite (eigenvalue "
                         f"{w[0]:.3g} of the correlation matrix)")
    L = (V * np.sqrt(np.clip(w, 0.0, None))) * ds[:, None]
    z = rng.standard_normal((int(n), p))
    return mu + z @ L.T
