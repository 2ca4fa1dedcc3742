"""Derived motion channels without phase error: differentiation, integration, drift removal.

The force-state map needs ``x``, ``v`` and ``a`` at the same instants (paper Eq. 3), so every
operation here is zero-phase: a derived channel is never delayed against the one it came from.

Differentiation -- :func:`differentiate`, method ``"savgol"`` (default)
    A symmetric Savitzky-Golay stencil (local least-squares polynomial of order ``p`` over
    ``w`` samples, its derivative at the centre).  The stencil is odd (first derivative) or
    even (second) about the centre, so its frequency response is exactly ``(j w)^d R(w)`` with
    ``R`` real: the phase error is zero and the delay exactly zero.  The amplitude error
    ``|R - 1|`` grows with frequency; :func:`savgol_design` picks, among ``p = 2 .. 8``, the
    stencil of least white-noise gain whose amplitude error stays below ``tol`` up to the
    bandwidth ``f_max`` (default ``fs / 10``, ``tol = 1e-3``: first derivative ``p = 8``,
    ``w = 11``).  On a sine at ``f <= f_max`` the error is below ``tol`` of the amplitude away
    from the ends; within ``w // 2`` samples of an end the polynomial of the end window is
    differentiated instead (still accurate for smooth data, no longer symmetric).
    Method ``"periodic"``: FFT differentiation, exact for a band-limited record that holds a
    whole number of periods (a multisine measured over full periods).  Method ``"fir"``: a
    designed zero-phase FIR accurate up to 0.8 of Nyquist
    (:mod:`joints.measure.differentiators`, which also estimates a record's band and
    chooses among the three for :func:`complete`).

Integration -- :func:`integrate`, method ``"spectral"`` (default)
    The integral is computed exactly in the frequency domain (even extension of the record, so
    there is no end jump: a DCT-II to a DST-II), then the drift is handled as the
    accelerometer's is in practice: a least-squares polynomial of degree ``degree`` (default
    2: an offset and slope of the input integrate to a quadratic) is removed, and the result
    is high-passed at ``f_low`` by a real, hence zero-phase, weight (0 below ``f_low / 2``,
    raised cosine to 1 at ``f_low``) applied to the record tapered over ``2 / f_low`` at each
    end (then un-tapered), so drift cannot grow.  Content below ``f_low`` is lost, including
    the mean (a static offset of ``x``).
    Error on a 20 Hz sine sampled at 5 kHz, 60 cycles, ``f_low = 5 Hz`` (measured, farther
    than ``1 / f_low`` from the ends): velocity 2.1e-4 of its amplitude, displacement 1.4e-3;
    with an added drift of 1 % of the amplitude (offset, slope, and a 0.3 s exponential
    warm-up of twice the offset) 1.4e-3 and 4.6e-3.  Nearer the ends the error grows to tens
    of percent (:func:`integration_margin` samples; :func:`complete` trims them).
    Method ``"periodic"``: FFT division by ``j w``, exact for periodic records.

Drift -- :func:`estimate_drift`, :func:`remove_drift`
    The paper removed the secular drift of its piezoresistive accelerometer in
    post-processing.  The drift is the slow part of ``a - d^2x/dt^2`` (or ``a - dv/dt``; or of
    ``a`` itself when no other motion channel exists): a least-squares line plus a zero-phase
    low-pass below ``f_cut`` (default a quarter of the dominant frequency) of the rest.
    Real slow motion appears in both ``a`` and ``d^2x/dt^2`` and cancels; only the
    instrument's drift remains.  Measured on an 11 Hz sine, 30 s at 2 kHz, 0.5 % noise on
    ``a`` and ``x``, a drift of offset + slope + 4 s exponential warm-up (0.05 to 0.16 m/s^2
    on an amplitude of 9.6 m/s^2): drift error below 0.014 m/s^2 everywhere, 0.006 m/s^2
    inside; with no reference channel (``slow(a)``, tapered ends) 0.13 m/s^2 at the ends.

Examples
--------
>>> import numpy as np
>>> dt = 1e-3
>>> t = np.arange(2000) * dt
>>> x = np.sin(2 * np.pi * 5.0 * t)
>>> v = differentiate(x, dt)
>>> err = np.abs(v - 2 * np.pi * 5.0 * np.cos(2 * np.pi * 5.0 * t))[20:-20].max()
>>> bool(err < 1e-3 * 2 * np.pi * 5.0)
True
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from typing import Any, TypeVar, cast

import numpy as np
from numpy.typing import ArrayLike, NDArray

from joints.errors import InputError
from joints.io.record import BoomRecord, Record

Array = NDArray[np.float64]
R = TypeVar("R", Record, BoomRecord)

#: Polynomial orders :func:`savgol_design` chooses from (higher orders gain a little noise
#: rejection inside but amplify noise at the record ends, where the end window's
#: polynomial is differentiated).
SAVGOL_ORDERS = (2, 4, 6, 8)
#: Largest stencil considered [samples]; wider ones only matter far below ``fs / 100``.
SAVGOL_MAX_WINDOW = 4001
#: Relative spread of the sample interval accepted as uniform (timestamps rounded in a file).
DT_JITTER = 1e-2


@dataclass(frozen=True)
class Stencil:
    """A zero-phase Savitzky-Golay derivative stencil.

    Parameters
    ----------
    window : int   odd number of samples
    polyorder : int   order of the local polynomial
    deriv : int   1 (velocity from displacement) or 2
    f_max : float  [Hz]   bandwidth it was designed for
    error : float   largest relative amplitude error ``|R - 1|`` on ``(0, f_max]``
    noise_gain : float  [1/s^deriv]   rms output per unit rms white input noise
    """

    window: int
    polyorder: int
    deriv: int
    f_max: float
    error: float
    noise_gain: float

    def describe(self) -> str:
        """One line for ``meta`` notes."""
        return (f"Savitzky-Golay d{self.deriv}: order {self.polyorder}, window {self.window}, "
                f"amplitude error <= {self.error:.1e} up to {self.f_max:.4g} Hz, zero phase")


def _legendre_fit_operator(positions: ArrayLike, window: int, polyorder: int, deriv: int,
                           dt: float) -> Array:
    """Rows mapping a window of samples to the derivative of its least-squares polynomial.

    Sample ``k = 0..window-1`` sits at ``s = (k - m) / m``, ``m = window // 2``; a Legendre
    basis in ``s`` keeps the normal equations well conditioned for wide windows (numpy-scaled
    monomials lose all accuracy there).  Row ``i`` gives ``d^deriv y / dt^deriv`` at sample
    position ``positions[i]``.
    """
    leg = np.polynomial.legendre
    m = window // 2
    s = (np.arange(window) - m) / m
    lv = leg.legvander(s, polyorder)
    at = (np.asarray(positions, dtype=float) - m) / m
    eye = np.eye(polyorder + 1)
    dv = np.stack([leg.legval(at, leg.legder(eye[j], deriv)) if deriv else leg.legval(at, eye[j])
                   for j in range(polyorder + 1)], axis=1)
    return dv @ np.linalg.solve(lv.T @ lv, lv.T) / (m * dt) ** deriv


@functools.lru_cache(maxsize=256)
def _savgol_centre(window: int, polyorder: int, deriv: int, dt: float) -> Array:
    """Centre coefficients ``c_k``, ``k = -m..m``: ``y^(d)[n] = sum_k c_k y[n + k]``
    (read-only: one array per design, kept for the design searches that revisit it).

    (``scipy.signal.savgol_coeffs`` fits scaled monomials by ``lstsq`` and, in scipy 1.17,
    returns wrong coefficients for wide windows of high order, e.g. 301 samples at order 8;
    hence this Legendre version.)
    """
    c = _legendre_fit_operator(np.array([window // 2]), window, polyorder, deriv, dt)[0]
    c.setflags(write=False)
    return c


def _savgol_apply(y: Array, stencil_window: int, polyorder: int, deriv: int, dt: float) -> Array:
    """Savitzky-Golay derivative along axis 0: the symmetric stencil inside, and at each end
    the derivative of the polynomial fitted to the end window (no delay anywhere)."""
    from scipy.signal import oaconvolve

    n, w = y.shape[0], stencil_window
    m = w // 2
    c = _savgol_centre(w, polyorder, deriv, dt)
    kernel = c[::-1].reshape((-1,) + (1,) * (y.ndim - 1))
    out = oaconvolve(y, kernel, mode="same", axes=0) if y.ndim > 1 else \
        oaconvolve(y, kernel, mode="same")
    head = _legendre_fit_operator(np.arange(m), w, polyorder, deriv, dt)
    tail = _legendre_fit_operator(np.arange(w - m, w), w, polyorder, deriv, dt)
    out[:m] = np.tensordot(head, y[:w], axes=(1, 0))
    out[n - m:] = np.tensordot(tail, y[n - w:], axes=(1, 0))
    return out


def _stencil_error(window: int, polyorder: int, deriv: int, dt: float, f_max: float) -> float:
    c = _savgol_centre(window, polyorder, deriv, dt)
    m = window // 2
    k = np.arange(1, m + 1) * dt
    # the error grows with frequency up to f_max on the first lobe; sample it
    om = 2 * np.pi * np.linspace(f_max / 16, f_max, 16)
    if deriv == 1:  # odd stencil: H = 2j sum_k c_k sin(w k dt), purely imaginary
        h = 2 * np.sin(np.outer(om, k)) @ c[m + 1:]
        r = h / om
    else:  # even stencil: H = c_0 + 2 sum_k c_k cos(w k dt), real
        h = c[m] + 2 * np.cos(np.outer(om, k)) @ c[m + 1:]
        r = -h / om ** 2
    return float(np.abs(r - 1).max())


def savgol_design(dt: float, f_max: float, deriv: int = 1, tol: float = 1e-3,
                  max_window: int = SAVGOL_MAX_WINDOW) -> Stencil:
    """The least-noise Savitzky-Golay stencil accurate to ``tol`` up to ``f_max``.

    The derivative stencil ``c`` gives ``y^(d)[n] = sum_k c_k y[n + k]``; its response is
    ``(j w)^d R(w)`` with ``R`` real (zero phase).  Among orders :data:`SAVGOL_ORDERS` the
    widest window with ``max |R - 1| <= tol`` on ``(0, f_max]`` is found by bisection, and the
    one of least noise gain ``sqrt(sum c_k^2)`` is returned.

    Parameters
    ----------
    dt : float  [s]   sample interval
    f_max : float  [Hz]   highest frequency to be differentiated within ``tol``
    deriv : int   1 or 2
    tol : float   relative amplitude error allowed at ``f_max``
    max_window : int   widest stencil considered (the record length, say)

    Examples
    --------
    >>> s = savgol_design(dt=1e-3, f_max=100.0)
    >>> s.polyorder, s.window, s.error <= 1e-3
    (8, 11, True)
    """
    if not (dt > 0 and math.isfinite(dt)):
        raise InputError(f"dt must be a positive sample interval [s], got {dt!r}")
    fs = 1.0 / dt
    if not (0 < f_max < fs / 2):
        raise InputError(f"f_max must be in (0, fs/2 = {fs / 2:g}) Hz, got {f_max!r}")
    if deriv not in (1, 2):
        raise InputError(f"deriv must be 1 or 2, got {deriv!r}")
    if not 0 < tol < 1:
        raise InputError(f"tol must be in (0, 1), got {tol!r}")
    return _savgol_search(float(dt), float(f_max), int(deriv), float(tol), int(max_window))


@functools.lru_cache(maxsize=64)
def _savgol_search(dt: float, f_max: float, deriv: int, tol: float, max_window: int) -> Stencil:
    """The search of :func:`savgol_design` on checked arguments (one search per design)."""
    fs = 1.0 / dt
    best: Stencil | None = None
    for p in SAVGOL_ORDERS:
        lo = p + 1 if p % 2 == 0 else p + 2  # the narrowest odd window that fits order p
        if lo > max_window or _stencil_error(lo, p, deriv, dt, f_max) > tol:
            continue
        hi = max_window if max_window % 2 else max_window - 1
        if _stencil_error(hi, p, deriv, dt, f_max) <= tol:
            lo = hi
        else:
            # invariant: lo meets tol, hi does not; both odd
            while hi - lo > 2:
                mid = (lo + hi) // 2
                mid += 1 - mid % 2
                if mid >= hi:
                    mid = hi - 2
                if _stencil_error(mid, p, deriv, dt, f_max) <= tol:
                    lo = mid
                else:
                    hi = mid
        c = _savgol_centre(lo, p, deriv, dt)
        cand = Stencil(window=lo, polyorder=p, deriv=deriv, f_max=float(f_max),
                       error=_stencil_error(lo, p, deriv, dt, f_max),
                       noise_gain=float(np.sqrt(np.sum(c * c))))
        if best is None or cand.noise_gain < best.noise_gain:
            best = cand
    if best is None:
        raise InputError(f"f_max = {f_max:g} Hz is too close to fs/2 = {fs / 2:g} Hz for a "
                         f"derivative within tol = {tol:g}; lower f_max, raise tol, or use "
                         f"method='periodic'")
    return best


def _as_series(y: ArrayLike, name: str) -> Array:
    arr = np.asarray(y, dtype=float)
    if arr.ndim not in (1, 2):
        raise InputError(f"{name} must be (n_samples,) or (n_samples, n_nodes), got shape "
                         f"{arr.shape}")
    if arr.shape[0] < 3:
        raise InputError(f"{name} needs at least 3 samples, got {arr.shape[0]}")
    if not np.isfinite(arr).all():
        raise InputError(f"{name} holds NaN or inf")
    return arr


def _check_dt(dt: float) -> float:
    if isinstance(dt, bool) or not (isinstance(dt, (int, float, np.floating)) and dt > 0
                                    and math.isfinite(dt)):
        raise InputError(f"dt must be a positive sample interval [s], got {dt!r}")
    return float(dt)


def differentiate(y: ArrayLike, dt: float, order: int = 1, *, f_max: float | None = None,
                  tol: float = 1e-3, method: str = "savgol") -> Array:
    """Zero-phase derivative ``d^order y / dt^order`` along axis 0.

    Parameters
    ----------
    y : array (n,) or (n, N)   uniformly sampled signal, time first
    dt : float  [s]   sample interval
    order : int   1 or 2
    f_max : float or None  [Hz]   bandwidth of the Savitzky-Golay stencil (default ``fs/10``)
    tol : float   its relative amplitude error allowed up to ``f_max``
    method : str   ``"savgol"`` (any record), ``"fir"`` (a designed FIR accurate to
        ``tol`` up to ``f_max``, at most 0.8 of Nyquist; default band ``0.4 fs``; see
        :mod:`joints.measure.differentiators`) or ``"periodic"`` (a whole number of periods)

    Returns
    -------
    ndarray, the shape of ``y``  [units of y / s^order]
    """
    dt = _check_dt(dt)
    arr = _as_series(y, "y")
    if order not in (1, 2):
        raise InputError(f"order must be 1 or 2, got {order!r}")
    if method == "periodic":
        return _periodic(arr, dt, order)
    if method == "fir":
        from joints.measure.differentiators import fir_design

        fir = fir_design(dt, f_max if f_max is not None else 0.4 / dt, order, tol)
        return fir.apply(arr, dt)
    if method != "savgol":
        raise InputError(f"method must be 'savgol', 'fir' or 'periodic', got {method!r}")
    stencil = savgol_design(dt, f_max if f_max is not None else 0.1 / dt, order, tol,
                            max_window=min(arr.shape[0], SAVGOL_MAX_WINDOW))
    return _savgol_apply(arr, stencil.window, stencil.polyorder, order, dt)


def _periodic(arr: Array, dt: float, power: int) -> Array:
    """Multiply the spectrum by ``(j w)^power`` (negative power: integrate; DC set to 0)."""
    n = arr.shape[0]
    spec = np.fft.rfft(arr, axis=0)
    jw = 2j * np.pi * np.fft.rfftfreq(n, dt)
    jw[0] = 1.0
    factor = jw ** power
    factor[0] = 0.0  # a derivative has no mean; an integral's constant is unknown
    if n % 2 == 0 and power % 2:
        factor[-1] = 0.0  # the Nyquist bin of an odd derivative has no defined sign
    shape = (-1,) + (1,) * (arr.ndim - 1)
    return np.fft.irfft(spec * factor.reshape(shape), n, axis=0)


def _fast_even_pad(arr: NDArray[Any], reach: int = 0) -> NDArray[Any]:
    """``arr`` extended at its end by its own mirror image to a fast transform length.

    A DCT of a length with a large prime factor (9,999,930 = 2 3^2 5 333331 ...) is an
    order of magnitude slower than one of a nearby smooth length
    (``scipy.fft.next_fast_len``).  The mirror image continues the half-sample-symmetric
    extension the DCT already implies at the end, so the padded record has no new jump; a
    filter sees a reflection point a few samples further out (within the end region that is
    less accurate anyway); at least ``reach`` samples (a filter kernel's reach, at most
    ``n - 1``) of that mirror image are kept, so that the second reflection point is out of
    the kernel's reach from the data.
    """
    from scipy import fft as sfft

    n = arr.shape[0]
    if sfft.next_fast_len(n, real=True) == n:
        return arr   # a fast length already: the exact transform
    m = sfft.next_fast_len(n + min(max(reach, 0), n - 1), real=True)
    return np.concatenate([arr, arr[n - 1:n - 1 - (m - n):-1] if m - n < n else arr[::-1]],
                          axis=0)[:m]


def _even_spectrum_apply(arr: Array, dt: float, weight_fn, single: bool = False,
                         pad: bool = True, reach: int = 0) -> Array:
    """Apply a real frequency weight to the even extension of ``arr`` (no jump at the ends).

    The half-sample-symmetric extension ``[y, y[::-1]]`` is what a DCT-II expands; its
    frequencies are ``k / (2 m dt)``, ``k = 0..m-1`` [Hz], with ``m`` the fast length the
    record is mirror-padded to (:func:`_fast_even_pad`).  The transform runs in place; with
    ``single`` in float32 (the result then carries a relative rounding of ~1e-7 of the
    signal's rms; half the memory and time).  Without ``pad`` the transform runs at the
    record's own length (exact, but slow for a length with a large prime factor).
    """
    from scipy import fft as sfft

    n = arr.shape[0]
    ext: NDArray[Any] = arr.astype(np.float32) if single else arr
    ext = _fast_even_pad(ext, reach) if pad else ext
    m = ext.shape[0]
    c = sfft.dct(ext, type=2, axis=0, overwrite_x=ext is not arr)
    shape = (-1,) + (1,) * (arr.ndim - 1)
    for k0 in range(0, m, DETREND_CHUNK):   # the weights a chunk at a time
        k1 = min(m, k0 + DETREND_CHUNK)
        c[k0:k1] *= weight_fn(np.arange(k0, k1) * (1.0 / (2 * m * dt))).reshape(shape)
    out = sfft.idct(c, type=2, axis=0, overwrite_x=True)
    return out[:n] if m > n else out


def _even_integral(arr: Array, dt: float) -> Array:
    """Exact integral of the even extension of ``arr`` with its mean dropped.

    ``y = sum c_k cos(w_k t)`` (DCT-II, ``w_k = pi k / (n dt)``, samples at ``t = (i + 1/2) dt``)
    integrates term by term to ``sum c_k sin(w_k t) / w_k``: a DST-II synthesis.  At the
    record's own length: a mirror padding to a fast length would put a second reflection
    point at the end, about which the integral is not symmetric.
    """
    from scipy import fft as sfft

    n = arr.shape[0]
    c = sfft.dct(arr, type=2, axis=0)
    om = np.arange(1, n) * (np.pi / (n * dt))
    out = np.zeros_like(c)
    out[:-1] = c[1:] / om.reshape((-1,) + (1,) * (arr.ndim - 1))
    del c
    return sfft.idst(out, type=2, axis=0, overwrite_x=True)


def _raised_cosine(f: Array, f0: float, f1: float) -> Array:
    """0 below f0, 1 above f1, a raised cosine between (real, so zero phase)."""
    w = (f >= f1).astype(float)
    mid = (f > f0) & (f < f1)
    w[mid] = 0.5 - 0.5 * np.cos(np.pi * (f[mid] - f0) / (f1 - f0))
    return w


#: samples per chunk of the polynomial detrend (its Legendre columns never exist whole)
DETREND_CHUNK = 1 << 18


def _legendre_chunk(i0: int, i1: int, n: int, degree: int) -> Array:
    """Rows ``i0:i1`` of the Legendre basis of ``degree`` in the scaled time ``s`` in [-1, 1]
    of a record of ``n`` samples (the values of ``legvander(np.linspace(-1, 1, n), degree)``)."""
    step = 2.0 / (n - 1) if n > 1 else 0.0
    s = np.arange(i0, i1) * step - 1.0   # the values of np.linspace(-1, 1, n)
    if i1 == n and n > 1:
        s[-1] = 1.0
    if degree > 1:
        return np.asarray(np.polynomial.legendre.legvander(s, degree), dtype=float)
    # legvander's own columns for degree <= 1 (1, s), in its memory layout (a transposed
    # view, so that the products below round as they do on legvander's result)
    B = np.empty((degree + 1, s.size))
    B[0] = 1.0
    if degree == 1:
        B[1] = s
    return B.T


def hann_chunk(i0: int, i1: int, n: int) -> Array:
    """Samples ``i0:i1`` of ``np.hanning(n)``, bit for bit (numpy's ``0.5 + 0.5 cos(pi k /
    (n - 1))`` at ``k = 1 - n, 3 - n, ..``), without forming the whole window."""
    if n <= 1:
        return np.ones(i1 - i0)
    k = np.arange(1 - n + 2 * i0, 1 - n + 2 * i1, 2)
    return 0.5 + 0.5 * np.cos(np.pi * k / (n - 1))


def _line_chunk(i0: int, i1: int, n: int, coef: Array) -> Array:
    """Rows ``i0:i1`` ``(i1 - i0, k)`` of the line with Legendre coefficients ``coef``
    ``(2, k)`` (:func:`_poly_coef` of degree 1)."""
    step = 2.0 / (n - 1) if n > 1 else 0.0
    s = np.arange(i0, i1) * step - 1.0
    if i1 == n and n > 1:
        s[-1] = 1.0
    out = s[:, None] * coef[1]
    out += coef[0]
    return out


def _poly_coef(flat: Array, degree: int) -> Array:
    """Legendre coefficients ``(degree + 1, k)`` of the least-squares polynomial in time of
    each column of ``flat`` ``(n, k)``, from normal equations summed a chunk at a time."""
    n = flat.shape[0]
    G = np.zeros((degree + 1, degree + 1))
    b = np.zeros((degree + 1, flat.shape[1]))
    for i0 in range(0, n, DETREND_CHUNK):
        i1 = min(n, i0 + DETREND_CHUNK)
        B: Array = _legendre_chunk(i0, i1, n, degree)
        G += B.T @ B
        b += B.T @ flat[i0:i1]
    return np.asarray(np.linalg.solve(G, b))


def _poly_detrend(arr: Array, dt: float, degree: int) -> tuple[Array, Array]:
    """Remove the least-squares polynomial of ``degree`` in time; return (rest, trend).

    Scaled time ``s`` in [-1, 1] and a Legendre basis keep the normal equations well
    conditioned; they are summed over chunks of ``DETREND_CHUNK`` samples, so the memory
    beyond the two results stays a chunk's.
    """
    n = arr.shape[0]
    flat = arr.reshape(n, -1)
    coef = _poly_coef(flat, degree)
    flat_trend: Array = np.empty_like(flat)
    flat_rest: Array = np.empty_like(flat)
    for i0 in range(0, n, DETREND_CHUNK):
        i1 = min(n, i0 + DETREND_CHUNK)
        flat_trend[i0:i1] = _legendre_chunk(i0, i1, n, degree) @ coef
        np.subtract(flat[i0:i1], flat_trend[i0:i1], out=flat_rest[i0:i1])
    return flat_rest.reshape(arr.shape), flat_trend.reshape(arr.shape)


def integration_margin(f_low: float, dt: float) -> int:
    """Samples at each end of an :func:`integrate` result that are less accurate: ``1/f_low``."""
    return int(math.ceil(1.0 / (f_low * dt)))


def integrate(y: ArrayLike, dt: float, order: int = 1, *, f_low: float | None = None,
              degree: int = 2, method: str = "spectral") -> Array:
    """Zero-phase, drift-free integral ``int^order y dt^order`` along axis 0.

    Each of the ``order`` stages: exact spectral integral of the even extension of
    ``y - mean(y)``; removal of the least-squares polynomial of ``degree`` (the drift an
    offset and slope of ``y`` produce, and the unknown integration constant); high-pass
    at ``f_low`` of the end-tapered result (module docstring).  See :func:`integration_margin`
    for the ends.

    Parameters
    ----------
    y : array (n,) or (n, N)   uniformly sampled signal, time first
    dt : float  [s]   sample interval
    order : int   1 (velocity from acceleration) or 2
    f_low : float  [Hz]   high-pass corner: content below it is removed (required for
        ``"spectral"``; a quarter of the lowest frequency of interest is a good choice)
    degree : int   polynomial drift removed at each stage
    method : str   ``"spectral"`` or ``"periodic"`` (whole number of periods, no drift)

    Returns
    -------
    ndarray, the shape of ``y``  [units of y * s^order]
    """
    dt = _check_dt(dt)
    arr = _as_series(y, "y")
    if order not in (1, 2):
        raise InputError(f"order must be 1 or 2, got {order!r}")
    if method == "periodic":
        return _periodic(arr, dt, -order)
    if method != "spectral":
        raise InputError(f"method must be 'spectral' or 'periodic', got {method!r}")
    n = arr.shape[0]
    if f_low is None or not (isinstance(f_low, (int, float, np.floating)) and f_low > 0):
        raise InputError(f"f_low must be a positive high-pass frequency [Hz], got {f_low!r}")
    if f_low * n * dt < 4:
        raise InputError(f"f_low = {f_low:g} Hz is too low for a record of {n * dt:g} s: "
                         f"need at least 4 / duration = {4 / (n * dt):g} Hz")
    if isinstance(degree, bool) or not isinstance(degree, int) or not 0 <= degree <= 8:
        raise InputError(f"degree must be an integer 0..8, got {degree!r}")
    out = arr
    taper = _end_taper(n, int(round(2.0 / (f_low * dt))))
    shape = (-1,) + (1,) * (arr.ndim - 1)
    taper_col = taper.reshape(shape)
    # floor: the first samples are unreliable anyway (integration_margin); avoid dividing by ~0
    untaper = np.maximum(taper, 0.05).reshape(shape)
    for _ in range(order):
        raw = _even_integral(out, dt)
        rest, _ = _poly_detrend(raw, dt, degree)
        # at the record's length: the integral's high-pass is too wide for a padded end
        out = _even_spectrum_apply(rest * taper_col, dt,
                                   lambda f: _raised_cosine(f, f_low / 2, f_low),
                                   pad=False) / untaper
    return out


def _end_taper(n: int, m: int) -> Array:
    """1 inside, a raised cosine over ``m`` samples down to ~0 at each end."""
    taper = np.ones(n)
    m = min(m, n // 2)
    if m > 0:
        ramp = 0.5 - 0.5 * np.cos(np.pi * (np.arange(m) + 0.5) / m)
        taper[:m], taper[n - m:] = ramp, ramp[::-1]
    return taper


def lowpass(y: ArrayLike, dt: float, f_cut: float, *, taper: bool = False,
            single: bool = False) -> Array:
    """Zero-phase low-pass along axis 0.

    A least-squares line is removed and kept; the rest is filtered on its even extension (no
    end jump) by a real weight: 1 up to ``f_cut``, raised cosine to 0 at ``2 f_cut`` [Hz].
    With ``taper``, the rest is first tapered over ``2 / f_cut`` at each end and un-tapered
    after: for a signal that still oscillates, this keeps the mirror image of the oscillation
    at the ends out of the low band (the error near the ends drops roughly tenfold).

    Parameters
    ----------
    y : array (n,) or (n, N)
    dt : float  [s]
    f_cut : float  [Hz]
    taper : bool
    single : bool   transform in float32: the filtered part is then exact to ~1e-7 of its
        rms (the line and the result stay float64); for a drift or a reference whose noise
        is far above that
    """
    dt = _check_dt(dt)
    arr = _as_series(y, "y")
    if not (isinstance(f_cut, (int, float, np.floating)) and f_cut > 0 and math.isfinite(f_cut)):
        raise InputError(f"f_cut must be a positive frequency [Hz], got {f_cut!r}")
    n = arr.shape[0]
    flat = arr.reshape(n, -1)
    coef, c, m, mt, ramp = _lowpass_spectrum(flat, dt, f_cut, taper, single)
    from scipy import fft as sfft

    low = sfft.idct(c, type=2, axis=0, overwrite_x=True)
    del c
    out = np.empty_like(flat)
    for i0 in range(0, n, DETREND_CHUNK):
        i1 = min(n, i0 + DETREND_CHUNK)
        part = low[i0:i1]
        if mt > 0:
            part = part.copy()
            _taper_rows(part, i0, n, np.maximum(ramp, 0.05), np.divide)
        out[i0:i1] = _line_chunk(i0, i1, n, coef)
        out[i0:i1] += part
    return out.reshape(arr.shape)


def _lowpass_spectrum(flat: Array, dt: float, f_cut: float, taper: bool, single: bool
                      ) -> tuple[Array, NDArray[Any], int, int, Array]:
    """The first half of :func:`lowpass` on ``flat`` ``(n, k)``: the line's coefficients, the
    weighted DCT-II of the (tapered) rest mirror-padded to the fast length ``m``, the taper's
    length ``mt`` and its ramp."""
    from scipy import fft as sfft

    n = flat.shape[0]
    coef = _poly_coef(flat, 1)
    # the kernel of the weight reaches about 2 / f_cut: the padding keeps that much mirror
    # (:func:`_fast_even_pad`); the detrended rest is written straight into the padded
    # transform buffer, a chunk at a time, so the record is never copied whole
    reach = int(round(2.0 / (f_cut * dt)))
    m = n if sfft.next_fast_len(n, real=True) == n else min(
        2 * n, sfft.next_fast_len(n + min(max(reach, 0), n - 1), real=True))
    work = np.empty((m, flat.shape[1]), np.float32 if single else float)
    mt = min(reach, n // 2) if taper else 0
    ramp = 0.5 - 0.5 * np.cos(np.pi * (np.arange(mt) + 0.5) / mt) if mt > 0 else np.ones(0)
    for i0 in range(0, n, DETREND_CHUNK):
        i1 = min(n, i0 + DETREND_CHUNK)
        rest = flat[i0:i1] - _line_chunk(i0, i1, n, coef)
        if mt > 0:
            _taper_rows(rest, i0, n, ramp, np.multiply)
        work[i0:i1] = rest
    if m > n:
        work[n:] = work[n - 1:n - 1 - (m - n):-1] if m - n < n else work[n - 1::-1]
    c = sfft.dct(work, type=2, axis=0, overwrite_x=True)
    for k0 in range(0, m, DETREND_CHUNK):   # the weights a chunk at a time
        k1 = min(m, k0 + DETREND_CHUNK)
        f = np.arange(k0, k1) * (1.0 / (2 * m * dt))
        c[k0:k1] *= (1.0 - _raised_cosine(f, f_cut, 2 * f_cut))[:, None]
    return coef, c, m, mt, ramp


def _taper_rows(rows: NDArray[Any], i0: int, n: int, ramp: Array, op: Any) -> None:
    """Apply ``op(rows, taper)`` in place to the rows ``i0:i0 + len(rows)`` of a record of
    ``n`` samples, where :func:`_end_taper` (with ramp ``ramp``) is not 1."""
    mt = ramp.size
    i1 = i0 + rows.shape[0]
    lo, hi = max(i0, 0), min(i1, mt)
    if lo < hi:
        op(rows[lo - i0:hi - i0], ramp[lo:hi, None], out=rows[lo - i0:hi - i0])
    lo, hi = max(i0, n - mt), min(i1, n)
    if lo < hi:
        tail = ramp[::-1]
        op(rows[lo - i0:hi - i0], tail[lo - (n - mt):hi - (n - mt), None],
           out=rows[lo - i0:hi - i0])


def _stencil_response(c: Array, theta: Array) -> Array:
    """Response of a centred stencil ``c`` (``2 h + 1`` taps, ``y[n] = sum_k c_k x[n + k]``)
    to ``cos`` (symmetric ``c``: ``sum_k c_k cos(k theta)``) or the sine factor of an
    antisymmetric one (``sum_k c_k sin(k theta)``), at ``theta = w dt``, by Clenshaw's
    recurrence."""
    h = c.size // 2
    a = c[h + 1:]
    odd = bool(abs(c[h]) < 1e-12 * max(float(np.abs(c).max()), 1e-300)
               and np.allclose(c[:h][::-1], -a, rtol=1e-9, atol=0.0))
    two_cos = 2.0 * np.cos(theta)
    b1 = np.zeros_like(theta)
    b2 = np.zeros_like(theta)
    for k in range(h - 1, -1, -1):   # a[k] is the coefficient of offset k + 1
        b0 = a[k] + two_cos * b1 - b2
        b2, b1 = b1, b0
    if odd:
        return 2.0 * b1 * np.sin(theta)
    return c[h] + 2.0 * (0.5 * two_cos * b1 - b2)


def band_derivatives(x: ArrayLike, dt: float, f_cut: float, f_deriv: float, start: int,
                     stop: int, *, tol: float = 1e-3) -> tuple[NDArray[np.float32],
                                                               NDArray[np.float32], float]:
    """First and second derivatives of ``lowpass(x, dt, f_cut, single=True)`` by the
    Savitzky-Golay stencils of :func:`differentiate` (``f_max=f_deriv``, ``tol``), rows
    ``start:stop``, computed in the low-passed signal's DCT domain.

    The stencils are applied there as their real responses at the transform's frequencies
    (``(j w)^d R_d(w)``, exact for the mirror-extended signal), so each derivative costs one
    inverse transform of the weighted coefficients instead of a convolution; away from the
    ends (at least a stencil's half-window) the rows are those of the time-domain stencils
    (float32 transforms: to ~1e-7 of each derivative's rms).

    Parameters
    ----------
    x : array (n,)   uniformly sampled signal
    dt : float  [s]
    f_cut : float  [Hz]   low-pass corner (:func:`lowpass`)
    f_deriv : float  [Hz]   band of the derivative stencils
    start, stop : int   rows returned; ``start`` and ``n - stop`` at least the stencils'
        half-windows

    Returns
    -------
    (d1, d2, slope)   float32 arrays ``(stop - start,)``: the first derivative without the
        removed line's slope ``slope`` [units of x / s] (add it), and the second derivative
    """
    from scipy import fft as sfft

    dt = _check_dt(dt)
    arr = _as_series(x, "x")
    if arr.ndim != 1:
        raise InputError(f"x must be 1-D, got shape {arr.shape}")
    n = arr.shape[0]
    st = [savgol_design(dt, f_deriv, k, tol, max_window=min(n, SAVGOL_MAX_WINDOW))
          for k in (1, 2)]
    half = max(s.window // 2 for s in st)
    if not (half <= start <= stop <= n - half):
        raise InputError(f"rows {start}:{stop} of {n} are within the stencils' half-window "
                         f"({half} samples) of an end")
    coef, c, m, _, _ = _lowpass_spectrum(arr.reshape(n, 1), dt, f_cut, False, True)
    c = c[:, 0]
    # the weight is 0 from 2 f_cut on: only the first K coefficients carry the signal
    K = min(m, int(math.ceil(4.0 * f_cut * m * dt)) + 1)
    theta = np.arange(K, dtype=float) * (math.pi / m)
    out = []
    for k, s in zip((1, 2), st, strict=True):
        cc = _savgol_centre(s.window, s.polyorder, k, dt)
        resp = _stencil_response(cc, theta)
        y = np.zeros(m, np.float32)
        if k == 1:
            # -S(w) sin(w t): a DST-II synthesis (coefficient of frequency k at k - 1)
            kk = min(K, m)
            y[:kk - 1] = -(c[1:kk] * resp[1:kk])
            d = sfft.idst(y, type=2, overwrite_x=True)
        else:
            y[:K] = c[:K] * resp
            d = sfft.idct(y, type=2, overwrite_x=True)
        out.append(d[start:stop])
    slope = float(coef[1, 0]) * (2.0 / (n - 1)) / dt
    return out[0], out[1], slope


def dominant_frequency(y: ArrayLike, dt: float) -> float:
    """Frequency of the largest spectral peak of ``y`` [Hz] (summed over columns).

    Hann-windowed periodogram of the linearly detrended signal, the two lowest bins excluded
    (drift), refined by a parabola through the log-spectrum around the peak.
    """
    dt = _check_dt(dt)
    arr = _as_series(y, "y")
    n = arr.shape[0]
    from scipy import fft as sfft

    flat = arr.reshape(n, -1)
    coef = _poly_coef(flat, 1)
    nfft = sfft.next_fast_len(n, real=True)   # zero padding: a finer grid, same peak
    # the detrended, Hann-windowed record (``np.hanning``'s values) straight into the
    # zero-padded transform buffer, a chunk at a time; the transform in float32 (its rounding,
    # ~1e-7 of the peak, moves the parabola's vertex by ~1e-7 of a bin)
    buf = np.zeros((nfft, flat.shape[1]), np.float32)
    for i0 in range(0, n, DETREND_CHUNK):
        i1 = min(n, i0 + DETREND_CHUNK)
        buf[i0:i1] = (flat[i0:i1] - _line_chunk(i0, i1, n, coef)) * hann_chunk(i0, i1, n)[:, None]
    spec = sfft.rfft(buf, axis=0, overwrite_x=True)
    del buf
    p = np.empty(spec.shape)
    for k0 in range(0, spec.shape[0], DETREND_CHUNK):   # |X|^2 in float64, a chunk at a time
        part = spec[k0:k0 + DETREND_CHUNK]
        p[k0:k0 + DETREND_CHUNK] = part.real.astype(float) ** 2 + part.imag.astype(float) ** 2
    del spec
    p = p.sum(axis=1)
    if p.size < 5:
        raise InputError(f"y is too short ({n} samples) to find a dominant frequency")
    p[:3] = 0.0
    kp = int(np.argmax(p))
    if p[kp] <= 0:
        raise InputError("y has no oscillation to find a dominant frequency in")
    shift = 0.0
    if 0 < kp < p.size - 1 and p[kp - 1] > 0 and p[kp + 1] > 0:
        a, b, c = np.log(p[kp - 1]), np.log(p[kp]), np.log(p[kp + 1])
        denom = a - 2 * b + c
        shift = 0.5 * (a - c) / denom if denom < 0 else 0.0
    return float((kp + shift) / (nfft * dt))


def uniform_dt(t: ArrayLike, source: str = "record") -> float:
    """The sample interval [s] of uniformly sampled times; an error names the first bad row.

    The steps are checked a chunk of :data:`DETREND_CHUNK` samples at a time, so the check
    holds no temporary of the record's length.
    """
    t = np.asarray(t, dtype=float)
    if t.ndim != 1 or t.size < 2:
        raise InputError(f"{source}: needs at least 2 sample times, got shape {t.shape}")
    dt = (t[-1] - t[0]) / (t.size - 1)
    tol = DT_JITTER * dt
    first = None
    for i0 in range(0, t.size - 1, DETREND_CHUNK):
        steps = np.diff(t[i0:min(t.size, i0 + DETREND_CHUNK + 1)])
        steps -= dt
        bad = np.abs(steps, out=steps) > tol
        if bad.any():
            first = i0 + int(np.flatnonzero(bad)[0]) + 1
            break
    if first is not None or not dt > 0:
        i = first if first is not None else 1
        step = float(t[i] - t[i - 1])
        raise InputError(f"{source}: column 't' is not uniformly sampled at row {i + 1}: step "
                         f"{step:.6g} s against the mean {dt:.6g} s; derived channels "
                         f"need a uniform sample rate")
    return float(dt)


# ----------------------------------------------------------------------------- records


def complete(record: R, *, f_max: float | None = None, tol: float = 1e-3,
             f_low: float | None = None, degree: int = 2, trim: bool = True,
             derivatives: str = "auto", band: tuple[float, float] | None = None) -> R:
    """Fill the missing motion channels of a record from those it has.

    * ``v``: ``dx/dt`` if ``x`` exists, else ``int a dt``;
    * ``a``: ``dv/dt`` if ``v`` was measured, else ``d^2x/dt^2``;
    * ``x``: ``int v dt`` if ``v`` was measured, else the integral of the derived ``v``.

    Derivatives are zero phase; the differentiator is chosen for the record's own band by
    :func:`joints.measure.differentiators.choose` (``derivatives="auto"``: FFT for whole
    periods, the default Savitzky-Golay stencil when the band lies below ``fs / 10``, else a
    stencil or FIR designed for the band).  A FIR's ends are less accurate: when ``trim``,
    its half length is dropped at each end.  Integrals use :func:`integrate` (spectral, drift
    removed, high-passed at ``f_low``); when something was integrated and ``trim`` is true,
    :func:`integration_margin` samples are dropped at each end.  ``meta["derived"]`` tells
    how each channel was made, ``meta["derivatives"]`` the choice (method, band, worst
    amplitude error over the band, warnings).

    Parameters
    ----------
    record : Record or BoomRecord
    f_max : float or None  [Hz]   a Savitzky-Golay bandwidth to use as given (the choice is
        then skipped; ``derivatives`` must be ``"auto"`` or ``"savgol"``)
    tol : float   Savitzky-Golay amplitude error allowed over its band
    f_low : float or None  [Hz]   integration high-pass (default a quarter of the dominant
        frequency of the channel integrated, or the lower edge of ``band``)
    degree : int   polynomial drift removed at each integration stage
    trim : bool   drop the less accurate ends of integrated channels and of FIR derivatives
    derivatives : str   ``"auto"``, ``"savgol"``, ``"fir"`` or ``"periodic"``
    band : (float, float) or None  [Hz]   ``(f_min, f_max)`` of the record's content (None:
        estimated from the spectra of the measured channels)

    Returns
    -------
    Record or BoomRecord (the type given) with ``x``, ``v`` and ``a`` all present.
    """
    from joints.measure.differentiators import METHODS, choose

    if not isinstance(record, (Record, BoomRecord)):
        raise InputError(f"record: expected a Record or a BoomRecord, got "
                         f"{type(record).__name__}")
    if derivatives not in METHODS:
        raise InputError(f"derivatives must be one of {', '.join(METHODS)}, got "
                         f"{derivatives!r}")
    if f_max is not None and derivatives not in ("auto", "savgol"):
        raise InputError(f"f_max sets a Savitzky-Golay band; it cannot go with derivatives="
                         f"{derivatives!r}")
    band = _check_band(band)
    x, v, a = record.x, record.v, record.a
    if x is None and v is None and a is None:
        raise InputError(f"{record.source}: no motion channel (x, v or a) to derive from")
    if x is not None and v is not None and a is not None:
        return record
    dt = uniform_dt(record.t, record.source)
    derived: dict[str, str] = {}

    v_measured = v is not None
    # what has to be differentiated, and how often
    need: dict[str, Array] = {}
    orders: set[int] = set()
    if v is None and x is not None:
        need["x"] = x
        orders.add(1)
    if a is None:
        if v_measured:
            need["v"] = v  # type: ignore[assignment]
            orders.add(1)
        elif x is not None:
            need["x"] = x
            orders.add(2)
    choice = None
    if need and f_max is None:
        measured = {c: getattr(record, c) for c in ("force", "x", "v", "a")
                    if getattr(record, c) is not None}
        flat = {c: (y if y.ndim == 1 else y.reshape(y.shape[0], -1)[:, 0])
                for c, y in measured.items()}
        choice = choose(flat, need, dt, tuple(sorted(orders)), method=derivatives,
                        band=band, tol=tol)

    def d(y: Array, k: int, name: str) -> Array:
        if choice is None:
            stencil = savgol_design(dt, f_max if f_max is not None else 0.1 / dt, k, tol,
                                    max_window=min(y.shape[0], SAVGOL_MAX_WINDOW))
            derived[name] = stencil.describe()
            return _savgol_apply(y, stencil.window, stencil.polyorder, k, dt)
        if choice.method == "periodic":
            derived[name] = (f"FFT d{k} ({choice.reason}), exact below Nyquist for a "
                             "periodic record")
            return _periodic(y, dt, k)
        st = choice.stencils[k]
        derived[name] = st.describe()  # type: ignore[attr-defined]
        if choice.method == "fir":
            return st.apply(y, dt)  # type: ignore[attr-defined]
        return _savgol_apply(y, st.window, st.polyorder, k, dt)  # type: ignore[attr-defined]

    f_used: list[float] = []

    def i(y: Array, k: int, name: str, src: str) -> Array:
        if f_low is not None:
            fl = f_low
        elif band is not None and band[0] > 0:
            fl = band[0] / 4.0
        else:
            fl = dominant_frequency(y, dt) / 4.0
        f_used.append(fl)
        derived[name] = (f"spectral integral of {src}, polynomial drift of degree {degree} "
                         f"removed, zero-phase high-pass at {fl:.4g} Hz")
        return integrate(y, dt, k, f_low=fl, degree=degree)

    # one channel at least is present (checked above): a when x and v are not, x when a and v are not
    if v is None:
        v = d(x, 1, "v") if x is not None else i(cast(Array, a), 1, "v", "a")
    if a is None:
        a = d(v, 1, "a") if v_measured else d(cast(Array, x), 2, "a")
    if x is None:
        x = i(v, 1, "x", "v" if v_measured else "v (itself integrated from a)")
    meta: dict[str, Any] = {**record.meta, "derived": {**record.meta.get("derived", {}),
                                                        **derived}}
    if choice is not None:
        meta["derivatives"] = choice.to_dict(dt)
    out = record.replace(x=x, v=v, a=a, meta=meta)
    m = integration_margin(min(f_used), dt) if f_used and trim else 0
    if choice is not None and trim:
        m = max(m, choice.trim)
    if m:
        if 2 * m >= out.n:
            raise InputError(f"{record.source}: the record ({out.n} samples) is too short: "
                             f"{m} samples at each end are lost to the derived channels")
        out = out.slice(m, out.n - m)
        out = out.replace(meta={**out.meta, "trimmed_samples": [m, m]})
    return out


def _check_band(band: Any) -> tuple[float, float] | None:
    if band is None:
        return None
    try:
        lo, hi = (float(b) for b in band)
    except (TypeError, ValueError):
        raise InputError(f"band must be (f_min, f_max) [Hz], got {band!r}") from None
    if not (math.isfinite(lo) and math.isfinite(hi) and 0 <= lo < hi):
        raise InputError(f"band must be (f_min, f_max) with 0 <= f_min < f_max [Hz], got "
                         f"{band!r}")
    return lo, hi


def estimate_drift(a: ArrayLike, dt: float, *, x: ArrayLike | None = None,
                   v: ArrayLike | None = None, f_cut: float) -> Array:
    """The slow drift of a measured acceleration [m/s^2].

    ``drift = slow(a - d^2x/dt^2)`` (or ``a - dv/dt`` without ``x``, or ``slow(a)`` without
    either), where ``slow`` is :func:`lowpass` at ``f_cut``: a least-squares line plus the
    zero-phase low-pass of the rest.  The oscillation cancels in the difference, so the
    low-pass has nothing to smear at the record ends.  The derivative is a Savitzky-Golay
    stencil accurate to 1e-3 up to ``8 f_cut`` (twice the drive for the default ``f_cut``):
    wide, hence quiet; its half-window at each end, where the end polynomial amplifies the
    noise of ``x`` some twentyfold, is replaced by the mean of the next two windows.

    Parameters
    ----------
    a : array (n,) or (n, N)  [m/s^2]   measured acceleration
    dt : float  [s]
    x : array or None  [m]   measured displacement (the primary standard)
    v : array or None  [m/s]   measured velocity, used when ``x`` is None
    f_cut : float  [Hz]   the drift is slower than this; keep it well below the drive

    Examples
    --------
    >>> import numpy as np
    >>> dt = 1e-3
    >>> t = np.arange(20000) * dt
    >>> x = 1e-3 * np.sin(2 * np.pi * 10.0 * t)
    >>> drift = 0.02 + 0.001 * t
    >>> a = -(2 * np.pi * 10.0) ** 2 * x + drift
    >>> est = estimate_drift(a, dt, x=x, f_cut=2.5)
    >>> bool(np.abs(est - drift).max() < 1e-4)
    True
    """
    dt = _check_dt(dt)
    arr = _as_series(a, "a")
    if not (isinstance(f_cut, (int, float, np.floating)) and 0 < f_cut < 0.5 / dt):
        raise InputError(f"f_cut must be a frequency in (0, fs/2) Hz, got {f_cut!r}")
    if x is None and v is None:
        return lowpass(arr, dt, f_cut, taper=True)
    # not both are None (returned above)
    ref_sig, deriv = (_as_series(x, "x"), 2) if x is not None else (_as_series(cast(ArrayLike, v), "v"), 1)
    if ref_sig.shape != arr.shape:
        raise InputError(f"a has shape {arr.shape}, the reference channel {ref_sig.shape}")
    stencil = savgol_design(dt, min(0.1 / dt, 8.0 * f_cut), deriv, 1e-3,
                            max_window=min(arr.shape[0] // 4 * 2 - 1, SAVGOL_MAX_WINDOW))
    resid = arr - _savgol_apply(ref_sig, stencil.window, stencil.polyorder, deriv, dt)
    m, w = stencil.window // 2, stencil.window
    if arr.shape[0] > 2 * (m + 2 * w):
        resid[:m] = resid[m:m + 2 * w].mean(axis=0)
        resid[-m:] = resid[-m - 2 * w:-m].mean(axis=0)
    # the drift is slow and small beside the acceleration: float32 transforms suffice
    return lowpass(resid, dt, f_cut, single=True)


def remove_drift(record: R, *, f_cut: float | None = None) -> R:
    """The record with the slow drift of its accelerometer removed (see :func:`estimate_drift`).

    Parameters
    ----------
    record : Record or BoomRecord   with a measured ``a``
    f_cut : float or None  [Hz]   default a quarter of the dominant frequency of ``a``

    Returns
    -------
    Record or BoomRecord with ``a - drift``; ``meta["drift"]`` holds the reference channel,
    ``f_cut`` and the drift's mean, rms and largest value.
    """
    if not isinstance(record, (Record, BoomRecord)):
        raise InputError(f"record: expected a Record or a BoomRecord, got "
                         f"{type(record).__name__}")
    if record.a is None:
        raise InputError(f"{record.source}: no acceleration channel 'a' to remove drift from")
    dt = uniform_dt(record.t, record.source)
    fc = f_cut if f_cut is not None else dominant_frequency(record.a, dt) / 4.0
    ref = "x" if record.x is not None else ("v" if record.v is not None else "none")
    drift = estimate_drift(record.a, dt, x=record.x, v=None if record.x is not None else record.v,
                           f_cut=fc)
    note = {"reference": ref, "f_cut": fc, "mean": float(drift.mean()),
            "rms": float(np.sqrt(np.mean(drift ** 2))), "max_abs": float(np.abs(drift).max())}
    return record.replace(a=record.a - drift, meta={**record.meta, "drift": note})
