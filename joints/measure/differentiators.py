"""Differentiators accurate over a record's own band, and how to choose one.

A derived velocity or acceleration is only as good as the differentiator over the band the
record's content occupies.  The Savitzky-Golay stencils of :mod:`joints.measure.channels`
are accurate to 1e-3 up to about ``fs / 10``; a record whose content reaches ``fs / 3`` (a
benchmark sampled at 3.5 times its bandwidth) needs more.  This module gives:

Band -- :func:`estimate_band`
    The highest frequency at which any measured channel's spectrum stands out of its noise
    floor.  Per channel, a Welch periodogram (Hann, 50 % overlap, linear detrend), smoothed by
    a 5-bin running median; the floor is the median level of the top :data:`FLOOR_FRACTION`
    of the frequencies below Nyquist; the channel's band edge is the highest frequency whose
    smoothed level exceeds :data:`BAND_RATIO` times the floor (20 dB).  When the top of the
    spectrum is not flat (its levels spread more than :data:`FLAT_RATIO`) the floor may be
    content, and the band is reported as reaching Nyquist (``reaches_nyquist``): content
    up to Nyquist and noise cannot be told apart from one record.

FIR differentiator -- :func:`fir_design`
    A zero-phase, linear-phase FIR of odd length ``2 m + 1``: antisymmetric for the first
    derivative (type III, ``y'[n] = sum_k b_k (y[n+k] - y[n-k])``, response
    ``2 j sum_k b_k sin(k w dt)``), symmetric with zero DC gain for the second
    (``y''[n] = sum_k b_k (y[n+k] - 2 y[n] + y[n-k])``, response
    ``-sum_k b_k (2 - 2 cos(k w dt))``).  Centred, so the delay is exactly zero and the
    response is ``(j w)^d R(w)`` with ``R`` real.  ``b`` minimises the largest relative
    error ``|R - 1|`` over ``(0, f_max]`` (Lawson's iteratively reweighted least squares on a
    dense grid), with a stopband above ``f_max`` where there is room, which keeps the noise
    above the band out of the derivative; the shortest ``m`` that meets ``tol`` is kept.
    Up to 0.8 of Nyquist ``tol = 1e-4`` needs ``m`` of a few tens (measured: ``m = 29`` at
    0.56 of Nyquist).  The first and last ``m`` samples cannot use the centred filter; they
    are computed on a point-reflected extension and are less accurate
    (:func:`joints.measure.channels.complete` trims them).

Periodic records -- :func:`periodicity`
    A record of ``P >= 2`` whole periods of its own content (a multisine benchmark ships
    whole periods): its length divides into ``P`` blocks that agree within the noise
    (rms difference from their mean below :data:`PERIODIC_RATIO` of the period's rms).
    FFT differentiation is then exact for every bin below Nyquist.

Choice -- :func:`choose`
    ``"auto"``: periodic when whole periods are found; else the default Savitzky-Golay
    stencil (``fs / 10``) when the band lies below ``fs / 10``; else a Savitzky-Golay stencil
    designed for the band if one meets ``tol`` there, else the FIR up to
    :data:`FIR_MAX_FRACTION` of Nyquist.  Content beyond what the differentiator handles is
    named in ``warnings``.

Examples
--------
>>> import numpy as np
>>> d = fir_design(dt=1 / 250.0, f_max=70.0, deriv=1, tol=1e-4)
>>> d.error <= 1e-4, d.half_length < 60
(True, True)
>>> t = np.arange(5000) / 250.0
>>> x = np.sin(2 * np.pi * 70.0 * t)
>>> v = d.apply(x, 1 / 250.0)
>>> m = d.half_length
>>> bool(np.abs(v - 2 * np.pi * 70.0 * np.cos(2 * np.pi * 70.0 * t))[m:-m].max()
...      < 2e-4 * 2 * np.pi * 70.0)
True
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray

from joints.errors import InputError

Array = NDArray[np.float64]

#: fraction of the top of the spectrum (below Nyquist) whose median level is the noise floor
FLOOR_FRACTION = 0.15
#: a bin counts as content when its smoothed level exceeds the floor by this ratio (20 dB)
BAND_RATIO = 100.0
#: floors are taken no lower than this fraction of the spectrum's peak (80 dB)
DYNAMIC_RANGE = 1e-8
#: the top of a spectrum whose levels spread more than this is not a noise floor
FLAT_RATIO = 30.0
#: highest fraction of Nyquist a designed FIR differentiator covers
FIR_MAX_FRACTION = 0.8
#: largest FIR half length considered [samples]
FIR_MAX_HALF = 400
#: blocks of a periodic record agree within this fraction of the period's rms
PERIODIC_RATIO = 0.05
#: most whole periods looked for
MAX_PERIODS = 64
#: methods :func:`choose` knows
METHODS = ("auto", "savgol", "fir", "periodic")


# ----------------------------------------------------------------------------- band


@dataclass(frozen=True)
class Band:
    """Where the content of a record's channels lies.

    Parameters
    ----------
    f_max : float  [Hz]     highest frequency any channel's content reaches
    per_channel : dict  [Hz]   each channel's band edge
    floor : dict            each channel's noise floor [unit^2 / Hz]
    noise_std : dict        white-noise standard deviation implied by the floor [unit]
    reaches_nyquist : tuple of str   channels whose spectrum shows no flat floor
    fs : float  [Hz]
    """

    f_max: float
    per_channel: Mapping[str, float]
    floor: Mapping[str, float]
    noise_std: Mapping[str, float]
    reaches_nyquist: tuple[str, ...]
    fs: float


#: samples per batch of Welch segments (the detrended, windowed batch is the only temporary)
WELCH_BATCH = 1 << 21


def _welch_psd(y: Array, dt: float) -> tuple[Array, Array]:
    """One-sided Welch PSD [unit^2/Hz]: periodic Hann segments of a power of two up to 4096
    samples, 50 % overlap, each linearly detrended; the numbers of ``scipy.signal.welch``
    with those settings (to rounding), its segments taken a batch at a time as strided views
    of ``y``, so no copy of the record is made."""
    from numpy.lib.stride_tricks import as_strided
    from scipy import fft as sfft

    yc = np.ascontiguousarray(y, dtype=float)
    n = yc.size
    nper = 1 << max(6, min(12, int(math.floor(math.log2(max(n // 8, 64))))))
    nper = min(nper, n)
    step = nper - nper // 2
    nseg = (n - nper) // step + 1
    win = 0.5 - 0.5 * np.cos(2.0 * np.pi * np.arange(nper) / nper)
    tc = np.arange(nper) - 0.5 * (nper - 1)   # centred time: the detrend line's slope column
    tt = float(tc @ tc)
    segs = as_strided(yc, shape=(nseg, nper), strides=(step * yc.strides[0], yc.strides[0]),
                      writeable=False)
    acc = np.zeros(nper // 2 + 1)
    batch = max(1, WELCH_BATCH // nper)
    for s0 in range(0, nseg, batch):
        seg = segs[s0:s0 + batch]
        d = seg - seg.mean(axis=1, keepdims=True)
        if tt > 0:
            d -= np.outer(d @ tc / tt, tc)
        d *= win
        spec = sfft.rfft(d, axis=1)
        acc += (spec.real ** 2 + spec.imag ** 2).sum(axis=0)
    p = acc * (dt / float(win @ win) / nseg)
    p[1:nper // 2 + (nper % 2)] *= 2.0   # one-sided: DC (and an even Nyquist) once
    return np.arange(nper // 2 + 1) / (nper * dt), p


def _running_median(p: Array, width: int = 5) -> Array:
    from scipy.ndimage import median_filter

    return median_filter(p, size=width, mode="nearest")


def channel_band(y: ArrayLike, dt: float) -> tuple[float, float, float, bool]:
    """Band edge [Hz], floor [unit^2/Hz], noise std [unit] and "no floor" of one channel."""
    arr = np.asarray(y, dtype=float)
    f, p = _welch_psd(arr, dt)
    ps = _running_median(p)
    nyq = 0.5 / dt
    if not np.max(ps) > 0:
        return 0.0, 0.0, 0.0, False  # a constant channel: no content, no noise
    top = f >= (1.0 - FLOOR_FRACTION) * nyq
    top[-1] = False  # the Nyquist bin of a real signal is special
    if top.sum() < 2:
        top = f >= 0.5 * nyq
    # a noiseless channel has no floor but the window's leakage and rounding: keep the
    # floor within 80 dB of the peak (content 60 dB below the peak does not matter here)
    white = float(np.median(ps[top]))
    floor = max(white, DYNAMIC_RANGE * float(np.max(ps)))
    spread = float(np.max(ps[top]) / max(np.min(ps[top]), 1e-300))
    # a top that is 80 dB below the peak is a floor however ragged (a noise-free channel)
    no_floor = white > DYNAMIC_RANGE * float(np.max(ps)) and spread > FLAT_RATIO
    above = np.flatnonzero((ps > BAND_RATIO * max(floor, 1e-300)) & (f > 0))
    edge = float(f[above[-1]]) if above.size else 0.0
    if no_floor:
        edge = nyq
    # one-sided white-noise PSD S over (0, nyq]: variance S * nyq
    noise_std = math.sqrt(max(white, 0.0) * nyq)
    return edge, floor, noise_std, no_floor


def estimate_band(channels: Mapping[str, ArrayLike], dt: float) -> Band:
    """The band of a record's measured channels (module docstring).

    Parameters
    ----------
    channels : mapping name -> array (n,)   the measured channels (force, x, v, a)
    dt : float  [s]

    Examples
    --------
    >>> import numpy as np
    >>> rng = np.random.default_rng(0)
    >>> t = np.arange(8192) / 1000.0
    >>> y = np.sin(2 * np.pi * 50 * t) + np.sin(2 * np.pi * 120 * t) + 1e-4 * rng.standard_normal(t.size)
    >>> b = estimate_band({"x": y}, 1e-3)
    >>> 118 <= b.f_max <= 130, b.reaches_nyquist
    (True, ())
    """
    if not channels:
        raise InputError("estimate_band: no channel given")
    per, floor, noise, full = {}, {}, {}, []
    for name, y in channels.items():
        arr = np.asarray(y, dtype=float)
        if arr.ndim != 1 or arr.size < 64:
            raise InputError(f"estimate_band: channel {name!r} needs at least 64 samples, "
                             f"got shape {arr.shape}")
        edge, fl, ns, no_floor = channel_band(arr, dt)
        per[name], floor[name], noise[name] = edge, fl, ns
        if no_floor:
            full.append(name)
    return Band(f_max=max(per.values()), per_channel=per, floor=floor, noise_std=noise,
                reaches_nyquist=tuple(full), fs=1.0 / dt)


# ----------------------------------------------------------------------------- periodicity


@dataclass(frozen=True)
class Periodicity:
    """Whether a record holds whole periods of its own content.

    Parameters
    ----------
    periods : int     whole periods found (0: not periodic)
    mismatch : float  rms difference of the periods from their mean over the period's rms
        (for the period count tried last when none was found)
    """

    periods: int
    mismatch: float

    @property
    def periodic(self) -> bool:
        return self.periods >= 2


def periodicity(y: ArrayLike, *, max_periods: int = MAX_PERIODS,
                ratio: float = PERIODIC_RATIO) -> Periodicity:
    """Find ``P >= 2`` whole periods in ``y`` by comparing them (module docstring).

    Every ``P`` that divides the length (``2 <= P <= max_periods``, at least 16 samples a
    period) is tried; the largest that passes is returned.

    Examples
    --------
    >>> import numpy as np
    >>> t = np.arange(5000) / 750.0
    >>> periodicity(np.sin(2 * np.pi * 0.75 * 4 * t) + 0.3 * np.cos(2 * np.pi * 0.75 * 7 * t)).periods
    5
    >>> periodicity(np.sin(2 * np.pi * 1.1 * t)).periods
    0
    """
    arr = np.asarray(y, dtype=float)
    if arr.ndim == 2:
        found = [periodicity(arr[:, j], max_periods=max_periods, ratio=ratio)
                 for j in range(arr.shape[1])]
        p = min(f.periods for f in found)
        return Periodicity(p, max(f.mismatch for f in found))
    n = arr.size
    best, last = 0, math.inf
    for p in range(2, max_periods + 1):
        if n % p or n // p < 16:
            continue
        blocks = arr.reshape(p, n // p)
        mean = blocks.mean(axis=0)
        s = float(np.std(mean))
        if s <= 0.0:
            continue
        e = float(np.sqrt(np.mean((blocks - mean) ** 2) * p / (p - 1)))
        last = e / s
        if last <= ratio:
            best = p
    return Periodicity(best, float(last) if best == 0 else 0.0)


# ----------------------------------------------------------------------------- FIR


@dataclass(frozen=True)
class FirDifferentiator:
    """A centred (zero-phase) FIR derivative filter.

    Parameters
    ----------
    coef : tuple of float   ``b_1 .. b_m`` (module docstring; first derivative: applied to
        ``y[n+k] - y[n-k]``, second: to ``y[n+k] - 2 y[n] + y[n-k]``) [1/s^deriv]
    deriv : int
    f_max : float  [Hz]     band it was designed for
    error : float           largest ``|R - 1|`` on ``(0, f_max]``
    noise_gain : float  [1/s^deriv]   rms output per unit rms white input noise
    """

    coef: tuple[float, ...]
    deriv: int
    f_max: float
    error: float
    noise_gain: float

    @property
    def half_length(self) -> int:
        return len(self.coef)

    def response(self, f: ArrayLike, dt: float) -> Array:
        """Real ``R(f)``: the filter's response over ``(j w)^deriv``."""
        return _fir_relative(np.asarray(self.coef), self.deriv,
                             2 * np.pi * np.asarray(f, dtype=float) * dt)

    def describe(self) -> str:
        return (f"FIR d{self.deriv}: {2 * self.half_length + 1} taps, zero phase, amplitude "
                f"error <= {self.error:.1e} up to {self.f_max:.4g} Hz")

    def apply(self, y: ArrayLike, dt: float) -> Array:
        """The derivative along axis 0; the ends from a point-reflected extension."""
        from scipy.signal import oaconvolve

        arr = np.asarray(y, dtype=float)
        b = np.asarray(self.coef) / dt ** self.deriv
        m = b.size
        if arr.shape[0] <= 2 * m:
            raise InputError(f"a record of {arr.shape[0]} samples is too short for a "
                             f"{2 * m + 1}-tap differentiator")
        if self.deriv == 1:
            kern = np.concatenate([-b[::-1], [0.0], b])
        else:
            kern = np.concatenate([b[::-1], [-2.0 * b.sum()], b])
        # point reflection about each end keeps the value and the slope continuous
        head = 2 * arr[:1] - arr[m:0:-1]
        tail = 2 * arr[-1:] - arr[-2:-m - 2:-1]
        ext = np.concatenate([head, arr, tail], axis=0)
        k = kern[::-1].reshape((-1,) + (1,) * (arr.ndim - 1))
        full = oaconvolve(ext, k, mode="valid", axes=0) if arr.ndim > 1 else \
            oaconvolve(ext, k.ravel(), mode="valid")
        return full


