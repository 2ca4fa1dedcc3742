"""Instrument models of the four rig channels (force, x, v, a): what a transducer chain does.

One :class:`Channel` is a sensor plus its signal conditioning, applied to the true signal
``s(t)`` in this order (paper, "Experiment Design")::

    sensor      r(t) = gain * s(t) + drift(t)          gain error, slow secular drift
    timing      r(t - delay)                           constant (sub-sample) time delay
    anti-alias  4-pole analog Bessel low-pass          constant group delay in band
    sampling    at t_k = k / fs
    noise       + white Gaussian noise                 absolute, or relative to the RMS
    ADC         quantisation to an LSB, saturation at +- full scale

:func:`measure` runs one channel on a signal given as a function of time (so a delay is
applied exactly: the signal is *evaluated* at ``t - delay``, never interpolated from samples
here), :func:`measure_all` runs an :class:`Instruments` set with one random stream per
channel.  The analog filter is simulated on a grid ``substeps`` times finer than the
sampling (at least 2, and fine against the filter's poles) by the first-order-hold exact
discretisation (``scipy.signal.cont2discrete(method="foh")``) with a fourth-order correction
of the hold (see :func:`filter_signal`), and then sampled.

Delays and gains are properties of an :class:`Instruments` object: a test run and its
calibration run measured through the same object share them.  Only the noise is drawn at
measurement time, from an explicit ``seed`` / ``numpy.random.Generator``.

:func:`paper_instruments` is the preset of the paper-like acceptance setting: noise
0.5 % of each channel's RMS, a different delay per channel up to 0.5 ms, a 4-pole Bessel
anti-alias filter on every channel, gain errors on force, v and a (x, the LVDT, is the
primary standard with gain 1, as in the paper), and a drifting accelerometer.

Examples
--------
>>> import numpy as np
>>> ch = Channel(delay=2.5e-4, gain=1.02)
>>> t = np.arange(1000) / 5000.0
>>> m = measure(ch, lambda u: np.sin(2 * np.pi * 20.0 * u), t)
>>> bool(np.allclose(m.y, 1.02 * np.sin(2 * np.pi * 20.0 * (t - 2.5e-4)), atol=1e-12))
True
>>> inst = paper_instruments(seed=3)
>>> sorted(inst.delays) == ["a", "force", "v", "x"], max(inst.delays.values()) <= 5e-4
(True, True)
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy import signal as _sig

from joints.checks import number
from joints.errors import InputError

Array = NDArray[np.float64]
Signal = Callable[[Array], Array]
CHANNELS = ("force", "x", "v", "a")
#: units of the channels, for messages and docs
UNITS = {"force": "N", "x": "m", "v": "m/s", "a": "m/s^2"}


# --------------------------------------------------------------------------------------
# nouns
# --------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Drift:
    """Slow secular drift of a sensor output (the paper's piezoresistive accelerometer).

    ``d(t) = offset + slope * t + warmup * exp(-t / tau)``, in the channel's unit, with
    ``t`` [s] the record time: a constant offset, a linear secular drift and the tail of a
    thermal warm-up that decays with time constant ``tau``.

    Parameters
    ----------
    offset : float  [unit]
    slope : float  [unit/s]
    warmup : float  [unit]     warm-up excess at t = 0
    tau : float  [s]           warm-up time constant, > 0
    """

    offset: float
    slope: float
    warmup: float
    tau: float

    def __post_init__(self) -> None:
        for name in ("offset", "slope", "warmup"):
            object.__setattr__(self, name, number("Drift", name, getattr(self, name)))
        object.__setattr__(self, "tau", number("Drift", "tau", self.tau, positive=True))

    def __call__(self, t: ArrayLike) -> Array:
        """Drift [unit] at record times ``t`` [s]."""
        t = np.asarray(t, dtype=float)
        return self.offset + self.slope * t + self.warmup * np.exp(-t / self.tau)


@dataclass(frozen=True)
class BesselFilter:
    """Analog Bessel low-pass (anti-alias) filter, ``scipy.signal.bessel(..., analog=True)``.

    ``H(s) = k / prod(s - p_i)``; its group delay ``tau_g(w) = sum(-Re p_i / |j w - p_i|^2)``
    is nearly constant in the pass band (linear phase), which is why the paper used 4-pole
    Bessel filters: a constant delay can be calibrated out.

    Parameters
    ----------
    cutoff : float  [Hz]    critical frequency; its meaning depends on ``norm``
    order : int             number of poles (the paper: 4)
    norm : {"mag", "phase", "delay"}
        ``"mag"``: -3 dB at ``cutoff``; ``"phase"``: phase -order*45 deg at ``cutoff``;
        ``"delay"``: DC group delay ``1 / (2 pi cutoff)`` (scipy's conventions).
    """

    cutoff: float
    order: int = 4
    norm: str = "mag"

    def __post_init__(self) -> None:
        object.__setattr__(self, "cutoff",
                           number("BesselFilter", "cutoff", self.cutoff, positive=True))
        if isinstance(self.order, bool) or not isinstance(self.order, (int, np.integer)) \
                or not 1 <= int(self.order) <= 10:
            raise InputError(f"BesselFilter: order must be an integer 1..10, got {self.order!r}")
        object.__setattr__(self, "order", int(self.order))
        if self.norm not in ("mag", "phase", "delay"):
            raise InputError(f"BesselFilter: norm must be 'mag', 'phase' or 'delay', "
                             f"got {self.norm!r}")

    def zpk(self) -> tuple[Array, NDArray[np.complex128], float]:
        """Analog zeros, poles [rad/s] and gain."""
        z, p, k = _sig.bessel(self.order, 2.0 * np.pi * self.cutoff, btype="low", analog=True,
                              norm=self.norm, output="zpk")
        return np.asarray(z), np.asarray(p), float(k)

    def response(self, f: ArrayLike) -> NDArray[np.complex128]:
        """Complex frequency response ``H(j 2 pi f)`` at ``f`` [Hz]."""
        _, p, k = self.zpk()
        s = 2j * np.pi * np.asarray(f, dtype=float)
        return k / np.prod(s[..., None] - p, axis=-1)

    def group_delay(self, f: ArrayLike = 0.0) -> Array:
        """Group delay [s] at ``f`` [Hz]: ``sum(-Re p / ((Re p)^2 + (w - Im p)^2))``."""
        _, p, _ = self.zpk()
        w = 2.0 * np.pi * np.asarray(f, dtype=float)[..., None]
        return np.sum(-p.real / (p.real**2 + (w - p.imag) ** 2), axis=-1)

    @property
    def settle_time(self) -> float:
        """Time [s] for the slowest pole to decay by exp(-30) (start-up transient gone)."""
        _, p, _ = self.zpk()
        return 30.0 / float(np.min(-p.real))

    def sos(self, step: float) -> Array:
        """Second-order sections of the first-order-hold discretisation at ``step`` [s].

        Exact for an input that is linear between samples: poles ``exp(p step)``, zeros of
        ``C (zI - Ad)^-1 B + D`` from the characteristic polynomials (``det(zI - Ad + B C)``),
        which avoids scipy's badly-conditioned tf conversion.
        """
        step = number("BesselFilter.sos", "step", step, positive=True)
        z, p, k = self.zpk()
        a, b, c, d = _sig.zpk2ss(z, p, k)
        ad, bd, cd, dd, _ = _sig.cont2discrete((a, b, c, d), step, method="foh")
        den = np.poly(ad).real
        num = (np.poly(ad - bd @ cd) - den + dd[0, 0] * den).real
        zeros = np.roots(num)
        return _sig.zpk2sos(zeros, np.exp(p * step), float(num[0]))


@dataclass(frozen=True)
class Quantizer:
    """Analog-to-digital conversion: ``y_q = lsb * round(y / lsb)``, saturating at full scale.

    Parameters
    ----------
    lsb : float  [unit]          one least significant bit
    full_scale : float or None  [unit]  symmetric range +- full_scale (None: no saturation)
    """

    lsb: float
    full_scale: float | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "lsb", number("Quantizer", "lsb", self.lsb, positive=True))
        if self.full_scale is not None:
            object.__setattr__(self, "full_scale", number("Quantizer", "full_scale",
                                                          self.full_scale, positive=True))

    @classmethod
    def from_bits(cls, bits: int, full_scale: float) -> Quantizer:
        """An ADC of ``bits`` over ``+- full_scale``: ``lsb = 2 full_scale / 2**bits``."""
        if isinstance(bits, bool) or not isinstance(bits, (int, np.integer)) or not 1 <= bits <= 32:
            raise InputError(f"Quantizer.from_bits: bits must be an integer 1..32, got {bits!r}")
        fs = number("Quantizer.from_bits", "full_scale", full_scale, positive=True)
        return cls(lsb=2.0 * fs / 2.0 ** int(bits), full_scale=fs)

    def apply(self, y: ArrayLike) -> tuple[Array, int]:
        """Quantised samples and the number of samples clipped at full scale."""
        ya = np.asarray(y, dtype=float)
        n_sat = 0
        if self.full_scale is not None:
            over = np.abs(ya) > self.full_scale
            n_sat = int(np.count_nonzero(over))
            ya = np.clip(ya, -self.full_scale, self.full_scale)
        return self.lsb * np.round(ya / self.lsb), n_sat


@dataclass(frozen=True)
class Channel:
    """One measurement chain (see the module docstring for the order of the effects).

    Parameters
    ----------
    gain : float  [-]          measured / true (1 = perfectly calibrated)
    delay : float  [s]         pure time delay, >= 0 (sub-sample values are exact)
    noise_rms : float  [unit]  absolute white-noise standard deviation
    noise_rel : float  [-]     noise standard deviation as a fraction of the channel's RMS
        (the standard deviation of the noiseless, drift-free channel signal); with both,
        they add in quadrature
    filter : BesselFilter or None   analog anti-alias filter (None: none)
    quantizer : Quantizer or None   ADC (None: ideal)
    drift : Drift or None      slow sensor drift added before the delay and the filter
    """

    gain: float = 1.0
    delay: float = 0.0
    noise_rms: float = 0.0
    noise_rel: float = 0.0
    filter: BesselFilter | None = None
    quantizer: Quantizer | None = None
    drift: Drift | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "gain", number("Channel", "gain", self.gain))
        if self.gain == 0.0:
            raise InputError("Channel: gain must be non-zero, got 0.0")
        for name in ("delay", "noise_rms", "noise_rel"):
            object.__setattr__(self, name, number("Channel", name, getattr(self, name),
                                                  nonnegative=True))
        for name, cls in (("filter", BesselFilter), ("quantizer", Quantizer), ("drift", Drift)):
            val = getattr(self, name)
            if val is not None and not isinstance(val, cls):
                raise InputError(f"Channel: {name} must be a {cls.__name__} or None, got {val!r}")

    @property
    def total_delay(self) -> float:
        """Delay [s] of a low-frequency signal: pure delay plus the filter's DC group delay."""
        gd = float(self.filter.group_delay(0.0)) if self.filter is not None else 0.0
        return self.delay + gd

    @property
    def lead_time(self) -> float:
        """How long [s] before the first sample the chain needs the signal (delay + settling)."""
        return self.delay + (self.filter.settle_time if self.filter is not None else 0.0)

    def replace(self, **changes: Any) -> Channel:
        """A copy with some settings changed (``dataclasses.replace``)."""
        return dataclasses.replace(self, **changes)


@dataclass(frozen=True)
class Instruments:
    """The four channels of a single-joint rig: ``force``, ``x``, ``v``, ``a``.

    ``Instruments()`` is the ideal set (no error at all).
    """

    force: Channel = field(default_factory=Channel)
    x: Channel = field(default_factory=Channel)
    v: Channel = field(default_factory=Channel)
    a: Channel = field(default_factory=Channel)

    def __post_init__(self) -> None:
        for name in CHANNELS:
            if not isinstance(getattr(self, name), Channel):
                raise InputError(f"Instruments: {name} must be a Channel, got "
                                 f"{getattr(self, name)!r}")

    def channel(self, name: str) -> Channel:
        """The channel called ``name`` (one of force, x, v, a)."""
        if name not in CHANNELS:
            raise InputError(f"Instruments: unknown channel {name!r} (known: {', '.join(CHANNELS)})")
        return getattr(self, name)

    @property
    def delays(self) -> dict[str, float]:
        """Pure delay of every channel [s]."""
        return {n: self.channel(n).delay for n in CHANNELS}

    @property
    def total_delays(self) -> dict[str, float]:
        """Low-frequency delay of every channel [s] (pure delay + filter group delay)."""
        return {n: self.channel(n).total_delay for n in CHANNELS}

    @property
    def gains(self) -> dict[str, float]:
        """Gain (measured / true) of every channel [-]."""
        return {n: self.channel(n).gain for n in CHANNELS}

    @property
    def lead_time(self) -> float:
        """Longest :attr:`Channel.lead_time` [s] of the four channels."""
        return max(self.channel(n).lead_time for n in CHANNELS)

    def replace(self, **changes: Channel) -> Instruments:
        """A copy with some channels changed (``dataclasses.replace``)."""
        return dataclasses.replace(self, **changes)


@dataclass(frozen=True, eq=False)
class Measurement:
    """One measured channel.

    Parameters
    ----------
    y : ndarray (n,)  [unit]      what the data logger recorded
    clean : ndarray (n,)  [unit]  ``y`` without noise and quantisation (gain, drift,
        delay and filter applied)
    drift : ndarray (n,)  [unit]  the drift part of ``clean`` (delayed and filtered)
    noise_std : float  [unit]     standard deviation of the added noise
    saturated : int               samples clipped at the quantiser's full scale
    """

    y: Array
    clean: Array
    drift: Array
    noise_std: float
    saturated: int = 0


# --------------------------------------------------------------------------------------
# verbs
# --------------------------------------------------------------------------------------
def _uniform_step(t: Array) -> float:
    dt = np.diff(t)
    step = float(np.mean(dt))
    if step <= 0.0 or np.max(np.abs(dt - step)) > 1e-9 * max(step, float(np.max(np.abs(t)))):
        raise InputError("measure: a filtered channel needs uniformly spaced, increasing "
                         "sample times t")
    return step


def filter_signal(filt: BesselFilter, u: ArrayLike, step: float) -> Array:
    """Output of the analog filter at the grid points of a signal sampled every ``step``.

    The discretisation is exact for an input linear between grid points (first-order
    hold); the input is first pre-emphasised, ``u_i - (u_{i+1} - 2 u_i + u_{i-1}) / 12``,
    which removes the hold's ``h^2 u'' / 12`` mean error so the result is fourth-order in
    ``step`` for a smooth input (error ~1e-8 of the amplitude at 50 Hz, step 0.1 ms).  The
    filter starts in the steady state of the first input value.

    Parameters
    ----------
    filt : BesselFilter
    u : ndarray (n,)  [unit]   input on a uniform grid
    step : float  [s]          grid spacing
    """
    u = np.asarray(u, dtype=float)
    sos = filt.sos(step)
    uc = u.copy()
    uc[1:-1] -= (u[2:] - 2.0 * u[1:-1] + u[:-2]) / 12.0
    zi = _sig.sosfilt_zi(sos) * u[0]
    y, _ = _sig.sosfilt(sos, uc, zi=zi)
    return y


def measure(channel: Channel, signal: Signal, t: ArrayLike,
            rng: np.random.Generator | None = None, *,
            substeps: int | None = None) -> Measurement:
    """Measure a signal through one channel at sample times ``t``.

    Parameters
    ----------
    channel : Channel
    signal : callable
        ``signal(u) -> s(u)``, the true signal [unit] at times ``u`` [s] (vectorised).  It is
        called at ``t - delay`` (and, with a filter, on a grid ``substeps`` times finer than
        ``t`` starting ``channel.lead_time`` before ``t[0]``).
    t : ndarray (n,)  [s]   sample times (uniform when the channel has a filter)
    rng : numpy.random.Generator or None
        Source of the noise; required when the channel has noise.
    substeps : int or None
        Filter grid points per sample interval; None: the least ``n >= 2`` with
        ``step / n * max|p| <= 1`` for the filter's poles ``p`` (the hold correction of
        :func:`filter_signal` assumes the filter varies little over one grid step).

    Returns
    -------
    Measurement
        ``y = Q(clean + noise)``, ``clean = F[gain s(. - delay) + drift(. - delay)](t)``.
    """
    t = np.asarray(t, dtype=float)
    if t.ndim != 1 or t.size < 2:
        raise InputError(f"measure: t must be 1-D with at least 2 samples, got shape {t.shape}")
    if substeps is not None and (isinstance(substeps, bool)
                                 or not isinstance(substeps, (int, np.integer)) or substeps < 1):
        raise InputError(f"measure: substeps must be an integer >= 1 or None, got {substeps!r}")
    ch = channel
    if ch.filter is None:
        u = t - ch.delay
        sig = ch.gain * np.asarray(signal(u), dtype=float)
        drift = ch.drift(u) if ch.drift is not None else np.zeros(t.size)
    else:
        dt = _uniform_step(t)
        if substeps is None:
            p_max = float(np.max(np.abs(ch.filter.zpk()[1])))
            substeps = max(2, math.ceil(dt * p_max))
        hc = dt / substeps
        n0 = math.ceil(ch.filter.settle_time / hc)
        u = t[0] - ch.delay + hc * np.arange(-n0, (t.size - 1) * substeps + 1)
        raw = ch.gain * np.asarray(signal(u), dtype=float)
        sig = filter_signal(ch.filter, raw, hc)[n0::substeps]
        drift = (filter_signal(ch.filter, ch.drift(u), hc)[n0::substeps]
                 if ch.drift is not None else np.zeros(t.size))
    if sig.shape != t.shape or not np.all(np.isfinite(sig)):
        raise InputError("measure: the signal must return finite values of the shape of its "
                         "argument")
    noise_std = math.hypot(ch.noise_rms, ch.noise_rel * float(np.std(sig)))
    clean = sig + drift
    if noise_std > 0.0:
        if not isinstance(rng, np.random.Generator):
            raise InputError("measure: a channel with noise needs rng, a numpy.random.Generator, "
                             f"got {rng!r}")
        y = clean + noise_std * rng.standard_normal(t.size)
    else:
        y = clean.copy()
    n_sat = 0
    if ch.quantizer is not None:
        y, n_sat = ch.quantizer.apply(y)
    return Measurement(y=y, clean=clean, drift=drift, noise_std=noise_std, saturated=n_sat)


def _generators(seed: int | np.random.Generator | None) -> list[np.random.Generator | None]:
    if seed is None:
        return [None] * len(CHANNELS)
    if isinstance(seed, np.random.Generator):
        return list(seed.spawn(len(CHANNELS)))
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)):
        raise InputError(f"seed must be an integer or a numpy.random.Generator, got {seed!r}")
    # one independent stream per channel: changing one channel's noise leaves the others'
    return [np.random.default_rng(s) for s in np.random.SeedSequence(int(seed)).spawn(4)]


