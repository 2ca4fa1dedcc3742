"""Refine the displacement channel's delay on the test record itself, from ``v = dx/dt``.

Why: the proof-mass calibration (:mod:`joints.measure.calibration`) gives the delays of ``v``, ``a`` and
``force`` relative to ``x``.  Their delays relative to *each other* come out accurate (those
comparisons are coherent over a wide band), but every one of them shares the error of ``x``
itself, whose white noise swamps its falling spectrum at the high frequencies where a delay
shows.  Measured on 12 rig chains (``paper_instruments``, 8 s calibration at 2.5 kHz): the
x-relative delays were off by 6.3 us rms, almost the same for all three channels.  In the
force-state map an ``x`` late by ``tau`` reads as ``k x(t - tau) ~ k x - k tau v``: a damping
error ``k tau`` (0.06 N s/m, 2 % of the paper's dashpot, per 6 us on its 9.5 kN/m flexure).

The test record pins that common error down: whatever the joint, a measured velocity is the
derivative of the measured displacement, so with ``x`` lagging by ``d``,
``v(t) = g x'(t + d) ~ g x' + g d x''``, and the least-squares fit of ``v`` on ``x'`` and ``x''``
(zero-phase Savitzky-Golay derivatives over a band a few times the drive frequency, where
``x`` is clean) gives the residual lag ``d``.
Its uncertainty comes from a jackknife over contiguous time blocks; it is combined with the
calibration's own (``delay_std`` of ``v``) by inverse variances, so a record that says little
(a broadband or very slow drive) changes little.

Examples
--------
>>> import numpy as np
>>> from joints.measure.calibration import Calibration
>>> from joints.io.record import Record
>>> t = np.arange(20000) / 2500.0
>>> w = 2 * np.pi * 5.0
>>> x = 1e-3 * np.sin(w * (t - 8e-6))               # x late by 8 us against v, a and force
>>> v = 1e-3 * w * np.cos(w * t)
>>> zero, one = {"x": 0.0, "v": 0.0, "force": 0.0}, {"x": 1.0, "v": 1.0, "force": 1.0}
>>> cal = Calibration(delay=zero, gain=one, delay_std={"x": 0.0, "v": 5e-6, "force": 5e-6},
...                   gain_std=zero, reference="x", proof_mass=1.0)
>>> new, info = refine_x_delay(Record(t, 0.0 * t, x, v, None), cal)
>>> round(info.delay * 1e6, 2), round(new.delay["x"] * 1e6, 2)
(8.0, 8.0)
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from joints.errors import InputError
from joints.io.record import Record
from joints.measure.calibration import Calibration, calibrated_channels
from joints.measure.channels import (
    band_derivatives,
    differentiate,
    dominant_frequency,
    lowpass,
    uniform_dt,
)

BAND_MULT = 4.0   # derivative band: this many times the drive frequency (x clean there)
BLOCKS = 8        # contiguous time blocks of the jackknife uncertainty
MIN_CYCLES = 4    # a block must hold this many drive cycles
GRAM_CHUNK = 1 << 18   # samples per chunk of the normal equations


@dataclass(frozen=True)
class XDelayRefinement:
    """What :func:`refine_x_delay` found and applied.

    Attributes
    ----------
    applied : bool
    delay : float  [s]        residual lag of x behind v measured on the record
    delay_std : float  [s]    its uncertainty (jackknife over time blocks)
    calibration_std : float  [s]   the calibration's uncertainty of x against v
    correction : float  [s]   what was applied: the inverse-variance weighted ``delay``
    gain : float              the fitted ``v / x'`` (1 for a calibrated record)
    band : float  [Hz]        derivative band
    message : str             why not applied, or a one-line summary
    """

    applied: bool
    delay: float = 0.0
    delay_std: float = math.inf
    calibration_std: float = 0.0
    correction: float = 0.0
    gain: float = math.nan
    band: float = 0.0
    message: str = ""


def _derivatives(x: np.ndarray, dt: float, f_max: float) -> np.ndarray:
    """Columns x', x'' (zero-phase, band ``f_max``) and 1."""
    out = np.empty((x.size, 3))
    out[:, 0] = differentiate(x, dt, 1, f_max=f_max)
    out[:, 1] = differentiate(x, dt, 2, f_max=f_max)
    out[:, 2] = 1.0
    return out


def _lag(G: np.ndarray, h: np.ndarray) -> tuple[float, float]:
    """Lag of x behind v [s] and the gain v / x' from the normal equations of
    ``v ~ g x' + g d x'' + b``."""
    p = np.linalg.solve(G, h)
    return float(p[1] / p[0]), float(p[0])