def _fir_basis(deriv: int, m: int, theta: Array) -> Array:
    """Columns ``k = 1..m`` of the relative response ``R(theta)`` per unit ``b_k dt^d``."""
    k = np.arange(1, m + 1)
    if deriv == 1:
        return 2 * np.sin(np.outer(theta, k)) / theta[:, None]
    return (2 - 2 * np.cos(np.outer(theta, k))) / theta[:, None] ** 2


def _fir_relative(b: Array, deriv: int, theta: Array) -> Array:
    theta = np.where(theta == 0, 1e-12, theta)
    return _fir_basis(deriv, b.size, np.atleast_1d(theta)) @ b


def _fir_lawson(deriv: int, m: int, th_b: float, th_s: float | None,
                iters: int = 25) -> tuple[Array, float]:
    """Minimax-ish coefficients (unit dt) and their passband error."""
    tp = np.linspace(th_b / 400, th_b, 400)
    Ap = _fir_basis(deriv, m, tp)
    rows, rhs = [Ap], [np.ones(tp.size)]
    if th_s is not None:
        ts = np.linspace(th_s, np.pi, 200)
        # stopband: the full response over the ideal at the band edge should be small
        As = _fir_basis(deriv, m, ts) * (ts / th_b)[:, None] ** deriv
        rows.append(0.1 * As)
        rhs.append(np.zeros(ts.size))
    A = np.vstack(rows)
    y = np.concatenate(rhs)
    npass = tp.size
    w = np.ones(y.size)
    best_b, best_e = None, math.inf
    for _ in range(iters):
        # normal equations with a tiny ridge, by LU: LAPACK's SVD and eigen-solvers take
        # milliseconds a call on shared cores, and this runs a few hundred times
        # (einsum: a threaded BLAS product of these small matrices stalls on shared cores)
        Aw = A * w[:, None]
        G = np.einsum("ij,ik->jk", A, Aw)
        G[np.diag_indices_from(G)] += 1e-13 * np.trace(G) / G.shape[0]
        b = np.linalg.solve(G, np.einsum("ij,i->j", Aw, y))
        e = np.abs(np.einsum("ij,j->i", A, b) - y)
        ep = float(e[:npass].max())
        if ep < best_e:
            best_b, best_e = b, ep
        w = w * (e / max(e.max(), 1e-300) + 1e-6)
        w /= w.sum()
    assert best_b is not None
    return best_b, best_e