def measure_all(instruments: Instruments, signals: Mapping[str, Signal], t: ArrayLike,
                seed: int | np.random.Generator | None, *,
                substeps: int | None = None) -> dict[str, Measurement]:
    """Measure the channels in ``signals`` (names from force, x, v, a) through ``instruments``.

    Parameters
    ----------
    instruments : Instruments
    signals : mapping of channel name -> callable ``s(u)`` [unit]
    t : ndarray (n,)  [s]   sample times
    seed : int, numpy.random.Generator or None
        Noise source; every channel gets its own stream (``SeedSequence(seed).spawn``), so
        the same seed reproduces every channel exactly.  None is allowed only without noise.
    substeps : int or None  filter grid points per sample interval (see :func:`measure`)
    """
    if not isinstance(instruments, Instruments):
        raise InputError(f"measure_all: instruments must be an Instruments, got {instruments!r}")
    rngs = dict(zip(CHANNELS, _generators(seed), strict=True))
    out = {}
    for name, sig in signals.items():
        ch = instruments.channel(name)
        out[name] = measure(ch, sig, t, rngs[name], substeps=substeps)
    return out


#: accelerometer drift of :func:`paper_instruments` [m/s^2, m/s^3, m/s^2, s]: a small
#: offset, a secular drift and a warm-up tail, of the order of 1 % of a typical rig
#: acceleration (a few m/s^2) over a minute -- harmless to the net force, fatal to
#: integrating the acceleration (the paper's observation)
PAPER_ACCEL_DRIFT = Drift(offset=0.02, slope=3.0e-4, warmup=0.04, tau=20.0)


