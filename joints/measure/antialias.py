"""Removing a declared anti-alias filter from measured channels (deconvolution).

Why.  A filter common to every channel commutes with every *linear* relation between them
(``F - M a = k x + c v`` holds as well between the filtered channels), so it drops out of
a linear joint and out of the relative delays of a calibration.  It does not commute with a
nonlinear law: the measured force is ``H[k x + k3 x^3]`` while the fit sees
``k H[x] + k3 H[x]^3``, and ``H[x^3] != H[x]^3`` wherever ``|H|`` or its phase departs from
a pure delay over the harmonics the nonlinearity makes.  A 4-pole Bessel filter at its
``-3 dB`` cutoff ``f_c`` droops by ``0.13 (f / f_c)^2``-ish of the amplitude (1.1e-3 at
``0.06 f_c``, 3.2e-3 at ``0.1 f_c``); measured on the virtual rig, a cubic spring driven
at 20 Hz, no noise, filters of 1 kHz on every channel at 2 kHz sampling: ``k`` +0.38 %
(filters at 3 kHz: +0.03 %; deconvolved by this module: -0.004 %).  The same filter on
one channel only (not common) biases ``k`` by 0.7-4 %.

Cost.  Noise added after the filter is raised where ``|H| < 1`` (:func:`noise_gain`: 1.13
in standard deviation for a filter at the Nyquist frequency).  A law whose estimate rests
on content near Nyquist pays for it: the boom study's bumper joint (impacts), identified
with 0.5 % noise, scatters more in ``k`` and ``gap`` with the filter removed than with it
kept (measured over 8 seeds: z-score rms of ``k`` 3.65 against 2.21).

How.  With the filter's response ``H(f)`` and its DC group delay ``tau_0``, the channel is
``Y = H S``; ``S = exp(j w tau_0) Y / E`` with ``E = H exp(j w tau_0)``, the excess over a
pure delay (``|E| = |H|``, phase nearly 0 for a Bessel filter).  ``1 / E`` is applied by a
zero-centred FIR (frequency sampling, Kaiser window, :func:`half_length` taps each side)
on the mirrored record, and the pure advance ``tau_0`` by
:func:`joints.measure.calibration.shift`.

Where ``|H|`` falls below :data:`FLOOR_HI` the correction is rolled off
(a raised cosine in ``|H|``) to 0 at :data:`FLOOR_LO`: content there is buried in
amplified noise, and a zero-phase low-pass common to every channel, flat where the
content is, leaves the relations intact.

Accuracy (measured, below 0.4 of the sample rate): the corrected response within 1e-4 of
1 where ``|H| >= 0.9``, and within 5e-4 where ``|H| >= FLOOR_HI`` (3.2e-4 for 1 kHz at
5 kHz sampling, next to the roll-off).

Examples
--------
>>> import numpy as np
>>> from joints.measure.instruments import BesselFilter
>>> filt = BesselFilter(cutoff=1000.0)
>>> dt = 1 / 2000.0
>>> err = np.abs(correction_response(filt, dt, np.array([20.0, 200.0, 700.0])) - 1)
>>> bool(err.max() < 1e-4)
True
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from joints.errors import InputError
from joints.measure.instruments import BesselFilter

Array = NDArray[np.float64]

#: taps each side of the deconvolution FIR when the cutoff is at Nyquist; it grows as
#: ``fs / (2 cutoff)`` (the filter's time scale in samples); the error falls as the square
#: of the length (5.3e-5 in band at 2 kHz sampling of a 1 kHz filter, measured)
HALF_LENGTH = 64
#: Kaiser window parameter of the deconvolution FIR
KAISER_BETA = 8.0
#: ``|H|`` above which the filter is fully removed
FLOOR_HI = 0.5
#: ``|H|`` below which nothing is passed (noise would be amplified by over ``1 / FLOOR_LO``)
FLOOR_LO = 0.1


def filter_to_dict(filt: BesselFilter) -> dict[str, Any]:
    """The JSON form of a declared filter: ``{"type": "bessel", "order", "cutoff", "norm"}``."""
    return {"type": "bessel", "order": int(filt.order), "cutoff": float(filt.cutoff),
            "norm": str(filt.norm)}


def filter_from_dict(d: Any, source: str) -> BesselFilter:
    """Inverse of :func:`filter_to_dict`; errors name ``source``."""
    if not isinstance(d, Mapping) or d.get("type") != "bessel":
        raise InputError(f"{source}: \"antialias\" must be {{\"type\": \"bessel\", \"order\": "
                         f"N, \"cutoff\": HZ, \"norm\": \"mag\"}}, got {d!r}")
    if "cutoff" not in d:
        raise InputError(f"{source}: antialias: \"cutoff\" (Hz) is missing")
    try:
        return BesselFilter(cutoff=d["cutoff"], order=d.get("order", 4),
                            norm=d.get("norm", "mag"))
    except InputError as exc:
        raise InputError(f"{source}: antialias: {exc}") from None


def parse_filter(spec: str) -> BesselFilter:
    """A filter from ``"bessel:ORDER:CUTOFF[:NORM]"`` (cutoff [Hz]; norm mag, phase, delay).

    >>> parse_filter("bessel:4:1000")
    BesselFilter(cutoff=1000.0, order=4, norm='mag')
    """
    parts = str(spec).split(":")
    if len(parts) not in (3, 4) or parts[0].strip().lower() != "bessel":
        raise InputError(f"antialias filter must be 'bessel:ORDER:CUTOFF[:NORM]' (cutoff in Hz), "
                         f"got {spec!r}")
    try:
        order, cutoff = int(parts[1]), float(parts[2])
    except ValueError:
        raise InputError(f"antialias filter {spec!r}: ORDER must be an integer and CUTOFF a "
                         "number [Hz]") from None
    return BesselFilter(cutoff=cutoff, order=order, norm=parts[3].strip() if len(parts) == 4
                        else "mag")


def half_length(filt: BesselFilter, dt: float) -> int:
    """Taps each side of the deconvolution FIR for ``filt`` at sample interval ``dt`` [s]."""
    return max(HALF_LENGTH, int(math.ceil(HALF_LENGTH * 0.5 / (dt * filt.cutoff))))


def _taps(filt: BesselFilter, dt: float) -> Array:
    L = half_length(filt, dt)
    n_grid = 1 << max(12, int(math.ceil(math.log2(16 * (2 * L + 1)))))
    f = np.fft.rfftfreq(n_grid, dt)
    h = filt.response(f)
    tau0 = float(filt.group_delay(0.0))
    excess = h * np.exp(2j * np.pi * f * tau0)
    mag = np.abs(h)
    roll = np.clip((mag - FLOOR_LO) / (FLOOR_HI - FLOOR_LO), 0.0, 1.0)
    taper = 0.5 - 0.5 * np.cos(np.pi * roll)
    g = np.where(mag > FLOOR_LO, taper / np.where(mag > 0, excess, 1.0), 0.0)
    g[-1] = g[-1].real  # real at Nyquist
    imp = np.fft.irfft(g, n_grid)
    taps = np.concatenate([imp[-L:], imp[:L + 1]])
    taps = taps * np.kaiser(2 * L + 1, KAISER_BETA)
    return np.asarray(taps / taps.sum(), dtype=float)  # DC exact: H(0) = 1


def correction_response(filt: BesselFilter, dt: float, f: ArrayLike) -> NDArray[np.complex128]:
    """Response at ``f`` [Hz] of the filter followed by :func:`deconvolve` (ideal: 1)."""
    taps = _taps(filt, dt)
    fa = np.asarray(f, dtype=float)
    L = (taps.size - 1) // 2
    k = np.arange(-L, L + 1) * dt
    fir = np.exp(-2j * np.pi * np.outer(fa, k)) @ taps
    tau0 = float(filt.group_delay(0.0))
    return np.asarray(filt.response(fa) * fir * np.exp(2j * np.pi * fa * tau0))


def noise_gain(filt: BesselFilter, dt: float) -> float:
    """Standard deviation of white noise after :func:`deconvolve`, over that before [-].

    The noise a channel adds after its filter is white; the deconvolution raises it where
    ``|H| < 1`` (1.13 for a 4-pole Bessel filter at the Nyquist frequency, measured), and a
    fit that models the noise (the kinks' smoothing) must know it.
    """
    taps = _taps(filt, dt)
    spec = np.fft.rfft(taps, 1 << max(12, int(math.ceil(math.log2(8 * taps.size)))))
    w = np.ones(spec.size)
    w[0] = w[-1] = 0.5  # the one-sided grid's end points count half
    return float(math.sqrt(np.sum(w * np.abs(spec) ** 2) / np.sum(w)))


def margin(filt: BesselFilter, dt: float) -> int:
    """Samples at each end of a :func:`deconvolve` result not computed from data alone."""
    from joints.measure.calibration import shift_margin

    return half_length(filt, dt) + shift_margin(float(filt.group_delay(0.0)), dt)


def deconvolve(signal: ArrayLike, dt: float, filt: BesselFilter) -> Array:
    """The signal before the filter ``filt``: ``S = exp(j w tau_0) Y / E`` (module docs).

    Parameters
    ----------
    signal : array (n,)   uniformly sampled through ``filt``
    dt : float  [s]   sample interval
    filt : BesselFilter   the channel's analog anti-alias filter

    Returns
    -------
    ndarray (n,); the :func:`margin` samples at each end rest on a mirrored extension
    """
    from scipy.signal import oaconvolve

    from joints.measure.calibration import shift

    if not isinstance(filt, BesselFilter):
        raise InputError(f"filt must be a BesselFilter, got {type(filt).__name__}")
    y = np.asarray(signal, dtype=float)
    if y.ndim != 1:
        raise InputError(f"signal must be 1-D, got shape {y.shape}")
    L = half_length(filt, dt)
    if y.size <= 2 * L + 2:
        raise InputError(f"a record of {y.size} samples is too short to remove the anti-alias "
                         f"filter (needs more than {2 * L + 2})")
    ext = np.concatenate([y[L:0:-1], y, y[-2:-L - 2:-1]])
    out = oaconvolve(ext, _taps(filt, dt), mode="valid")
    return shift(out, -float(filt.group_delay(0.0)), dt)