def fir_design(dt: float, f_max: float, deriv: int = 1, tol: float = 1e-4,
               max_half: int = FIR_MAX_HALF) -> FirDifferentiator:
    """The shortest centred FIR derivative accurate to ``tol`` on ``(0, f_max]``.

    Parameters
    ----------
    dt : float  [s]
    f_max : float  [Hz]   up to :data:`FIR_MAX_FRACTION` of Nyquist
    deriv : int   1 or 2
    tol : float   largest relative amplitude error allowed on ``(0, f_max]``
    max_half : int   longest half length tried [samples]
    """
    if not (dt > 0 and math.isfinite(dt)):
        raise InputError(f"dt must be a positive sample interval [s], got {dt!r}")
    nyq = 0.5 / dt
    if not 0 < f_max <= FIR_MAX_FRACTION * nyq * (1 + 1e-9):
        raise InputError(f"f_max must be in (0, {FIR_MAX_FRACTION:g} x Nyquist = "
                         f"{FIR_MAX_FRACTION * nyq:g}] Hz for a FIR differentiator, got "
                         f"{f_max!r}")
    if deriv not in (1, 2):
        raise InputError(f"deriv must be 1 or 2, got {deriv!r}")
    if not 0 < tol < 1:
        raise InputError(f"tol must be in (0, 1), got {tol!r}")
    th_b = 2 * np.pi * f_max * dt
    gap = max(0.1 * np.pi, 0.25 * th_b)
    th_s = th_b + gap if th_b + gap < 0.97 * np.pi else None
    # grow m with a short minimax iteration, then shorten it with the full one
    m, found = 2, None
    while m <= max_half:
        b, e = _fir_lawson(deriv, m, th_b, th_s, iters=8)
        if e <= tol:
            found = (b, e)
            break
        m = int(math.ceil(m * 1.25))
    if found is not None:
        b, e = _fir_lawson(deriv, m, th_b, th_s)
        found = (b, e) if e <= found[1] else found
        lo = max(2, int(m / 1.25) - 1)   # bisect down: lo fails or is the floor
        while m - lo > 1:
            mid = (lo + m) // 2
            bm, em = _fir_lawson(deriv, mid, th_b, th_s)
            if em <= tol:
                m, found = mid, (bm, em)
            else:
                lo = mid
    if found is None:
        raise InputError(f"no FIR differentiator of up to {2 * max_half + 1} taps is accurate "
                         f"to {tol:g} up to {f_max:g} Hz (fs = {1 / dt:g} Hz)")
    b, e = found
    bd = b / dt ** deriv
    if deriv == 1:
        ng = math.sqrt(2 * float(np.sum(bd ** 2)))
    else:
        ng = math.sqrt(2 * float(np.sum(bd ** 2)) + 4 * float(np.sum(bd)) ** 2)
    return FirDifferentiator(coef=tuple(float(c) for c in b), deriv=deriv, f_max=float(f_max),
                             error=float(e), noise_gain=ng)