def paper_instruments(seed: int, *, noise_rel: float = 0.005, max_delay: float = 0.5e-3,
                      cutoff: float = 1000.0, gain_error: float = 0.01,
                      accel_drift: Drift | None = PAPER_ACCEL_DRIFT) -> Instruments:
    """Instruments like the paper's (the acceptance setting of joints.identify.accuracy).

    Every channel: white noise ``noise_rel`` of its RMS, a pure delay drawn uniformly in
    ``[0, max_delay]`` (different per channel), a 4-pole Bessel anti-alias filter (``norm=
    "mag"``, -3 dB at ``cutoff``; the same on every channel, so its common ~0.34 ms group
    delay at 1 kHz drops out of the relative delays).  Gains: ``x`` (the LVDT, the primary
    standard calibrated by micrometer) is exact; force, v, a get ``1 + U(-gain_error,
    gain_error)``.  The accelerometer drifts by ``accel_drift``.  No quantisation (a 16-bit
    ADC would be far below 0.5 % noise); add a :class:`Quantizer` with ``replace`` if wanted.

    Parameters
    ----------
    seed : int                 draws the delays and gains (the noise is drawn per run)
    noise_rel : float  [-]     noise as a fraction of each channel's RMS (paper-like: 0.005)
    max_delay : float  [s]     largest channel delay (0.5 ms)
    cutoff : float  [Hz]       Bessel cutoff; keep it below half the sample rate you use
    gain_error : float  [-]    half-width of the uniform gain error
    accel_drift : Drift or None  [m/s^2]
    """
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)):
        raise InputError(f"paper_instruments: seed must be an integer, got {seed!r}")
    noise_rel = number("paper_instruments", "noise_rel", noise_rel, nonnegative=True)
    max_delay = number("paper_instruments", "max_delay", max_delay, nonnegative=True)
    gain_error = number("paper_instruments", "gain_error", gain_error, nonnegative=True)
    if gain_error >= 1.0:
        raise InputError(f"paper_instruments: gain_error must be < 1, got {gain_error!r}")
    rng = np.random.default_rng(int(seed))
    delays = rng.uniform(0.0, max_delay, size=4)
    gains = 1.0 + rng.uniform(-gain_error, gain_error, size=4)
    gains[CHANNELS.index("x")] = 1.0
    filt = BesselFilter(cutoff=cutoff, order=4, norm="mag")
    chans = {
        name: Channel(gain=float(g), delay=float(d), noise_rel=noise_rel, filter=filt,
                      drift=accel_drift if name == "a" else None)
        for name, d, g in zip(CHANNELS, delays, gains, strict=True)
    }
    return Instruments(**chans)