def refine_x_delay(record: Record, cal: Calibration, *, band_mult: float = BAND_MULT,
                   blocks: int = BLOCKS) -> tuple[Calibration, XDelayRefinement]:
    """The calibration with the delay of ``x`` refined on ``record`` (``v = dx/dt``).

    ``v(t) ~ g x'(t + d) ~ g x'(t) + g d x''(t)`` fitted by linear least squares (with an
    offset) on the calibrated record; the lag ``d`` of x from the whole record, its standard
    error from ``blocks`` contiguous blocks; the correction ``w d`` with
    ``w = s_c^2 / (s_c^2 + s_d^2)`` (``s_c`` the calibration's ``delay_std`` of ``v``) is added
    to the delay of ``x`` (by which :func:`apply_calibration` advances it).

    Parameters
    ----------
    record : Record   the raw test record (as :func:`apply_calibration` takes it), with
        measured ``x`` and ``v``
    cal : Calibration   relative to ``x`` (``cal.reference == "x"``)
    band_mult : float   derivative band = this many times the drive frequency (> 1)
    blocks : int        time blocks for the uncertainty (>= 2)

    Returns
    -------
    (Calibration, XDelayRefinement)
        The refined calibration (``cal`` itself when nothing was applied) and what was done.
    """
    if not isinstance(record, Record):
        raise InputError(f"record: expected a Record, got {type(record).__name__}")
    if not (isinstance(band_mult, (int, float)) and band_mult > 1 and math.isfinite(band_mult)):
        raise InputError(f"band_mult must be a number > 1, got {band_mult!r}")
    if isinstance(blocks, bool) or not isinstance(blocks, int) or blocks < 2:
        raise InputError(f"blocks must be an integer >= 2, got {blocks!r}")
    if record.x is None or record.v is None:
        return cal, XDelayRefinement(False, message="x and v are not both measured")
    if cal.reference != "x" or "v" not in cal.delay:
        return cal, XDelayRefinement(False, message="the calibration is not relative to x")
    # only x and v are needed: the other channels are not corrected here
    xv = calibrated_channels(record, cal, ("x", "v"))
    dt = uniform_dt(record.t, record.source)
    x_c, v_c = xv.pop("x"), xv.pop("v")
    fd = dominant_frequency(x_c, dt)
    n = x_c.size
    if not (fd > 0 and math.isfinite(fd)) or n * dt * fd < blocks * MIN_CYCLES:
        return cal, XDelayRefinement(False, message=f"too few drive cycles ({n * dt * fd:.3g}) "
                                     f"for {blocks} blocks of {MIN_CYCLES}")
    f_max = min(band_mult * fd, 0.1 / dt)
    edge = max(8, int(round(2.0 / (fd * dt))))   # two drive periods: the stencils' end windows
    # both sides through the same zero-phase low-pass, so that content of v beyond the band
    # (impacts, friction steps) does not meet a derivative of x that lacks it
    # float32 transforms: their rounding (~1e-7 of the rms) is far below the channels' noise
    fb = min(2.0 * f_max, 0.1 / dt)
    try:
        # x' and x'' in the low-passed x's own spectrum: one inverse transform each
        d1, d2, slope = band_derivatives(x_c, dt, f_max, fb, edge, n - edge)
    except InputError:   # stencils wider than the ends allow: in the time domain
        A = _derivatives(lowpass(x_c, dt, f_max, single=True), dt, fb)[edge:n - edge]
        d1, d2, slope = A[:, 0], A[:, 1], 0.0
    del x_c
    v = lowpass(v_c, dt, f_max, single=True)[edge:n - edge]
    del v_c
    # block jackknife: the lag with one contiguous block left out (blocks of a ramped drive
    # hold unequal information, which a plain scatter of block estimates would misjudge)
    edges = np.linspace(0, v.size, blocks + 1).astype(int)
    Gs = np.zeros((blocks, 3, 3))
    hs = np.zeros((blocks, 3))
    for b, (i, j) in enumerate(zip(edges[:-1], edges[1:], strict=True)):
        for c0 in range(i, j, GRAM_CHUNK):   # the columns [x', x'', 1] a chunk at a time
            c1 = min(j, c0 + GRAM_CHUNK)
            Z = np.empty((c1 - c0, 3))
            Z[:, 0] = d1[c0:c1]
            Z[:, 0] += slope
            Z[:, 1] = d2[c0:c1]
            Z[:, 2] = 1.0
            Gs[b] += Z.T @ Z
            hs[b] += v[c0:c1] @ Z
    G, h = Gs.sum(axis=0), hs.sum(axis=0)
    d, gain = _lag(G, h)
    loo = np.array([_lag(G - Gs[b], h - hs[b])[0] for b in range(blocks)])
    d_std = float(math.sqrt((blocks - 1) / blocks * np.sum((loo - loo.mean()) ** 2)))
    s_c = float(cal.delay_std.get("v", 0.0))
    if not (math.isfinite(d) and math.isfinite(d_std)) or s_c <= 0.0:
        return cal, XDelayRefinement(False, d, d_std, s_c, 0.0, gain, f_max,
                                     "no calibration uncertainty to weigh against" if s_c <= 0
                                     else "the record's estimate is not finite")
    w = s_c ** 2 / (s_c ** 2 + d_std ** 2)
    corr = w * d
    new_std = math.sqrt(w) * d_std   # the combined uncertainty of x against v
    delay = dict(cal.delay, x=cal.delay["x"] + corr)
    # every other channel is known against x no better than the combined uncertainty
    dstd = {c: (new_std if c != "x" else 0.0) for c in cal.delay_std}
    out = dataclasses.replace(cal, delay=delay, delay_std=dstd)
    msg = (f"x delay refined on the record (v = dx/dt, band {f_max:.3g} Hz): x behind v by "
           f"{d * 1e6:.3g} +- {d_std * 1e6:.2g} us, calibration +- {s_c * 1e6:.2g} us; "
           f"applied {corr * 1e6:.3g} us")
    return out, XDelayRefinement(True, d, d_std, s_c, corr, gain, f_max, msg)