# ----------------------------------------------------------------------------- choice


@dataclass(frozen=True)
class DerivativeChoice:
    """How a record's channels are differentiated, and why.

    Parameters
    ----------
    method : str   ``"savgol"``, ``"fir"`` or ``"periodic"``
    f_band : float  [Hz]   the band the derivative is to be accurate over (estimated or given)
    f_design : float  [Hz]   the band the differentiator was designed for
    error : dict   worst relative amplitude error over ``(0, f_band]`` per derivative order
    band : Band or None   the estimate (None when ``f_band`` was given)
    periods : int   whole periods found (0: none)
    warnings : tuple of str
    reason : str
    stencils : dict   order -> Stencil or FirDifferentiator (empty for periodic)
    """

    method: str
    f_band: float
    f_design: float
    error: Mapping[int, float]
    band: Band | None
    periods: int
    warnings: tuple[str, ...]
    reason: str
    stencils: Mapping[int, object] = field(default_factory=dict)

    @property
    def trim(self) -> int:
        """Samples at each end a FIR leaves less accurate (0 for the other methods)."""
        if self.method != "fir":
            return 0
        return max((s.half_length for s in self.stencils.values()  # type: ignore[attr-defined]
                    ), default=0)

    def describe(self) -> str:
        err = ", ".join(f"d{k} {v:.1e}" for k, v in sorted(self.error.items()))
        return (f"{self.method} ({self.reason}); worst amplitude error over 0..{self.f_band:.4g}"
                f" Hz: {err}")

    def noise_gain(self, deriv: int, dt: float) -> float:
        """Rms of the derivative per unit rms of white input noise [1/s^deriv]."""
        if self.method == "periodic":
            w = 2 * np.pi * 0.5 / dt  # |j w|^d averaged over a flat spectrum to Nyquist
            return float(w ** deriv / math.sqrt(2 * deriv + 1))
        return float(self.stencils[deriv].noise_gain)  # type: ignore[attr-defined]

    def to_dict(self, dt: float | None = None) -> dict[str, object]:
        d: dict[str, object] = {
            "method": self.method, "f_band": self.f_band, "f_design": self.f_design,
            "error": {f"d{k}": v for k, v in self.error.items()}, "periods": self.periods,
            "reason": self.reason, "warnings": list(self.warnings)}
        if dt is not None:
            d["noise_gain"] = {f"d{k}": self.noise_gain(k, dt) for k in self.error}
        if self.band is not None:
            d["band_per_channel"] = dict(self.band.per_channel)
        return d


