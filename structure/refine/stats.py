"""Error measures of a simulated response: RMSE, NRMSE, and the effective sample size.

NRMSE, everywhere in forcestate, is the RMS of the simulation error over the RMS of the
measured signal (not about its mean: an offset the model misses is error, not signal)::

    nrmse = rms(sim - meas) / rms(meas)

Examples
--------
>>> import numpy as np
>>> x = np.sin(np.linspace(0.0, 6.0, 50))
>>> round(nrmse(1.1 * x, x), 6)
0.1
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from joints.errors import InputError


def rmse(sim: ArrayLike, meas: ArrayLike) -> float:
    """``rms(sim - meas)`` [unit of the signal] over every sample (and node)."""
    s, m = np.asarray(sim, float), np.asarray(meas, float)
    if s.shape != m.shape:
        raise InputError(f"rmse: simulated {s.shape} and measured {m.shape} differ in shape")
    return float(np.sqrt(np.mean((s - m) ** 2)))


def nrmse(sim: ArrayLike, meas: ArrayLike) -> float:
    """``rms(sim - meas) / rms(meas)`` [-] (the module's definition)."""
    m = np.asarray(meas, float)
    scale = float(np.sqrt(np.mean(m * m)))
    if not scale > 0:
        raise InputError("nrmse: the measured signal is zero")
    return rmse(sim, meas) / scale


def correlation_time(e: ArrayLike, max_lag: int | None = None) -> float:
    """Integrated autocorrelation time of a residual [samples], ``tau = 1 + 2 sum rho_k``.

    The sum runs over the lags up to the first where the autocorrelation ``rho_k`` stops
    being positive (the initial positive sequence), so that noise in the tail is not summed.
    White noise gives 1; a residual smoothed over ``L`` samples about ``L``.

    Parameters
    ----------
    e : array (n,)   residual
    max_lag : int, optional   largest lag considered (default ``n // 4``)
    """
    x = np.asarray(e, float).ravel()
    x = x - x.mean()
    n = x.size
    if n < 4 or not np.any(x):
        return 1.0
    m = 1 << (2 * n - 1).bit_length()
    spec = np.fft.rfft(x, m)
    acf = np.fft.irfft(spec * np.conj(spec), m)[:n]
    acf /= acf[0]
    lim = min(n // 4 if max_lag is None else int(max_lag), n - 1)
    tau = 1.0
    for k in range(1, lim + 1):
        if acf[k] <= 0.0:
            break
        tau += 2.0 * acf[k]
    return float(max(tau, 1.0))


def effective_samples(e: ArrayLike, max_lag: int | None = None) -> float:
    """``n / tau``: the number of independent samples a correlated residual is worth."""
    n = np.asarray(e).size
    return max(1.0, n / correlation_time(e, max_lag))

