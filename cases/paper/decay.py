"""Free transient decay tests: the paper's independent checks of stiffness and friction.

A free decay of the mass from an initial displacement, measured with the same instruments:

* the natural frequency from the mean period between zero crossings of ``x`` (interpolated),
  and the stiffness ``k = M (2 pi f)^2`` (paper Table 1, "free transient vibration test");
* with friction, the amplitude lost per half cycle, ``2 fc / k`` for Coulomb friction, from
  the straight-line fit of the successive peaks of ``|x|`` (paper Table 3, "transient decay").
  A microslip ramp makes the friction weaker than ``fc`` near the turning points, where the
  mass is slow, so this test reads a lower friction than the device's level.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from joints.identify.pipeline import prepare
from joints.measure.instruments import Instruments
from joints.rig import Rig, run_rig
from joints.rig.drives import Sine


def _crossings(t: np.ndarray, x: np.ndarray) -> np.ndarray:
    """Times where x changes sign, linearly interpolated."""
    s = np.signbit(x)
    i = np.flatnonzero(s[1:] != s[:-1])
    return t[i] - x[i] * (t[i + 1] - t[i]) / (x[i + 1] - x[i])


def free_decay(rig: Rig, instruments: Instruments, calibration: Any, fs: float,
               duration: float, x0: float, seed: int) -> dict[str, Any]:
    """Natural frequency, stiffness and (with friction) friction level from a free decay.

    Returns
    -------
    dict: ``f`` [Hz], ``k`` [N/m], ``fc`` [N] (None when the decay is not linear in the
    peaks), ``half_cycles`` used.
    """
    run = run_rig(rig, Sine(amplitude=0.0, frequency=1.0), instruments, fs, duration, seed,
                  x0=x0)
    rec, _ = prepare(run.record, calibration, drift=False)
    xr = rec.require("x")
    t, x = rec.t, xr - np.median(xr[-rec.n // 10:])
    # only the part of the decay well above the noise
    big = np.abs(x) > 0.05 * np.abs(x).max()
    last = np.flatnonzero(big)[-1]
    tc = _crossings(t[: last + 1], x[: last + 1])
    if tc.size < 3:
        return {"f": None, "k": None, "fc": None, "half_cycles": int(tc.size)}
    period = 2.0 * float(np.mean(np.diff(tc)))
    f = 1.0 / period
    k = rig.mass * (2 * math.pi * f) ** 2
    peaks = np.array([np.abs(x[(t >= a) & (t < b)]).max() for a, b in zip(tc[:-1], tc[1:],
                                                                          strict=True)])
    fc = None
    if peaks.size >= 3:
        slope = np.polyfit(np.arange(peaks.size), peaks, 1)[0]  # [m per half cycle]
        fc = float(-slope * k / 2.0)
    return {"f": f, "k": k, "fc": fc, "half_cycles": int(peaks.size)}