def _savgol_error(st: object, deriv: int, dt: float, f: float) -> float:
    from joints.measure.channels import _stencil_error

    return _stencil_error(st.window, st.polyorder, deriv, dt, f)  # type: ignore[attr-defined]


def choose(channels: Mapping[str, ArrayLike], differentiate: Mapping[str, ArrayLike],
           dt: float, orders: tuple[int, ...], *, method: str = "auto",
           band: tuple[float, float] | None = None, tol: float = 1e-3,
           fir_tol: float = 1e-4) -> DerivativeChoice:
    """Choose the differentiator for a record (module docstring).

    Parameters
    ----------
    channels : mapping   the measured channels whose spectra set the band
    differentiate : mapping   the channels to be differentiated (periodicity is checked on them)
    dt : float  [s]
    orders : tuple of int   derivative orders needed (1, 2)
    method : str   ``auto``, ``savgol``, ``fir`` or ``periodic``
    band : (f_min, f_max) or None  [Hz]   the band to be accurate over (None: estimated)
    tol : float   Savitzky-Golay amplitude error allowed over the band
    fir_tol : float   FIR amplitude error allowed over the band
    """
    from joints.measure.channels import SAVGOL_MAX_WINDOW, savgol_design

    if method not in METHODS:
        raise InputError(f"derivatives method must be one of {', '.join(METHODS)}, got "
                         f"{method!r}")
    fs = 1.0 / dt
    nyq = 0.5 * fs
    n = min(np.asarray(y).shape[0] for y in differentiate.values())
    warnings: list[str] = []
    est = None
    if band is not None:
        f_band = float(band[1])
        if not 0 < f_band <= nyq:
            raise InputError(f"band: FMAX must be in (0, Nyquist = {nyq:g}] Hz, got {f_band!r}")
    else:
        est = estimate_band(channels, dt)
        f_band = est.f_max
        if est.reaches_nyquist:
            warnings.append(f"the spectra of {', '.join(est.reaches_nyquist)} show no noise "
                            f"floor below Nyquist ({nyq:g} Hz): content may reach Nyquist, "
                            f"where no differentiator is accurate (give --band to say)")
    f_band = max(f_band, 1e-9)
    per = periodicity(np.column_stack([np.asarray(y, dtype=float)
                                       for y in differentiate.values()]))
    default_f = 0.1 * fs
    chosen = method
    if method == "auto":
        if per.periodic:
            chosen, reason = "periodic", f"{per.periods} whole periods found"
        elif f_band <= default_f:
            chosen, reason = "savgol", f"band {f_band:.4g} Hz within fs/10"
        else:
            chosen = "savgol"
            try:
                for d in orders:
                    savgol_design(dt, f_band, d, tol, max_window=min(n, SAVGOL_MAX_WINDOW))
                reason = f"band {f_band:.4g} Hz above fs/10, Savitzky-Golay suffices"
            except InputError:
                chosen, reason = "fir", f"band {f_band:.4g} Hz beyond Savitzky-Golay"
    else:
        reason = "as asked"
        if method == "periodic" and not per.periodic:
            warnings.append("derivatives 'periodic' asked, but the record does not hold "
                            f"whole periods that agree (mismatch {per.mismatch:.2g} of the "
                            "rms); the ends of the derivative are wrong unless the record's "
                            "periodic extension is smooth")
    stencils: dict[int, object] = {}
    error: dict[int, float] = {}
    f_design = f_band
    if chosen == "periodic":
        f_design = nyq
        error = {d: 0.0 for d in orders}
    elif chosen == "savgol":
        f_design = max(default_f, f_band)
        for d in orders:
            try:
                st = savgol_design(dt, f_design, d, tol, max_window=min(n, SAVGOL_MAX_WINDOW))
            except InputError:
                f_design = default_f
                st = savgol_design(dt, f_design, d, tol, max_window=min(n, SAVGOL_MAX_WINDOW))
            stencils[d] = st
            error[d] = _savgol_error(st, d, dt, min(f_band, 0.999 * nyq))
    else:  # fir
        f_design = min(max(f_band, default_f), FIR_MAX_FRACTION * nyq)
        for d in orders:
            fst = fir_design(dt, f_design, d, fir_tol)
            stencils[d] = fst
            error[d] = float(np.abs(fst.response(np.linspace(f_band / 400, min(f_band, 0.999 * nyq),
                                                            400), dt) - 1).max())
    if chosen != "periodic" and f_band > f_design * (1 + 1e-9):
        worst = max(error.values()) if error else math.nan
        warnings.append(f"content reaches {f_band:.4g} Hz, beyond the {f_design:.4g} Hz the "
                        f"{chosen} differentiator is accurate to; its amplitude error there "
                        f"is {worst:.2g}" + ("" if chosen == "fir" else
                                             " (try --derivatives fir or periodic)"))
    return DerivativeChoice(method=chosen, f_band=float(f_band), f_design=float(f_design),
                            error=error, band=est, periods=per.periods,
                            warnings=tuple(warnings), reason=reason, stencils=stencils)
