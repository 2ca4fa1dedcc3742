"""The paper's error analysis: how the net-force error grows with the ratio of drive to
natural frequency, by Monte Carlo on the virtual rig.

"Well below resonance, the error was dominated by that of the force transducer. At resonance,
when the applied force is small, the error is roughly that of the accelerometer. However,
above resonance, when the applied and inertial forces are similar in magnitude, the net force
is the small difference between the two large numbers and the error grows large."

For a linear spring-mass (stiffness k, damping ratio zeta) driven at ``r = w / w_n`` with
each channel's noise a fraction ``e_F``, ``e_a`` of its RMS, the net force ``f = F - M a``
has the relative error

    |df| / |f| = sqrt( e_F^2 |1 - r^2 + 2 i zeta r|^2 + e_a^2 r^4 ) / |1 + 2 i zeta r|,

because ``|F| = |k - M w^2 + i c w| |x|`` and ``M |a| = M w^2 |x|`` while ``|f| = |k + i c w|
|x|``.  The Monte Carlo runs the rig with the paper's instruments, corrects them with the
calibration, and measures ``rms(f_measured - f_true) / rms(f_true)``.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
from scipy.interpolate import CubicSpline

from cases.paper.experiments import ramp_period
from joints.identify.fsmap import net_force
from joints.identify.pipeline import prepare
from joints.measure.instruments import Instruments
from joints.rig import PAPER_FN, Flexure, Rig, paper_flexure, run_rig
from joints.rig.drives import RampedSine

ZETA = 0.01  # damping ratio of the error-analysis rig (the paper's "linear undamped" + a bit)
AMPLITUDE = 2e-3  # [m] response amplitude the drive force is scaled to


def closed_form(r: np.ndarray | float, e_f: float, e_a: float, zeta: float = ZETA) -> np.ndarray:
    """Relative net-force error of a linear spring-mass at frequency ratio ``r`` (see above)."""
    r = np.asarray(r, float)
    num = np.sqrt(e_f**2 * np.abs(1 - r**2 + 2j * zeta * r) ** 2 + e_a**2 * r**4)
    return num / np.abs(1 + 2j * zeta * r)


def error_rig(mass: float) -> Rig:
    """The bare flexure rig with a damping ratio ZETA (no transducer friction: linear)."""
    k = paper_flexure(mass).k
    return Rig(mass=mass, elements=(Flexure(k=k, c=2 * ZETA * math.sqrt(k * mass)),))


def net_force_error(rig: Rig, ratio: float, instruments: Instruments, calibration: Any,
                    fs: float, duration: float, seed: int) -> tuple[float, float]:
    """Relative net-force error of one rig run: over the whole band, and in the drive's band.

    ``rms(f_net measured - f_net true) / rms(f_net true)``; the second number keeps only the
    error below three times the drive frequency, the part a fit cannot average away (what
    is left there after calibration: residual delays and gains, drift).
    """
    f = ratio * PAPER_FN
    k = sum(e.k for e in rig.parts if isinstance(e, Flexure))
    c = sum(e.c for e in rig.parts if isinstance(e, Flexure))
    w = 2 * math.pi * f
    amp = AMPLITUDE * abs(k - rig.mass * w * w + 1j * c * w)
    ramp = ramp_period(f, max(2.0, 20.0 / f))
    run = run_rig(rig, RampedSine(amplitude=amp, frequency=f, ramp_period=ramp), instruments,
                  fs, duration, seed)
    rec, _ = prepare(run.record, calibration)
    # the corrected channels all show the state the displacement channel saw: the truth a
    # displacement delay (pure + filter group delay) earlier
    tau = run.truth.delays["x"]
    keep = rec.t - tau >= run.truth.t[0]
    true = CubicSpline(run.truth.t, run.truth.joint_force)(rec.t[keep] - tau)
    err = net_force(rec.force, rec.require("a"), rig.mass)[keep] - true
    spec = np.fft.rfft(err)
    freq = np.fft.rfftfreq(err.size, 1.0 / fs)
    inband = np.fft.irfft(np.where(freq <= 3.0 * f, spec, 0.0), err.size)
    scale = np.sqrt(np.mean(true**2))
    return float(np.sqrt(np.mean(err**2)) / scale), float(np.sqrt(np.mean(inband**2)) / scale)


def error_analysis(ratios: Sequence[float], setups: Sequence[tuple[Instruments, Any]],
                   fs: float, duration: float, mass: float, seed0: int,
                   progress: Callable[[str], None] | None = None) -> dict[str, Any]:
    """Net-force error over frequency ratios and instrument sets (each with its calibration).

    Returns
    -------
    dict with ``ratios``, ``errors`` (runs x ratios), ``median``, ``p10``, ``p90``, the same
    in the drive's band (``errors_inband``, ``median_inband``) and the ``closed_form`` for
    the noise of force and acceleration.
    """
    rig = error_rig(mass)
    errs = np.zeros((len(setups), len(ratios)))
    inband = np.zeros_like(errs)
    for i, (inst, cal) in enumerate(setups):
        if progress:
            progress(f"error analysis: instrument set {i + 1} of {len(setups)}")
        for j, r in enumerate(ratios):
            errs[i, j], inband[i, j] = net_force_error(rig, float(r), inst, cal, fs, duration,
                                                       seed0 + 100 * i + j)
    e_f = instruments_noise(setups[0][0], "force")
    e_a = instruments_noise(setups[0][0], "a")
    return {"ratios": [float(r) for r in ratios], "errors": errs.tolist(),
            "median": np.median(errs, axis=0).tolist(),
            "p10": np.percentile(errs, 10, axis=0).tolist(),
            "p90": np.percentile(errs, 90, axis=0).tolist(),
            "errors_inband": inband.tolist(), "median_inband": np.median(inband, axis=0).tolist(),
            "closed_form": closed_form(np.asarray(ratios), e_f, e_a).tolist(),
            "noise_rel": {"force": e_f, "a": e_a}, "zeta": ZETA, "runs": len(setups)}


def instruments_noise(inst: Instruments, channel: str) -> float:
    """Relative noise of a channel [-] (fraction of its RMS)."""
    return float(inst.channel(channel).noise_rel)
