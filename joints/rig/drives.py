"""Shaker force histories for the virtual rig: steady sine, the paper's ramped sine, chirp, random.

Every excitation is a small frozen dataclass that is a function of time:
``exc.force(t)`` (or ``exc(t)``) gives the applied force [N] at times ``t`` [s] (any shape,
vectorised), and ``exc.sample(fs, duration)`` gives ``(t, force)`` on the sample grid
``t = k / fs``, ``k = 0 .. round(duration * fs) - 1``.  The rig integrates the force as the
function it is, so its ground truth does not depend on a sample rate.

* :class:`Sine` -- ``f = A sin(2 pi f0 t + phase)`` for ``t >= 0``, zero before.
* :class:`RampedSine` -- the paper's "ramped ... oscillatory input" (Fig. 6a): a sine at the
  drive frequency whose amplitude envelope ramps up and down, period after period, so that
  the state trajectory spirals in and out and fills the inside of the (x, v) ellipse.
* :class:`Chirp` -- a sine sweep from ``f0`` to ``f1`` over ``duration``, zero outside.
* :class:`Multisine` -- a sum of given sines; :class:`SteppedSine` -- Hann-enveloped dwells
  at one frequency after another.
* :class:`BandLimitedRandom` -- seeded Gaussian noise with a flat spectrum in
  ``[f_lo, f_hi]`` and nothing outside, periodic with period ``duration`` (a random-phase
  multisine; leakage-free over whole periods, defined for negative times too).

``drive_frequency`` [Hz] is the frequency of a single-frequency drive (None for broadband);
``max_frequency`` [Hz] is the highest frequency present (the rig uses it to choose its step).

Examples
--------
>>> exc = RampedSine(amplitude=10.0, frequency=20.0, ramp_period=2.0)
>>> t, f = exc.sample(fs=1000.0, duration=4.0)
>>> t.shape, float(f[0]), bool(abs(f).max() <= 10.0)
((4000,), 0.0, True)
>>> noise = BandLimitedRandom(rms=2.0, f_lo=5.0, f_hi=200.0, duration=8.0, seed=1)
>>> _, f = noise.sample(fs=2000.0, duration=8.0)
>>> round(float(f.std()), 3)
2.0
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.interpolate import CubicSpline
from scipy.signal import chirp as _chirp

from joints.checks import number
from joints.errors import ForcestateError, InputError

Array = NDArray[np.float64]


def sample_times(fs: float, duration: float) -> Array:
    """The sample grid ``t_k = k / fs`` [s], ``k = 0 .. round(duration * fs) - 1``.

    Parameters
    ----------
    fs : float  [Hz]   sample rate
    duration : float  [s]
    """
    fs = number("sample_times", "fs", fs, positive=True)
    duration = number("sample_times", "duration", duration, positive=True)
    n = int(round(duration * fs))
    if n < 2:
        raise InputError(f"sample_times: duration * fs must give at least 2 samples, got "
                         f"duration={duration!r} s, fs={fs!r} Hz")
    return np.arange(n) / fs


@dataclass(frozen=True)
class Excitation:
    """Base of the force histories: ``force(t)`` [N], vectorised over ``t`` [s]."""

    kind: ClassVar[str] = ""

    def force(self, t: ArrayLike) -> Array:
        """Applied force [N] at times ``t`` [s]."""
        raise NotImplementedError

    def __call__(self, t: ArrayLike) -> Array:
        return self.force(t)

    @property
    def drive_frequency(self) -> float | None:
        """Frequency [Hz] of a single-frequency drive, None for a broadband one."""
        return None

    @property
    def max_frequency(self) -> float:
        """Highest frequency [Hz] in the force."""
        raise NotImplementedError

    def sample(self, fs: float, duration: float) -> tuple[Array, Array]:
        """``(t, force)`` on the grid ``t = k / fs`` [s, N] (see :func:`sample_times`)."""
        t = sample_times(fs, duration)
        return t, self.force(t)

    def to_dict(self) -> dict[str, Any]:
        """The excitation as plain JSON-able data (for record notes)."""
        return {"type": self.kind, **dataclasses.asdict(self)}


@dataclass(frozen=True)
class Sine(Excitation):
    """Steady sine switched on at ``t = 0``: ``f = amplitude sin(2 pi frequency t + phase)``.

    Parameters
    ----------
    amplitude : float  [N]
    frequency : float  [Hz]
    phase : float  [rad]
    """

    kind: ClassVar[str] = "sine"
    amplitude: float
    frequency: float
    phase: float = 0.0

    def __post_init__(self) -> None:
        object.__setattr__(self, "amplitude", number("Sine", "amplitude", self.amplitude))
        object.__setattr__(self, "frequency",
                           number("Sine", "frequency", self.frequency, positive=True))
        object.__setattr__(self, "phase", number("Sine", "phase", self.phase))

    def force(self, t: ArrayLike) -> Array:
        t = np.asarray(t, dtype=float)
        f = self.amplitude * np.sin(2.0 * np.pi * self.frequency * t + self.phase)
        return np.where(t >= 0.0, f, 0.0)

    @property
    def drive_frequency(self) -> float:
        return self.frequency

    @property
    def max_frequency(self) -> float:
        return self.frequency


@dataclass(frozen=True)
class RampedSine(Excitation):
    """The paper's ramped sine: ``f = amplitude * e(t) * sin(2 pi frequency t)``, ``t >= 0``.

    The envelope ``e(t)`` in [0, 1] rises from 0 to 1 and falls back to 0 over every
    ``ramp_period``, repeatedly, so that the response amplitude sweeps its whole range many
    times and the (x, v) trajectory spirals in and out (paper, Fig. 6a and the Fig. 10 text:
    "a ramped decreasing oscillatory trajectory ... spirals").  The turns of one spiral are
    apart by ``~pi / (ramp_period * frequency)`` of the peak amplitude; successive ramps fill
    the gaps only if a ramp holds a non-integer number of carrier cycles (else every ramp
    retraces the same turns).  The default ``ramp_period`` is about 4 s with a golden-ratio
    fraction of a cycle, ``(round(4 frequency) + 0.618...) / frequency``.

    * ``envelope="hann"``: ``e = sin^2(pi t / ramp_period)`` (smooth, so the ramp itself
      excites hardly any free vibration at the natural frequency),
    * ``envelope="triangle"``: linear ramps up and down (the literal "ramped" input).

    Parameters
    ----------
    amplitude : float  [N]     peak force
    frequency : float  [Hz]    drive frequency
    ramp_period : float or None  [s]   length of one up-and-down ramp, at least 2 carrier
        cycles (None: the default above)
    envelope : {"hann", "triangle"}
    """

    kind: ClassVar[str] = "ramped_sine"
    amplitude: float
    frequency: float
    ramp_period: float | None = None
    envelope: str = "hann"

    def __post_init__(self) -> None:
        object.__setattr__(self, "amplitude", number("RampedSine", "amplitude", self.amplitude))
        object.__setattr__(self, "frequency",
                           number("RampedSine", "frequency", self.frequency, positive=True))
        if self.ramp_period is None:
            golden = (math.sqrt(5.0) - 1.0) / 2.0
            cycles = max(2, round(4.0 * self.frequency)) + golden
            object.__setattr__(self, "ramp_period", cycles / self.frequency)
        object.__setattr__(self, "ramp_period",
                           number("RampedSine", "ramp_period", self.ramp_period, positive=True))
        if self.envelope not in ("hann", "triangle"):
            raise InputError(f"RampedSine: envelope must be 'hann' or 'triangle', "
                             f"got {self.envelope!r}")
        if self._ramp * self.frequency < 2.0:
            raise InputError(f"RampedSine: ramp_period must span at least 2 carrier cycles, got "
                             f"ramp_period={self.ramp_period!r} s at {self.frequency!r} Hz")

    @property
    def _ramp(self) -> float:
        if self.ramp_period is None:  # __post_init__ always sets it
            raise ForcestateError("RampedSine: ramp_period not set")
        return self.ramp_period

    def envelope_at(self, t: ArrayLike) -> Array:
        """The amplitude envelope ``e(t)`` in [0, 1] (zero before ``t = 0``)."""
        t = np.asarray(t, dtype=float)
        phase = np.mod(t, self._ramp) / self._ramp
        if self.envelope == "hann":
            e = np.sin(np.pi * phase) ** 2
        else:
            e = 1.0 - np.abs(2.0 * phase - 1.0)
        return np.where(t >= 0.0, e, 0.0)

    def force(self, t: ArrayLike) -> Array:
        t = np.asarray(t, dtype=float)
        return self.amplitude * self.envelope_at(t) * np.sin(2.0 * np.pi * self.frequency * t)

    @property
    def drive_frequency(self) -> float:
        return self.frequency

    @property
    def max_frequency(self) -> float:
        # the envelope adds side bands at +- 1 / ramp_period around the carrier
        return self.frequency + 2.0 / self._ramp


@dataclass(frozen=True)
class Chirp(Excitation):
    """Sine sweep ``f = amplitude * w(t) * sin(phi(t))`` over ``0 <= t <= duration``, else 0.

    The instantaneous frequency goes from ``f0`` to ``f1`` linearly or logarithmically in
    time (``scipy.signal.chirp``); ``w`` is 1 except for raised-cosine fades of length
    ``taper`` at both ends (``taper = 0``: switched on and off abruptly).

    Parameters
    ----------
    amplitude : float  [N]
    f0, f1 : float  [Hz]    start and end frequency
    duration : float  [s]   sweep length
    method : {"linear", "logarithmic"}
    taper : float  [s]      fade-in and fade-out length, ``2 taper <= duration``
    """

    kind: ClassVar[str] = "chirp"
    amplitude: float
    f0: float
    f1: float
    duration: float
    method: str = "linear"
    taper: float = 0.0

    def __post_init__(self) -> None:
        object.__setattr__(self, "amplitude", number("Chirp", "amplitude", self.amplitude))
        for name in ("f0", "f1", "duration"):
            object.__setattr__(self, name, number("Chirp", name, getattr(self, name),
                                                  positive=True))
        object.__setattr__(self, "taper", number("Chirp", "taper", self.taper, nonnegative=True))
        if self.method not in ("linear", "logarithmic"):
            raise InputError(f"Chirp: method must be 'linear' or 'logarithmic', got "
                             f"{self.method!r}")
        if 2.0 * self.taper > self.duration:
            raise InputError(f"Chirp: taper must be <= duration / 2, got taper={self.taper!r} s, "
                             f"duration={self.duration!r} s")

    def instantaneous_frequency(self, t: ArrayLike) -> Array:
        """Sweep frequency [Hz] at ``t`` [s] (inside the sweep)."""
        t = np.asarray(t, dtype=float)
        if self.method == "linear":
            return self.f0 + (self.f1 - self.f0) * t / self.duration
        return self.f0 * (self.f1 / self.f0) ** (t / self.duration)

    def force(self, t: ArrayLike) -> Array:
        t = np.asarray(t, dtype=float)
        inside = (t >= 0.0) & (t <= self.duration)
        tc = np.clip(t, 0.0, self.duration)
        # phi=-90 deg turns scipy's cosine sweep into a sine that starts at zero force
        f = _chirp(tc, self.f0, self.duration, self.f1, method=self.method, phi=-90.0)
        if self.taper > 0.0:
            edge = np.minimum(tc, self.duration - tc) / self.taper
            f = f * np.where(edge < 1.0, 0.5 - 0.5 * np.cos(np.pi * np.clip(edge, 0.0, 1.0)), 1.0)
        return np.where(inside, self.amplitude * f, 0.0)

    @property
    def max_frequency(self) -> float:
        return max(self.f0, self.f1)


@dataclass(frozen=True)
class BandLimitedRandom(Excitation):
    """Seeded band-limited Gaussian random force, periodic with period ``duration``.

    The Fourier coefficients at the frequencies ``j / duration`` inside ``[f_lo, f_hi]``
    are independent complex Gaussians drawn from ``numpy.random.default_rng(seed)``; all
    others are zero.  The history is scaled to the requested RMS exactly.  It is generated
    on a grid of spacing ``<= 1 / (32 f_hi)`` by an inverse FFT (exact there) and evaluated
    between grid points by a periodic cubic spline (relative error ~1e-6 at ``f_hi``).
    Periodic: ``force(t + duration) == force(t)``, also for ``t < 0``.

    Parameters
    ----------
    rms : float  [N]      root mean square of the force
    f_lo, f_hi : float  [Hz]  band edges, ``0 <= f_lo < f_hi``
    duration : float  [s]  period (use the record length for leakage-free spectra)
    seed : int             seed of the random Fourier coefficients
    """

    kind: ClassVar[str] = "band_limited_random"
    rms: float
    f_lo: float
    f_hi: float
    duration: float
    seed: int

    def __post_init__(self) -> None:
        owner = "BandLimitedRandom"
        object.__setattr__(self, "rms", number(owner, "rms", self.rms, nonnegative=True))
        object.__setattr__(self, "f_lo", number(owner, "f_lo", self.f_lo, nonnegative=True))
        object.__setattr__(self, "f_hi", number(owner, "f_hi", self.f_hi, positive=True))
        object.__setattr__(self, "duration",
                           number(owner, "duration", self.duration, positive=True))
        if not self.f_lo < self.f_hi:
            raise InputError(f"{owner}: need f_lo < f_hi, got f_lo={self.f_lo!r} Hz, "
                             f"f_hi={self.f_hi!r} Hz")
        if isinstance(self.seed, bool) or not isinstance(self.seed, (int, np.integer)):
            raise InputError(f"{owner}: seed must be an integer, got {self.seed!r}")
        bins = self._bins()
        if bins[0].size == 0:
            raise InputError(f"{owner}: no frequency j / duration falls in [f_lo, f_hi] = "
                             f"[{self.f_lo!r}, {self.f_hi!r}] Hz for duration={self.duration!r} s")
        # the spline is derived data: built once, kept out of equality and repr
        object.__setattr__(self, "_spline", self._build())

    def _bins(self) -> tuple[NDArray[np.int64], int]:
        n = 1 << max(4, math.ceil(math.log2(32.0 * self.f_hi * self.duration)))
        j = np.arange(n // 2 + 1)
        f = j / self.duration
        keep = (f >= self.f_lo) & (f <= self.f_hi) & (j > 0) & (j < n // 2)
        return j[keep], n

    def _build(self) -> CubicSpline:
        idx, n = self._bins()
        rng = np.random.default_rng(self.seed)
        spec = np.zeros(n // 2 + 1, dtype=complex)
        spec[idx] = rng.standard_normal(idx.size) + 1j * rng.standard_normal(idx.size)
        y = np.fft.irfft(spec, n)
        y *= self.rms / np.sqrt(np.mean(y**2)) if self.rms > 0 else 0.0
        tg = np.arange(n + 1) * (self.duration / n)
        return CubicSpline(tg, np.append(y, y[0]), bc_type="periodic")

    def force(self, t: ArrayLike) -> Array:
        t = np.asarray(t, dtype=float)
        spline: CubicSpline = self.__dict__["_spline"]  # set in __post_init__
        return np.asarray(spline(np.mod(t, self.duration)), dtype=float)

    @property
    def max_frequency(self) -> float:
        return self.f_hi

    def to_dict(self) -> dict[str, Any]:
        return {"type": self.kind, "rms": self.rms, "f_lo": self.f_lo, "f_hi": self.f_hi,
                "duration": self.duration, "seed": int(self.seed)}


@dataclass(frozen=True)
class Multisine(Excitation):
    """A sum of sines ``f = sum_i A_i sin(2 pi f_i t + phi_i)`` for all ``t`` (periodic when
    the frequencies share a period; a proof-mass calibration of a few tones).

    Parameters
    ----------
    amplitudes : tuple of float  [N]
    frequencies : tuple of float  [Hz]   > 0
    phases : tuple of float  [rad]   default all 0
    """

    kind: ClassVar[str] = "multisine"
    amplitudes: tuple[float, ...]
    frequencies: tuple[float, ...]
    phases: tuple[float, ...] = ()

    def __post_init__(self) -> None:
        owner = "Multisine"
        amps = tuple(number(owner, "amplitudes", a) for a in self.amplitudes)
        freqs = tuple(number(owner, "frequencies", f, positive=True) for f in self.frequencies)
        phases = tuple(number(owner, "phases", p) for p in self.phases) if self.phases else \
            (0.0,) * len(freqs)
        if not freqs or len(amps) != len(freqs) or len(phases) != len(freqs):
            raise InputError(f"{owner}: amplitudes, frequencies (and phases) must be non-empty "
                             f"and of one length, got {len(amps)}, {len(freqs)}, {len(phases)}")
        object.__setattr__(self, "amplitudes", amps)
        object.__setattr__(self, "frequencies", freqs)
        object.__setattr__(self, "phases", phases)

    def force(self, t: ArrayLike) -> Array:
        t = np.asarray(t, dtype=float)
        out = np.zeros(t.shape)
        for a, f, p in zip(self.amplitudes, self.frequencies, self.phases, strict=True):
            out = out + a * np.sin(2 * np.pi * f * t + p)
        return out

    @property
    def drive_frequency(self) -> float | None:
        return self.frequencies[0] if len(self.frequencies) == 1 else None

    @property
    def max_frequency(self) -> float:
        return max(self.frequencies)

    def to_dict(self) -> dict[str, Any]:
        return {"type": self.kind, "amplitudes": list(self.amplitudes),
                "frequencies": list(self.frequencies), "phases": list(self.phases)}


@dataclass(frozen=True)
class SteppedSine(Excitation):
    """Stepped sine: a dwell of ``dwell`` seconds at each frequency in turn, each dwell under a
    Hann envelope (so a free mass is left at rest between steps), repeated for all ``t``.

    ``f = A sin^2(pi s / dwell) sin(2 pi f_i s)`` with ``s = t - i dwell`` in dwell ``i``
    (taken modulo the number of frequencies).

    Parameters
    ----------
    amplitude : float  [N]
    frequencies : tuple of float  [Hz]
    dwell : float  [s]
    """

    kind: ClassVar[str] = "stepped_sine"
    amplitude: float
    frequencies: tuple[float, ...]
    dwell: float

    def __post_init__(self) -> None:
        owner = "SteppedSine"
        object.__setattr__(self, "amplitude", number(owner, "amplitude", self.amplitude))
        freqs = tuple(number(owner, "frequencies", f, positive=True) for f in self.frequencies)
        if not freqs:
            raise InputError(f"{owner}: frequencies must be non-empty")
        object.__setattr__(self, "frequencies", freqs)
        object.__setattr__(self, "dwell", number(owner, "dwell", self.dwell, positive=True))

    def force(self, t: ArrayLike) -> Array:
        t = np.asarray(t, dtype=float)
        i = np.floor(t / self.dwell)
        s = t - i * self.dwell
        f = np.asarray(self.frequencies)[np.mod(i, len(self.frequencies)).astype(int)]
        return self.amplitude * np.sin(np.pi * s / self.dwell) ** 2 * np.sin(2 * np.pi * f * s)

    @property
    def drive_frequency(self) -> float | None:
        return self.frequencies[0] if len(self.frequencies) == 1 else None

    @property
    def max_frequency(self) -> float:
        return max(self.frequencies) + 2.0 / self.dwell

    def to_dict(self) -> dict[str, Any]:
        return {"type": self.kind, "amplitude": self.amplitude,
                "frequencies": list(self.frequencies), "dwell": self.dwell}
