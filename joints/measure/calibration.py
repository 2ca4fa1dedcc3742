"""Synchronisation and calibration of the four channels from a proof-mass record (the paper's).

The paper: "The entire measurement system was carefully calibrated for synchronization by
measuring the force, acceleration, velocity, and displacement of a 1 kg calibration proof mass.
Each of the signals was compared to the others ... to determine their relative time delay.
Using these results, later test data were time shifted", with the LVDT (displacement) as the
primary standard, the LVT (velocity) calibrated against it, the accelerometer against the LVT,
and the force from the proof mass.

Instrument model (the same as :mod:`joints.measure.instruments`): each measured channel is
``m_c(t) = g_c s_c(t - tau_c) + noise``, with gain ``g_c`` (measured / true) and delay
``tau_c`` [s].  Only relative delays can be known; they are given relative to the reference
channel (displacement ``x`` when recorded), whose gain is the primary standard
(``reference_gain``, 1 unless told).

Estimation (:func:`calibrate`).  On the proof mass ``M0`` held by a support of stiffness
``k_s`` and damping ``c_s`` (both 0 for a free mass; estimated, not assumed), the true
channels are, in the frequency domain, ``X``, ``V = j w X``, ``A = -w^2 X`` and
``F = (k_s + j w c_s - M0 w^2) X``.  The channels are first brought to a common quantity,
acceleration: ``d^2x/dt^2`` and ``dv/dt`` by zero-phase Savitzky-Golay stencils whose real
response ``(j w)^d R_d(w)`` is known exactly and kept in the model (comparing ``V`` with
``j w X`` directly would suffer the window's leakage at low frequency, where the spectrum of
``x`` falls as ``w^-4``).  With ``Phi_c`` the compared signal over ``X``, for every pair of
channels (i, j) the measured ratio is

    ``H_ij(w) = (g_j / g_i) exp(-j w (tau_j - tau_i)) Phi_j(w) / Phi_i(w)``:

a gain ratio and a linear phase whose slope is the relative delay.  ``H_ij`` is estimated per
frequency bin from Welch cross-spectra (Hann, 50 % overlap, linear detrend of each segment,
which also removes an accelerometer's slow drift) with a third channel ``k`` as instrument,
``H_ij = S_kj / S_ki`` (``S_kj = E[conj(K) J]``): the noises of i and j are independent of k,
so noise does not bias the ratio (an ``S_ij / S_ii`` estimate would be pulled low by the noise
of i).  Per bin the instrument with the best coherences is used, and only bins where both
coherences reach ``min_coherence`` enter, each weighted by the inverse of its variance
``[(1 - g_ki)/g_ki + (1 - g_kj)/g_kj] / (2 n_avg)`` (``g`` the squared coherences): so each
comparison counts where it is trustworthy -- velocity against displacement at low frequency,
force against acceleration where the proof mass's inertia dominates, and so on.  All pairs
are fitted at once (weighted nonlinear least squares on the complex ratios: every delay, log
gain and the support's ``k_s``, ``c_s``), which gives sub-sample delays from the phase slope
over hundreds of bins.  Uncertainties: a jackknife over 10 contiguous groups of segments (the
formal least-squares errors, which treat bins as independent, came out about half the real
scatter).  Quality: the reduced chi-square of the fit (about 1.5 on synthetic records: near
1 when a pure gain and delay explain every comparison within its noise; far above flags a
frequency-dependent delay or a nonlinear sensor) and the residual of each pair.

Measured on synthetic 60 s, 5 kHz records of a free 1 kg mass under a 2-200 Hz random force,
delays 0.06-0.47 ms, gains within 1.2 %, noise 0.5 % of each channel's RMS (20 seeds): delay
errors 0.78 us rms, 1.9 us at most; gain errors 4e-5 rms, 1e-4 at most; jackknife z-scores of
rms 1.0 (delays) and 1.1 (gains).  20 s records: 1.8 us rms.  On rig calibration runs
(``joints.rig.calibration_run``, ``paper_instruments``, 30 s at 5 kHz) below 1 us; 8 s at
2.5 kHz about 4 us rms (the precision goes as ``1 / sqrt(duration fs)``).

Correction (:func:`apply_calibration`): each channel is advanced by its delay with
:func:`shift` (windowed-sinc fractional delay, local, 65 taps), divided by its gain, and the
record is trimmed at both ends by the samples the shift could not compute from data.

Examples
--------
>>> import numpy as np
>>> t = np.arange(4000) / 5000.0
>>> y = np.sin(2 * np.pi * 40.0 * t)
>>> late = shift(y, 1.3e-4, 1 / 5000.0)            # the signal, 0.13 ms later
>>> m = shift_margin(1.3e-4, 1 / 5000.0)
>>> bool(np.abs(late - np.sin(2 * np.pi * 40.0 * (t - 1.3e-4)))[m:-m].max() < 1e-4)
True
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from joints.errors import InputError, NumericalError
from joints.io.files import write_json
from joints.io.record import CHANNELS, Record
from joints.measure.antialias import filter_from_dict, filter_to_dict
from joints.measure.channels import uniform_dt
from joints.measure.instruments import BesselFilter

Array = NDArray[np.float64]
FORMAT = "forcestate/calibration"
VERSION = 1
#: Half length of the fractional-delay filter [samples]; 2 L + 1 taps.
SHIFT_HALF_LENGTH = 32
#: Kaiser window parameter of the fractional-delay filter: response within 1.1e-5 of the
#: ideal delay up to 0.4 fs (measured), far below the 0.5 % noise of a real channel.
SHIFT_KAISER_BETA = 10.0
#: Order in which channels are preferred as the reference (the paper's primary standard first).
REFERENCE_ORDER = ("x", "v", "a", "force")
#: Contiguous groups of Welch segments for the jackknife uncertainties.
JACKKNIFE_GROUPS = 10
#: ``calibrate(method="auto")`` leaves the spectral fit for the time-domain one above this
#: reduced chi-square (about 1.5 on broadband random records; 18 on a three-tone multisine)
WELCH_CHI2_MAX = 4.0
#: ``"auto"`` uses the spectral fit only for a stationary drive: the power-weighted scatter of
#: the Welch segments' centroid frequencies, over the spread of the averaged spectrum, at most
#: this (measured: 0.06-0.16 for random drives of 4-20 s, 0.92-1.0 for sweeps and stepped
#: sines, whose segments each see a different part of the band)
WELCH_MAX_CENTROID_DRIFT = 0.4
#: ... and a broadband one: the averaged spectrum's participation ratio (effective number of
#: excited bins) at least this (measured: 93-380 for random drives of 4-20 s, 2-8 for
#: multisines of three tones, whose few bins leave the phase slope to leakage)
WELCH_MIN_BINS = 50.0


# ----------------------------------------------------------------------------- shifting


def shift_margin(delay: float, dt: float) -> int:
    """Samples at each end of a :func:`shift` result that are not computed from data alone."""
    return int(math.ceil(abs(delay) / dt)) + SHIFT_HALF_LENGTH


def _fractional_filter(frac: float) -> Array:
    k = np.arange(-SHIFT_HALF_LENGTH, SHIFT_HALF_LENGTH + 1)
    u = k - frac
    win = np.i0(SHIFT_KAISER_BETA * np.sqrt(np.clip(1 - (u / (SHIFT_HALF_LENGTH + 1)) ** 2,
                                                    0.0, None))) / np.i0(SHIFT_KAISER_BETA)
    h = np.sinc(u) * win
    return h / h.sum()  # exact at DC: a constant stays constant


def shift(signal: ArrayLike, delay: float, dt: float, *, single: bool = False) -> Array:
    """The signal delayed by ``delay`` [s]: ``out(t) = signal(t - delay)`` (negative: advanced).

    Band-limited interpolation: an integer shift plus a Kaiser-windowed sinc (``2 L + 1 = 65``
    taps, :data:`SHIFT_KAISER_BETA`) for the fraction of a sample, accurate to about 1e-5 of
    the amplitude up to 0.4 of the sample rate.  The record is extended by mirroring to keep
    the output length; the :func:`shift_margin` samples at each end depend on that
    extension and are not to be trusted.

    Parameters
    ----------
    signal : array (n,) or (n, N)   uniformly sampled, time first
    delay : float  [s]
    dt : float  [s]   sample interval
    single : bool   convolve in float32 (half the memory and time; the result, float64,
        then carries a rounding of ~1e-7 of the amplitude, far below the filter's 1e-5 and a
        measured channel's noise)

    Returns
    -------
    ndarray, the shape of ``signal``
    """
    y = np.asarray(signal, dtype=float)
    if y.ndim not in (1, 2):
        raise InputError(f"signal must be (n_samples,) or (n_samples, n_nodes), got {y.shape}")
    if not (isinstance(dt, (int, float, np.floating)) and dt > 0 and math.isfinite(dt)):
        raise InputError(f"dt must be a positive sample interval [s], got {dt!r}")
    if not (isinstance(delay, (int, float, np.floating)) and math.isfinite(delay)):
        raise InputError(f"delay must be a finite time [s], got {delay!r}")
    n = y.shape[0]
    steps = delay / dt
    n0 = int(round(steps))
    frac = steps - n0
    pad = SHIFT_HALF_LENGTH + abs(n0) + 1
    if pad >= n:
        raise InputError(f"a record of {n} samples is too short to shift by {delay:g} s "
                         f"(needs more than {pad} samples)")
    dtype = np.float32 if single else float
    ext = np.empty((n + 2 * pad,) + y.shape[1:], dtype)
    ext[:pad] = y[pad:0:-1]
    ext[pad:pad + n] = y
    ext[pad + n:] = y[-2:-pad - 2:-1]
    from scipy.signal import oaconvolve

    h = _fractional_filter(frac).astype(dtype).reshape((-1,) + (1,) * (y.ndim - 1))
    full = oaconvolve(ext, h, mode="full", axes=0) if y.ndim > 1 else oaconvolve(ext, h.ravel())
    del ext
    # out[n] = sum_k h[k] y[n - n0 - k]  ->  index n - n0 + L in the full convolution of ext
    start = pad - n0 + SHIFT_HALF_LENGTH
    out = full[start:start + n]
    return out.astype(float) if single else out


# ----------------------------------------------------------------------------- the noun


@dataclass(frozen=True)
class Calibration:
    """Relative delays and gains of the channels, from a proof-mass record.

    Convention: a measured channel is ``g_c s_c(t - tau_c)``; :func:`apply_calibration`
    advances it by ``tau_c`` and divides by ``g_c``.

    Parameters
    ----------
    delay : dict  [s]        per channel, relative to ``reference`` (0 there); > 0 lags
    gain : dict  [-]         per channel, measured / true
    delay_std, gain_std : dict   standard errors (the reference's gain carries
        ``reference_gain_std``, its delay 0)
    reference : str          channel the delays are relative to (``"x"``: the LVDT)
    proof_mass : float  [kg]
    support_k, support_k_std : float  [N/m]      stiffness holding the proof mass
    support_c, support_c_std : float  [N s/m]    damping holding the proof mass
    band : tuple  [Hz]       the frequency range the comparisons used
    quality : dict           ``chi2_red`` (reduced chi-square of the fit), ``pairs`` (per pair:
        bins used, their frequency span, rms of the normalised residual), ``n_bins``,
        ``n_averages``
    source : str             the calibration record
    antialias : BesselFilter or None   the anti-alias filter of every channel, declared by
        the user; :func:`apply_calibration` removes it (:mod:`joints.measure.antialias`),
        which a nonlinear law needs (a common filter does not commute with it)
    """

    delay: Mapping[str, float]
    gain: Mapping[str, float]
    delay_std: Mapping[str, float]
    gain_std: Mapping[str, float]
    reference: str = "x"
    proof_mass: float = float("nan")
    support_k: float = 0.0
    support_k_std: float = 0.0
    support_c: float = 0.0
    support_c_std: float = 0.0
    band: tuple[float, float] = (0.0, 0.0)
    quality: Mapping[str, Any] = field(default_factory=dict, compare=False)
    source: str = "<memory>"
    antialias: BesselFilter | None = None

    def __post_init__(self) -> None:
        if self.antialias is not None and not isinstance(self.antialias, BesselFilter):
            raise InputError(f"calibration: antialias must be a BesselFilter or None, got "
                             f"{self.antialias!r}")
        chans = set(self.delay)
        for name in ("gain", "delay_std", "gain_std"):
            if set(getattr(self, name)) != chans:
                raise InputError(f"calibration: {name} must name the channels of delay "
                                 f"{sorted(chans)}, got {sorted(getattr(self, name))}")
        for c in chans:
            if c not in CHANNELS:
                raise InputError(f"calibration: unknown channel {c!r} (known: "
                                 f"{', '.join(CHANNELS)})")
            for name in ("delay", "gain", "delay_std", "gain_std"):
                val = getattr(self, name)[c]
                if isinstance(val, bool) or not isinstance(val, (int, float, np.floating)) \
                        or not math.isfinite(val):
                    raise InputError(f"calibration: {name}[{c!r}] must be a finite number, "
                                     f"got {val!r}")
            if self.gain[c] == 0:
                raise InputError(f"calibration: gain[{c!r}] must be non-zero")
        if self.reference not in chans:
            raise InputError(f"calibration: reference {self.reference!r} is not one of the "
                             f"channels {sorted(chans)}")
        for name in ("delay", "gain", "delay_std", "gain_std"):
            object.__setattr__(self, name, {c: float(v) for c, v in getattr(self, name).items()})

    @property
    def channels(self) -> tuple[str, ...]:
        """The calibrated channels, in record order."""
        return tuple(c for c in CHANNELS if c in self.delay)

    def to_dict(self) -> dict[str, Any]:
        """The JSON form (``"format": "forcestate/calibration"``)."""
        return {"format": FORMAT, "version": VERSION, "reference": self.reference,
                "proof_mass": self.proof_mass,
                "channels": {c: {"delay": self.delay[c], "delay_std": self.delay_std[c],
                                 "gain": self.gain[c], "gain_std": self.gain_std[c]}
                             for c in self.channels},
                "support": {"k": self.support_k, "k_std": self.support_k_std,
                            "c": self.support_c, "c_std": self.support_c_std},
                "band": list(self.band), "quality": _jsonable(self.quality),
                "source": self.source,
                "antialias": None if self.antialias is None else filter_to_dict(self.antialias)}

    @classmethod
    def from_dict(cls, d: Mapping[str, Any], source: str = "<dict>") -> Calibration:
        """Inverse of :meth:`to_dict`; errors name ``source`` and the field."""
        if not isinstance(d, Mapping) or d.get("format") != FORMAT:
            raise InputError(f"{source}: not a calibration file (\"format\" must be "
                             f"{FORMAT!r})")
        if d.get("version") != VERSION:
            raise InputError(f"{source}: unsupported calibration version {d.get('version')!r}")
        chans = d.get("channels")
        if not isinstance(chans, Mapping) or not chans:
            raise InputError(f"{source}: \"channels\" must be a non-empty object")
        try:
            cols = {key: {c: v[key] for c, v in chans.items()}
                    for key in ("delay", "gain", "delay_std", "gain_std")}
        except (KeyError, TypeError) as exc:
            raise InputError(f"{source}: every channel needs delay, delay_std, gain, gain_std "
                             f"(missing {exc})") from None
        sup = d.get("support", {}) or {}
        band = d.get("band", [0.0, 0.0])
        aa = d.get("antialias")
        antialias = None if aa is None else filter_from_dict(aa, source)
        try:
            return cls(**cols, reference=d.get("reference", "x"),
                       proof_mass=float(d.get("proof_mass", float("nan"))),
                       support_k=float(sup.get("k", 0.0)), support_k_std=float(sup.get("k_std", 0.0)),
                       support_c=float(sup.get("c", 0.0)), support_c_std=float(sup.get("c_std", 0.0)),
                       band=(float(band[0]), float(band[1])), quality=dict(d.get("quality", {})),
                       source=str(d.get("source", source)), antialias=antialias)
        except InputError as exc:
            raise InputError(f"{source}: {exc}") from None
        except (TypeError, ValueError, IndexError) as exc:
            raise InputError(f"{source}: bad calibration field ({exc})") from None


def _jsonable(obj: Any) -> Any:
    if isinstance(obj, Mapping):
        return {str(k): _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_jsonable(v) for v in obj]
    if isinstance(obj, (np.floating, float)):
        return float(obj) if math.isfinite(obj) else None
    if isinstance(obj, np.integer):
        return int(obj)
    return obj


def nominal_calibration(channels: tuple[str, ...] | list[str] = CHANNELS, *,
                        antialias: BesselFilter | None = None,
                        source: str = "<declared>") -> Calibration:
    """A calibration of channels known to be synchronous and exact (delays 0, gains 1), that
    only removes a declared anti-alias filter ``antialias`` from every channel.

    Parameters
    ----------
    channels : sequence of str   among force, x, v, a
    antialias : BesselFilter or None
    source : str
    """
    chans = [c for c in CHANNELS if c in channels]
    bad = [c for c in channels if c not in CHANNELS]
    if bad or not chans:
        raise InputError(f"nominal_calibration: channels must be among {', '.join(CHANNELS)}, "
                         f"got {list(channels)!r}")
    ref = next(c for c in REFERENCE_ORDER if c in chans)
    zero = {c: 0.0 for c in chans}
    return Calibration(delay=zero, gain={c: 1.0 for c in chans}, delay_std=zero,
                       gain_std=zero, reference=ref, source=source, antialias=antialias,
                       quality={"method": "declared"})


def save_calibration(cal: Calibration, path: str | os.PathLike[str]) -> None:
    """Write a calibration as JSON, atomically."""
    if not isinstance(cal, Calibration):
        raise InputError(f"cal: expected a Calibration, got {type(cal).__name__}")
    d = cal.to_dict()
    if not math.isfinite(d["proof_mass"]):
        d["proof_mass"] = None
    write_json(path, d)


def load_calibration(path: str | os.PathLike[str]) -> Calibration:
    """Read a calibration JSON file written by :func:`save_calibration`."""
    p = Path(path)
    if not p.exists():
        raise InputError(f"{p}: no such file")
    try:
        d = json.loads(p.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise InputError(f"{p}: not JSON ({exc})") from None
    if isinstance(d, dict) and d.get("proof_mass") is None:
        d = {**d, "proof_mass": float("nan")}
    return Calibration.from_dict(d, source=str(p))


# ----------------------------------------------------------------------------- estimation


@dataclass(frozen=True)
class _Spectra:
    f: Array                   # (nf,) [Hz]
    s: NDArray[np.complex128]  # (nf, C, C): s[:, i, j] = E[conj(X_i) X_j]
    n_avg: float               # effective number of independent averages
    groups: NDArray[np.complex128]  # (G, nf, C, C) sums over G contiguous groups of segments
    counts: Array              # (G,) segments per group

    def leave_out(self, g: int) -> _Spectra:
        """The spectra without group ``g`` (for the jackknife)."""
        total = self.groups.sum(axis=0) - self.groups[g]
        n = self.counts.sum() - self.counts[g]
        return _Spectra(self.f, total / n, self.n_avg * n / self.counts.sum(), self.groups[:0],
                        self.counts[:0])


def _welch(sig: Array, dt: float, nperseg: int, n_groups: int) -> _Spectra:
    """Cross-spectral matrix of the columns of ``sig``: Hann, 50 % overlap, linear detrend.

    The segment products are also summed over ``n_groups`` contiguous groups of segments,
    from which :func:`calibrate` takes its jackknife uncertainties.
    """
    from scipy.signal import detrend

    n = sig.shape[0]
    step = nperseg // 2
    nseg = (n - nperseg) // step + 1
    win = np.hanning(nperseg + 2)[1:-1]
    f = np.asarray(np.fft.rfftfreq(nperseg, dt), dtype=float)
    nc = sig.shape[1]
    group_of = np.minimum(np.arange(nseg) * n_groups // nseg, n_groups - 1)
    groups = np.zeros((n_groups, f.size, nc, nc), dtype=complex)
    chunk = max(1, int(2e7 // (nperseg * nc)))  # bound the memory of the segments
    for first in range(0, nseg, chunk):
        seg = np.arange(first, min(nseg, first + chunk))
        idx = (seg * step)[:, None] + np.arange(nperseg)
        segs = detrend(sig[idx], axis=1, type="linear")  # accelerometer drift and offsets
        spec = np.fft.rfft(segs * win[None, :, None], axis=1)
        prod = np.einsum("sfi,sfj->sfij", spec.conj(), spec)
        np.add.at(groups, group_of[seg], prod)
    counts = np.bincount(group_of, minlength=n_groups).astype(float)
    # Hann with 50 % overlap: neighbouring segments correlate by 0.167 in the estimate
    return _Spectra(f=f, s=groups.sum(axis=0) / nseg, n_avg=nseg / (1 + 2 * 0.167 ** 2),
                    groups=groups, counts=counts)


def _phi(name: str, om: Array, m0: float, k_s: float, c_s: float,
         resp: Mapping[str, Array] | None = None) -> NDArray[np.complexfloating[Any, Any]]:
    """Compared signal over true displacement, ``Phi_c(w)``.

    The comparisons are made between acceleration-like signals: ``d^2x/dt^2`` and ``dv/dt``
    (zero-phase Savitzky-Golay derivatives of known real response ``(j w)^d R_d(w)``), ``a``,
    and ``F = (k_s + j w c_s - M0 w^2) X``.  ``resp`` holds ``R_d`` at ``om`` for x and v
    (None: ideal derivatives).
    """
    jw = 1j * om
    r = resp or {}
    if name == "x":
        return jw ** 2 * r.get("x", 1.0)
    if name == "v":
        return jw ** 2 * r.get("v", 1.0)
    if name == "a":
        return jw ** 2
    return k_s + c_s * jw + m0 * jw ** 2


def _response(window: int, polyorder: int, deriv: int, dt: float, om: Array) -> Array:
    """Real ``R_d(w)`` of the centre Savitzky-Golay stencil: response ``(j w)^d R_d(w)``."""
    from joints.measure.channels import _savgol_centre

    c = _savgol_centre(window, polyorder, deriv, dt)
    k = (np.arange(window) - window // 2) * dt
    h = np.exp(1j * np.outer(om, k)) @ c
    return np.real(h / (1j * om) ** deriv)


@dataclass(frozen=True)
class _Pair:
    i: int
    j: int
    om: Array                        # [rad/s] of the bins used
    h: NDArray[np.complex128]        # measured ratio j / i
    sigma: Array                     # std of the relative error of h
    resp: Mapping[str, Array] = field(default_factory=dict)  # R_d of x and v at om


def _pairs(spec: _Spectra, names: list[str], band: tuple[float, float],
           min_coherence: float) -> list[_Pair]:
    s = spec.s
    auto = np.real(np.einsum("fii->fi", s))
    coh = np.abs(s) ** 2 / (auto[:, :, None] * auto[:, None, :] + 1e-300)
    in_band = (spec.f >= band[0]) & (spec.f <= band[1]) & (spec.f > 0)
    out = []
    nc = len(names)
    for i in range(nc):
        for j in range(i + 1, nc):
            others = [k for k in range(nc) if k not in (i, j)]
            if others:
                # per bin, the instrument whose coherences give the smallest variance
                var = np.stack([(1 - coh[:, k, i]) / np.maximum(coh[:, k, i], 1e-12)
                                + (1 - coh[:, k, j]) / np.maximum(coh[:, k, j], 1e-12)
                                for k in others], axis=1)
                best = np.argmin(var, axis=1)
                kk = np.asarray(others)[best]
                rows = np.arange(spec.f.size)
                h = s[rows, kk, j] / (s[rows, kk, i] + 1e-300)
                ok = (coh[rows, kk, i] >= min_coherence) & (coh[rows, kk, j] >= min_coherence)
                v = var[rows, best]
            else:
                # two channels only: geometric estimate, biased by noise where coherence is low
                h = np.sqrt(auto[:, j] / np.maximum(auto[:, i], 1e-300)) * np.exp(
                    1j * np.angle(s[:, i, j]))
                ok = coh[:, i, j] >= min_coherence
                v = 2 * (1 - coh[:, i, j]) / np.maximum(coh[:, i, j], 1e-12)
            sel = ok & in_band
            if sel.sum() < 3:
                continue
            sigma = np.sqrt(np.maximum(v[sel], 1e-16) / (2 * spec.n_avg))
            out.append(_Pair(i, j, 2 * np.pi * spec.f[sel], h[sel], sigma))
    return out


def _initial(pair: _Pair, names: list[str], m0: float, support: bool,
             max_delay: float) -> tuple[float, float, float, float, float]:
    """Start of one pair: (log |gain ratio|, delay difference [s], sign, k_s, c_s).

    Variable projection over the delay: for a trial ``dtau`` the ratio with the known physics
    divided out, ``y = z exp(j w dtau)``, is linear in real unknowns -- ``G`` for two motion
    channels, ``G (1, c_s / M0, k_s / M0)`` on the basis ``(1, 1 / (j w), 1 / (j w)^2)`` when the
    force is compared (its support resonance makes phase unwrapping fail).  The delay is
    searched on a grid fine enough for the highest bin (0.3 rad a step) over ``+-max_delay``
    and refined by a bounded scalar search.
    """
    from scipy.optimize import minimize_scalar

    z = pair.h / (_phi(names[pair.j], pair.om, m0, 0.0, 0.0, pair.resp)
                  / _phi(names[pair.i], pair.om, m0, 0.0, 0.0, pair.resp))
    jw = 1j * pair.om
    with_support = support and names[pair.j] == "force"
    basis = np.column_stack([np.ones_like(jw), 1 / jw, 1 / jw ** 2] if with_support
                            else [np.ones_like(jw)])
    wgt = 1.0 / (np.abs(z) * pair.sigma) ** 2  # sigma is relative: the error of z is |z| sigma
    sw = np.sqrt(np.concatenate([wgt, wgt]))
    b = np.vstack([basis.real, basis.imag]) * sw[:, None]
    pinv = np.linalg.pinv(b)

    def cost(taus: Array) -> tuple[Array, Array]:
        y = z[None, :] * np.exp(1j * np.outer(taus, pair.om))
        ys = np.hstack([y.real, y.imag]) * sw[None, :]
        theta = ys @ pinv.T
        return np.sum((ys - theta @ b.T) ** 2, axis=1), theta

    step = 0.3 / pair.om.max()
    grid = np.arange(-max_delay, max_delay + step, step)
    costs = np.concatenate([cost(grid[k:k + 512])[0] for k in range(0, grid.size, 512)])
    best = grid[int(np.argmin(costs))]
    res = minimize_scalar(lambda tau: float(cost(np.array([tau]))[0][0]),
                          bounds=(best - step, best + step), method="bounded",
                          options={"xatol": 1e-3 * step})
    dtau_neg = float(res.x)  # y = z exp(+j w dtau): the model's delay is +dtau
    theta = cost(np.array([dtau_neg]))[1][0]
    g = float(theta[0])
    if g == 0.0:
        g = 1e-300
    k_s = float(theta[2] / g * m0) if with_support else 0.0
    c_s = float(theta[1] / g * m0) if with_support else 0.0
    return math.log(abs(g)), dtau_neg, math.copysign(1.0, g), k_s, c_s


@dataclass(frozen=True)
class _Problem:
    """What the calibration fit needs besides the spectra."""

    names: list[str]
    ref: int
    m0: float
    dt: float
    band: tuple[float, float]
    min_coherence: float
    stencils: Mapping[str, Any]
    support: bool
    df: float
    source: str

    @property
    def free(self) -> list[int]:
        return [c for c in range(len(self.names)) if c != self.ref]

    @property
    def k_scale(self) -> float:
        return self.m0 * (2 * np.pi * max(self.band[0], self.df)) ** 2

    @property
    def c_scale(self) -> float:
        return self.m0 * 2 * np.pi * max(self.band[0], self.df)

    def unpack(self, theta: Array) -> tuple[Array, Array, float, float]:
        """(log gains, delays [s], k_s [N/m], c_s [N s/m]) from the fitted vector."""
        free = self.free
        lg = np.zeros(len(self.names))
        tau = np.zeros(len(self.names))
        lg[free] = theta[:len(free)]
        tau[free] = theta[len(free):2 * len(free)] * self.dt
        k_s = float(theta[2 * len(free)] * self.k_scale) if self.support else 0.0
        c_s = float(theta[2 * len(free) + 1] * self.c_scale) if self.support else 0.0
        return lg, tau, k_s, c_s


@dataclass(frozen=True)
class _Fit:
    theta: Array
    std: Array          # formal standard errors, scaled by the reduced chi-square if > 1
    chi2_red: float
    sign: Array
    pairs: list[_Pair]
    sol: Any


def _solve(pb: _Problem, spec: _Spectra, theta0: Array | None) -> _Fit:
    """Weighted nonlinear least squares of every pair's ratio (module docstring)."""
    from scipy.optimize import least_squares

    names, src, band = pb.names, pb.source, pb.band
    pairs = _pairs(spec, names, band, pb.min_coherence)
    pairs = [dataclasses.replace(p, resp={c: _response(st.window, st.polyorder, st.deriv,
                                                       pb.dt, p.om)
                                          for c, st in pb.stencils.items()})
             for p in pairs]
    if not pairs:
        raise NumericalError(f"{src}: no pair of channels is coherent (squared coherence >= "
                             f"{pb.min_coherence}) anywhere in {band[0]:.3g}..{band[1]:.3g} "
                             f"Hz; is the proof mass excited over a broad band?")
    r, free = pb.ref, pb.free
    connected = {r}
    for _ in names:
        for p in pairs:
            if p.i in connected or p.j in connected:
                connected |= {p.i, p.j}
    missing = [names[c] for c in free if c not in connected]
    if missing:
        raise NumericalError(f"{src}: channels {missing} are coherent with no other channel "
                             f"in {band[0]:.3g}..{band[1]:.3g} Hz; they cannot be calibrated")
    # start: chain the pairwise estimates out from the reference; the signs (a channel wired
    # the wrong way round) are fixed here and not fitted
    lg0, tau0, sign = {r: 0.0}, {r: 0.0}, {r: 1.0}
    max_delay = min(0.01, (spec.f.size - 1) * 2 * pb.dt / 8)
    pair_init = {(p.i, p.j): _initial(p, names, pb.m0, pb.support, max_delay) for p in pairs}
    supports = [(v[3], v[4]) for (i, j), v in pair_init.items() if names[j] == "force"]
    # motion pairs first: they are the surest links of the chain
    pairs_in_order = sorted(pairs, key=lambda p: names[p.j] == "force")
    while len(lg0) < len(names):
        for p in pairs_in_order:
            lg, dtau, sg, _, _ = pair_init[(p.i, p.j)]
            if p.i in lg0 and p.j not in lg0:
                lg0[p.j], tau0[p.j], sign[p.j] = lg0[p.i] + lg, tau0[p.i] + dtau, sign[p.i] * sg
            elif p.j in lg0 and p.i not in lg0:
                lg0[p.i], tau0[p.i], sign[p.i] = lg0[p.j] - lg, tau0[p.j] - dtau, sign[p.j] * sg
    sgn = np.array([sign[c] for c in range(len(names))])
    if theta0 is None:
        k0 = float(np.median([k for k, _ in supports])) if supports else 0.0
        c0 = float(np.median([c for _, c in supports])) if supports else 0.0
        theta0 = np.concatenate([[lg0[c] for c in free], [tau0[c] / pb.dt for c in free],
                                 [k0 / pb.k_scale, c0 / pb.c_scale] if pb.support else []])

    def residuals(theta: Array) -> Array:
        lg, tau, k_s, c_s = pb.unpack(theta)
        res = []
        for p in pairs:
            model = (sgn[p.j] * sgn[p.i]
                     * np.exp(lg[p.j] - lg[p.i] - 1j * p.om * (tau[p.j] - tau[p.i]))
                     * _phi(names[p.j], p.om, pb.m0, k_s, c_s, p.resp)
                     / _phi(names[p.i], p.om, pb.m0, k_s, c_s, p.resp))
            e = (p.h / model - 1.0) / (p.sigma / math.sqrt(2.0))
            res.append(e.real)
            res.append(e.imag)
        return np.concatenate(res)

    sol = least_squares(residuals, theta0, method="lm", x_scale="jac")
    if not sol.success:
        raise NumericalError(f"{src}: the calibration fit did not converge ({sol.message})")
    n_res, n_par = sol.fun.size, sol.x.size
    chi2_red = float(np.sum(sol.fun ** 2) / max(n_res - n_par, 1))
    try:
        cov = np.linalg.inv(sol.jac.T @ sol.jac) * max(chi2_red, 1.0)
    except np.linalg.LinAlgError:
        raise NumericalError(f"{src}: the calibration fit is singular (channels not "
                             f"separable in {band[0]:.3g}..{band[1]:.3g} Hz)") from None
    return _Fit(theta=sol.x, std=np.sqrt(np.diag(cov)), chi2_red=chi2_red, sign=sgn,
                pairs=pairs, sol=sol)


def calibrate(cal_record: Record, proof_mass: float, *, reference: str | None = None,
              reference_gain: float = 1.0, reference_gain_std: float = 0.0,
              band: tuple[float, float] | None = None, nperseg: int | None = None,
              min_coherence: float = 0.8, support: bool = True,
              method: str = "auto", antialias: BesselFilter | None = None) -> Calibration:
    """Relative delays and gains of the channels of a proof-mass calibration record.

    Two estimators: ``"welch"``, the coherence-weighted spectral fit of this module (for a
    broadband random drive), and ``"time"``, the time-domain joint fit of
    :mod:`joints.measure.calibration_fit` (any drive of more than one frequency: multisine,
    sweep, stepped sines, random).  ``"auto"`` decides from the drive itself
    (:func:`drive_character`): the spectral fit needs a stationary drive (every Welch segment
    sees the same spectrum; a sweep or stepped sines put each frequency in one or two
    segments, so the coherences, the weights and the jackknife are computed from far fewer
    averages than they assume) and a broadband one (a few tones leave few coherent bins, and
    leakage then biases the phase slope).  Otherwise, or when the spectral fit fails or its
    reduced chi-square exceeds :data:`WELCH_CHI2_MAX`, the time-domain fit is used;
    ``quality["method"]`` says which was used, ``quality["drive"]`` what was measured, and
    ``quality["warnings"]`` what the user must be told.

    Parameters
    ----------
    cal_record : Record
        The proof mass driven by a broadband force, every channel to be calibrated recorded
        (``force`` and at least one motion channel; all four as in the paper is best).
    proof_mass : float  [kg]   the known calibration mass ``M0`` (the paper: 1 kg)
    reference : str or None   channel the delays are relative to and whose gain is the
        standard: ``"x"`` (the LVDT) when recorded, else the first of v, a, force
    reference_gain, reference_gain_std : float   its gain (measured / true), e.g. from a
        micrometer calibration; 1 and 0 unless told
    band : (float, float) or None  [Hz]   frequencies the comparisons may use (default:
        from the third bin to 0.2 fs); within it only bins whose coherences reach
        ``min_coherence`` are used
    nperseg : int or None   Welch segment length (default: about 2 s of record, at least 8
        segments)
    min_coherence : float   squared coherence a bin needs to enter a comparison
    support : bool   estimate a support stiffness and damping of the proof mass (else 0)
    method : str   ``"auto"``, ``"welch"`` or ``"time"``
    antialias : BesselFilter or None   the anti-alias filter of every channel (the same on
        each, as the paper's), declared: kept in the calibration, which then removes it when
        applied.  A filter common to every channel leaves the relative delays and gains
        unchanged, so they are estimated as without it.

    Returns
    -------
    Calibration

    Raises
    ------
    InputError   bad arguments, or a record that cannot determine the delays (a single
        frequency; the message names the record and says why)
    """
    if method not in ("auto", "welch", "time"):
        raise InputError(f"method must be 'auto', 'welch' or 'time', got {method!r}")
    if antialias is not None:
        if not isinstance(antialias, BesselFilter):
            raise InputError(f"antialias must be a BesselFilter or None, got {antialias!r}")
        cal = calibrate(cal_record, proof_mass, reference=reference,
                        reference_gain=reference_gain, reference_gain_std=reference_gain_std,
                        band=band, nperseg=nperseg, min_coherence=min_coherence,
                        support=support, method=method)
        return dataclasses.replace(cal, antialias=antialias)
    if method == "time":
        return _calibrate_time(cal_record, proof_mass, reference, reference_gain,
                               reference_gain_std, band, support, [])
    drive = None
    if method == "auto" and isinstance(cal_record, Record):
        drive = drive_character(cal_record, nperseg=nperseg, band=band)
        if drive is not None and not (drive["centroid_drift"] <= WELCH_MAX_CENTROID_DRIFT
                                      and drive["bins"] >= WELCH_MIN_BINS):
            why = ("not stationary (Welch segments' centroid frequencies scatter by "
                   f"{drive['centroid_drift']:.2f} of the spectrum's spread)"
                   if drive["centroid_drift"] > WELCH_MAX_CENTROID_DRIFT else
                   f"not broadband ({drive['bins']:.3g} effective frequency bins)")
            cal = _calibrate_time(cal_record, proof_mass, reference, reference_gain,
                                  reference_gain_std, band, support, [])
            return dataclasses.replace(cal, quality={
                **cal.quality, "drive": drive,
                "method_reason": f"the drive is {why}: time-domain fit"})
    try:
        cal = _calibrate_welch(cal_record, proof_mass, reference=reference,
                               reference_gain=reference_gain,
                               reference_gain_std=reference_gain_std, band=band,
                               nperseg=nperseg, min_coherence=min_coherence, support=support)
    except NumericalError as exc:
        if method == "welch":
            raise
        return _calibrate_time(cal_record, proof_mass, reference, reference_gain,
                               reference_gain_std, band, support,
                               [f"spectral estimate failed ({exc}); time-domain fit used"])
    chi2 = float(cal.quality.get("chi2_red", 0.0))
    if method == "auto" and chi2 > WELCH_CHI2_MAX:
        return _calibrate_time(cal_record, proof_mass, reference, reference_gain,
                               reference_gain_std, band, support,
                               [f"spectral estimate rejected (reduced chi-square {chi2:.3g}); "
                                "time-domain fit used"])
    warns = []
    if chi2 > WELCH_CHI2_MAX:
        warns.append(f"calibration record {cal.source}: reduced chi-square {chi2:.3g} of the "
                     "spectral fit (far above 1): its gains and delays are not to be trusted")
    extra = {"drive": drive} if drive is not None else {}
    return dataclasses.replace(cal, quality={**cal.quality, "method": "welch",
                                             "warnings": warns, **extra})


def drive_character(cal_record: Record, *, nperseg: int | None = None,
                    band: tuple[float, float] | None = None) -> dict[str, float] | None:
    """How stationary and how broadband a calibration record's drive is.

    The drive is the force channel (else the acceleration, velocity or displacement), cut
    in the Welch segments of the spectral fit (Hann, 50 % overlap, linear detrend).  With
    ``P_s(f)`` the power of segment ``s`` and ``P(f)`` their mean, over the band:

    - ``centroid_drift``: the power-weighted standard deviation over the segments of their
      centroid frequencies, over the spread (standard deviation) of ``P``: near 0 for a
      stationary drive (random, multisine), near 1 for a sweep or stepped sines;
    - ``bins``: the participation ratio ``(sum P)^2 / sum P^2``, the effective number of
      excited bins: hundreds for a broadband drive, a few per tone for a multisine.

    Parameters
    ----------
    cal_record : Record
    nperseg : int or None   Welch segment length (default: that of :func:`calibrate`)
    band : (float, float) or None  [Hz]   (default: from the third bin to 0.2 fs)

    Returns
    -------
    dict with ``centroid_drift``, ``bins``, ``segments``; None when the record is too short
    for four segments or the drive has no power in the band
    """
    from scipy.signal import detrend

    name = next((c for c in ("force", "a", "v", "x") if getattr(cal_record, c) is not None),
                None)
    if name is None:
        return None
    y = np.asarray(getattr(cal_record, name), dtype=float)
    dt = uniform_dt(cal_record.t, cal_record.source)
    fs, n = 1.0 / dt, y.size
    seg = _default_nperseg(fs, n) if nperseg is None else int(nperseg)
    step = max(seg // 2, 1)
    nseg = (n - seg) // step + 1 if n >= seg else 0
    if nseg < 4:
        return None
    lo, hi = (3 * fs / seg, 0.2 * fs) if band is None else (float(band[0]), float(band[1]))
    win = np.hanning(seg + 2)[1:-1]
    f = np.fft.rfftfreq(seg, dt)
    sel = (f >= lo) & (f <= hi) & (f > 0)
    idx = (np.arange(nseg) * step)[:, None] + np.arange(seg)
    p = np.abs(np.fft.rfft(detrend(y[idx], axis=1) * win, axis=1)[:, sel]) ** 2
    f = f[sel]
    pm = p.mean(axis=0)
    tot = float(pm.sum())
    if not tot > 0:
        return None
    mu = float(np.sum(f * pm) / tot)
    spread = math.sqrt(float(np.sum((f - mu) ** 2 * pm) / tot))
    ps = p.sum(axis=1)
    cent = (p @ f) / np.maximum(ps, 1e-300)
    w = ps / ps.sum()
    drift = math.sqrt(float(np.sum(w * (cent - mu) ** 2))) / spread if spread > 0 else 0.0
    return {"centroid_drift": drift, "bins": tot ** 2 / float(np.sum(pm ** 2)),
            "segments": float(nseg)}


def _default_nperseg(fs: float, n: int) -> int:
    """Welch segment length: about 2 s of record, at least 8 segments (down to 64 samples)."""
    nperseg = 1 << int(round(math.log2(2.0 * fs)))
    while nperseg > 64 and (n - nperseg) // (nperseg // 2) + 1 < 8:
        nperseg //= 2
    return nperseg


def _calibrate_time(cal_record: Record, proof_mass: float, reference: str | None,
                    reference_gain: float, reference_gain_std: float,
                    band: tuple[float, float] | None, support: bool,
                    notes: list[str]) -> Calibration:
    """:func:`calibrate` by the time-domain fit (:mod:`joints.measure.calibration_fit`)."""
    from joints.measure.calibration_fit import fit_time_domain

    if not isinstance(cal_record, Record):
        raise InputError(f"cal_record: expected a Record, got {type(cal_record).__name__}")
    src = cal_record.source
    if isinstance(proof_mass, bool) or not isinstance(proof_mass, (int, float, np.floating)) \
            or not (proof_mass > 0 and math.isfinite(proof_mass)):
        raise InputError(f"proof_mass must be a positive mass [kg], got {proof_mass!r}")
    names = [c for c in ("x", "v", "a", "force") if getattr(cal_record, c) is not None]
    if len(names) < 2:
        raise InputError(f"{src}: a calibration needs at least two channels, got {names}")
    ref = reference if reference is not None else next(c for c in REFERENCE_ORDER if c in names)
    if ref not in names:
        raise InputError(f"{src}: reference channel {ref!r} is not in the record ({names})")
    fit = fit_time_domain(cal_record, float(proof_mass), reference=ref, support=support,
                          band=band)
    g_ref = float(reference_gain)
    gain = {c: fit.gain[c] * g_ref for c in names}
    gain_std = {c: (abs(float(reference_gain_std)) if c == ref else
                    abs(gain[c]) * math.hypot(fit.gain_std[c] / abs(fit.gain[c]),
                                              reference_gain_std / g_ref)) for c in names}
    quality = {"chi2_red": fit.chi2_red, "method": "time", "equations": fit.equations,
               "frequency_spread": fit.spread, "formal_delay_std": fit.formal_delay_std,
               "warnings": list(notes) + list(fit.warnings)}
    return Calibration(delay=dict(fit.delay), gain=gain, delay_std=dict(fit.delay_std),
                       gain_std=gain_std, reference=ref, proof_mass=float(proof_mass),
                       support_k=fit.support_k, support_k_std=fit.support_k_std,
                       support_c=fit.support_c, support_c_std=fit.support_c_std,
                       band=fit.band, quality=quality, source=src)


def _calibrate_welch(cal_record: Record, proof_mass: float, *, reference: str | None = None,
                     reference_gain: float = 1.0, reference_gain_std: float = 0.0,
                     band: tuple[float, float] | None = None, nperseg: int | None = None,
                     min_coherence: float = 0.8, support: bool = True) -> Calibration:
    """:func:`calibrate` by the coherence-weighted spectral fit (module docstring)."""
    if not isinstance(cal_record, Record):
        raise InputError(f"cal_record: expected a Record, got {type(cal_record).__name__}")
    src = cal_record.source
    if isinstance(proof_mass, bool) or not isinstance(proof_mass, (int, float, np.floating)) \
            or not (proof_mass > 0 and math.isfinite(proof_mass)):
        raise InputError(f"proof_mass must be a positive mass [kg], got {proof_mass!r}")
    if not 0 < min_coherence < 1:
        raise InputError(f"min_coherence must be in (0, 1), got {min_coherence!r}")
    if isinstance(reference_gain, bool) or not isinstance(reference_gain, (int, float)) \
            or reference_gain == 0 or not math.isfinite(reference_gain):
        raise InputError(f"reference_gain must be a non-zero number, got {reference_gain!r}")
    m0 = float(proof_mass)
    names = [c for c in ("x", "v", "a", "force") if getattr(cal_record, c) is not None]
    if len(names) < 2:
        raise InputError(f"{src}: a calibration needs at least two channels, got {names}")
    ref = reference if reference is not None else next(c for c in REFERENCE_ORDER if c in names)
    if ref not in names:
        raise InputError(f"{src}: reference channel {ref!r} is not in the record ({names})")
    dt = uniform_dt(cal_record.t, src)
    fs = 1.0 / dt
    n = cal_record.n
    if nperseg is None:
        nperseg = _default_nperseg(fs, n)
    if isinstance(nperseg, bool) or not isinstance(nperseg, int) or not 16 <= nperseg <= n:
        raise InputError(f"nperseg must be an integer in 16..{n} (the record length), got "
                         f"{nperseg!r}")
    if (n - nperseg) // (nperseg // 2) + 1 < 4:
        raise InputError(f"{src}: {n} samples give fewer than 4 Welch segments of {nperseg}; "
                         f"record longer or lower nperseg")
    df = fs / nperseg
    if band is None:
        band = (3 * df, 0.2 * fs)
    band = (float(band[0]), float(band[1]))
    if not (0 <= band[0] < band[1]):
        raise InputError(f"band must be (f_lo, f_hi) with 0 <= f_lo < f_hi [Hz], got {band!r}")
    # Compare acceleration-like signals: spectra of x fall as 1/w^4 and a window's leakage
    # would bias a ratio such as V / (j w X) at low frequency; the spectra of d^2x/dt^2, dv/dt,
    # a and F are flat-ish over the excitation band, and the derivative filters are known
    # exactly (zero phase, real response R_d), so they enter the model, not the estimate.
    from joints.measure.channels import _savgol_apply, savgol_design

    stencils = {c: savgol_design(dt, min(band[1], 0.2 * fs), d, 0.05)
                for c, d in (("x", 2), ("v", 1)) if c in names}
    cols = []
    for c in names:
        y = getattr(cal_record, c)
        if c in stencils:
            st = stencils[c]
            y = _savgol_apply(y, st.window, st.polyorder, st.deriv, dt)
        cols.append(y)
    edge = max([st.window // 2 for st in stencils.values()], default=0)
    sig = np.column_stack(cols)[edge:n - edge]  # the end windows are not the centre stencil
    spec = _welch(sig, dt, nperseg, JACKKNIFE_GROUPS)
    problem = _Problem(names=names, ref=names.index(ref), m0=m0, dt=dt, band=band,
                       min_coherence=min_coherence, stencils=stencils,
                       support="force" in names and support, df=df, source=src)
    fit = _solve(problem, spec, None)
    # Jackknife over contiguous groups of segments: the spread of the estimates with one
    # group left out.  Formal least-squares errors treat the frequency bins as independent;
    # they are not (window, overlap, shared instruments), and the jackknife measured about
    # twice the formal error on synthetic proof-mass records.
    reps = []
    for g in range(JACKKNIFE_GROUPS):
        try:
            reps.append(_solve(problem, spec.leave_out(g), fit.theta).theta)
        except NumericalError:
            continue
    if len(reps) >= 3:
        reps_a = np.array(reps)
        jack = np.sqrt((len(reps) - 1) / len(reps) * np.sum((reps_a - reps_a.mean(axis=0)) ** 2,
                                                          axis=0))
        std = np.maximum(jack, fit.std)
    else:
        std = fit.std
    free, r = problem.free, problem.ref
    lg, tau, k_s, c_s = problem.unpack(fit.theta)
    sgn, pairs, sol = fit.sign, fit.pairs, fit.sol
    g_ref = float(reference_gain)
    delay, gain, delay_std, gain_std = {}, {}, {}, {}
    for ci, name in enumerate(names):
        g = sgn[ci] * math.exp(lg[ci]) * g_ref
        if ci == r:
            gain[name], gain_std[name] = g, abs(float(reference_gain_std))
            delay[name], delay_std[name] = 0.0, 0.0
            continue
        q = free.index(ci)
        gain[name] = g
        rel = std[q]  # std of the log gain
        gain_std[name] = abs(g) * math.hypot(rel, reference_gain_std / g_ref)
        delay[name] = float(tau[ci])
        delay_std[name] = float(std[len(free) + q] * dt)
    per_pair = {}
    offset = 0
    for p in pairs:
        m = 2 * p.om.size
        chunk = sol.fun[offset:offset + m]
        offset += m
        per_pair[f"{names[p.j]}/{names[p.i]}"] = {
            "bins": int(p.om.size), "f_lo": float(p.om.min() / (2 * np.pi)),
            "f_hi": float(p.om.max() / (2 * np.pi)),
            "rms_residual": float(np.sqrt(np.mean(chunk ** 2)))}
    quality = {"chi2_red": fit.chi2_red, "pairs": per_pair, "n_bins": int(sol.fun.size // 2),
               "n_averages": float(spec.n_avg), "nperseg": int(nperseg), "fs": fs,
               "jackknife_groups": len(reps),
               "formal_delay_std": {names[c]: float(fit.std[len(free) + q] * dt)
                                    for q, c in enumerate(free)}}
    sk = float(std[2 * len(free)] * problem.k_scale) if problem.support else 0.0
    sc = float(std[2 * len(free) + 1] * problem.c_scale) if problem.support else 0.0
    return Calibration(delay=delay, gain=gain, delay_std=delay_std, gain_std=gain_std,
                       reference=ref, proof_mass=m0, support_k=float(k_s), support_k_std=sk,
                       support_c=float(c_s), support_c_std=sc, band=band, quality=quality,
                       source=src)


# ----------------------------------------------------------------------------- correction


def _corrected(y: Array, cal: Calibration, c: str, dt: float) -> Array:
    """Channel ``c`` advanced by its delay and divided by its gain (one new array)."""
    # float32 convolution: its rounding (~1e-7 of the amplitude) is far below a channel's noise
    out = shift(y, -cal.delay[c], dt, single=True) if cal.delay[c] != 0.0 else \
        np.array(y, dtype=float)
    out /= cal.gain[c]
    return out


def calibrated_channels(record: Record, cal: Calibration, channels: Sequence[str]) -> dict[
        str, Array]:
    """The channels ``channels`` of ``apply_calibration(record, cal)`` (the same numbers and
    the same trimmed ends), without correcting the other channels.

    Parameters
    ----------
    record : Record
    cal : Calibration   must cover every channel the record has
    channels : sequence of str   from ``force``, ``x``, ``v``, ``a`` (present in the record)
    """
    present = [c for c in CHANNELS if getattr(record, c) is not None]
    missing = [c for c in present if c not in cal.delay]
    if missing:
        raise InputError(f"{record.source}: the calibration ({cal.source}) has no delay and "
                         f"gain for channel(s) {missing}")
    if cal.antialias is not None:
        # the deconvolution needs the whole channel set's trimming: the full correction
        out = apply_calibration(record, cal)
        return {c: out.require(c) for c in channels}
    dt = uniform_dt(record.t, record.source)
    margin = max(shift_margin(cal.delay[c], dt) for c in present)
    if 2 * margin >= record.n:
        raise InputError(f"{record.source}: {record.n} samples are too few to shift by the "
                         f"calibration's delays ({margin} samples lost at each end)")
    return {c: _corrected(record.require(c), cal, c, dt)[margin:record.n - margin]
            for c in channels}


def apply_calibration(record: Record, cal: Calibration, *, trim: bool = True) -> Record:
    """The record with every channel advanced by its delay and divided by its gain.

    ``corrected_c(t) = m_c(t + tau_c) / g_c`` (:func:`shift`), after removing the declared
    anti-alias filter ``cal.antialias`` when there is one
    (:func:`joints.measure.antialias.deconvolve`).  The samples at both ends that the
    corrections could not compute from data (the largest :func:`shift_margin` over the
    channels, plus the deconvolution's) are trimmed when ``trim`` (the default);
    ``meta["calibration"]`` records what was done.

    Parameters
    ----------
    record : Record
    cal : Calibration   must cover every channel the record has

    Returns
    -------
    Record
    """
    return apply_calibration_owned([record], cal, trim=trim)


def apply_calibration_owned(box: list[Record], cal: Calibration, *,
                            trim: bool = True) -> Record:
    """:func:`apply_calibration` of the record in ``box``, taken out of it.

    The channels are corrected one at a time and each raw one is let go once its
    correction is made, so that a caller holding no other reference to the record
    (:func:`joints.identify.pipeline.identify`) never holds the raw and the corrected
    record whole at once (measured at 10^7 samples: 24 bytes a sample less at this step's
    peak).
    """
    record = box.pop()
    if not isinstance(record, Record):
        raise InputError(f"record: expected a Record, got {type(record).__name__}")
    if not isinstance(cal, Calibration):
        raise InputError(f"cal: expected a Calibration, got {type(cal).__name__}")
    present = [c for c in CHANNELS if getattr(record, c) is not None]
    missing = [c for c in present if c not in cal.delay]
    if missing:
        raise InputError(f"{record.source}: the calibration ({cal.source}) has no delay and "
                         f"gain for channel(s) {missing}")
    dt = uniform_dt(record.t, record.source)
    raw = {c: np.asarray(getattr(record, c), dtype=float) for c in present}
    t, source, meta = record.t, record.source, record.meta
    del record
    margin = max(shift_margin(cal.delay[c], dt) for c in present)
    if cal.antialias is not None:
        from joints.measure import antialias as aa

        margin += aa.margin(cal.antialias, dt)
    changes = {}
    for c in present:
        y = raw.pop(c)
        if cal.antialias is not None:
            y = aa.deconvolve(y, dt, cal.antialias)
        changes[c] = _corrected(y, cal, c, dt)
        del y
    note = {"source": cal.source, "reference": cal.reference,
            "delay": {c: cal.delay[c] for c in present},
            "gain": {c: cal.gain[c] for c in present},
            "trimmed_samples": [margin, margin] if trim else [0, 0]}
    if cal.antialias is not None:
        note["antialias_removed"] = filter_to_dict(cal.antialias)
    out = Record(t, source=source, meta={**meta, "calibration": note}, **changes)
    if trim:
        if 2 * margin >= out.n:
            raise InputError(f"{source}: {out.n} samples are too few to shift by the "
                             f"calibration's delays ({margin} samples lost at each end)")
        out = out.slice(margin, out.n - margin)
    return out
