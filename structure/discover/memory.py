"""The kind of memory a link's residual holds: rate-independent hysteresis or rate-dependent relaxation.

A residual force that no memoryless term holds is a loop in ``(x, f)``.  How that loop changes
across the record tells its kind.  A *rate-independent* hysteresis (a spring and slider, a
microslipping interface) makes a loop that depends on the path of ``x`` only: its size and shape
follow the amplitude, not the speed at which the path is run.  A *rate-dependent* relaxation (a
spring and dashpot in series, an air spring) is linear: its loop scales with the amplitude and
changes with the frequency.

The record is cut into contiguous time windows, each at its own amplitude and frequency content
(a ramped drive sweeps the amplitude, a broadband drive spreads the frequency).  Each window's
residual is predicted from the other windows by a linear spring and damper plus one of two
families of history states computed from the measured ``x`` along the whole record
(:func:`joints.identify.memory.play`, the rate-independent states of Jenkins elements of several
yield widths; :func:`joints.identify.memory.maxwell_state`, the rate-dependent states of Maxwell
elements of several relaxation times).  The family that predicts the windows it was not fitted on
names the kind: the loops it extrapolates to another amplitude or frequency are the loops the
joint makes there.  Per window the residual's equivalent loop (``k_eq``, loss stiffness
``c_eq w``, at its amplitude and dominant frequency) is listed as the evidence a person reads.

Examples
--------
>>> import numpy as np
>>> from joints.identify.memory import play
>>> t = np.arange(0.0, 8.0, 1e-3)
>>> x = 3e-3 * np.sin(np.pi * t / 4) ** 2 * np.sin(2 * np.pi * 15 * t)
>>> r = 1.5e4 * play(x, 4.0 / 1.5e4)              # a Jenkins element, k 15 kN/m, fs 4 N
>>> r = r + np.random.default_rng(1).normal(0.0, 0.05, t.size)
>>> memory_kind(t, x, np.gradient(x, t), r).kind
'hysteresis'
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from joints.errors import InputError
from joints.identify.memory import (
    FITTED_LAWS,
    KIND_MARGIN,
    LAW_KIND,
    PLAY_WIDTHS,
    TAU_FACTORS,
    RecordLoop,
    dominant_frequency,
    maxwell_state,
    play,
)

Array = NDArray[np.float64]

#: carrier cycles (of the dominant frequency) per time window: a few cycles make a loop, and
#: windows shorter than a drive's amplitude ramp see the loop at different amplitudes
KIND_CYCLES = 8
#: fewest and most windows
MIN_WINDOWS, MAX_WINDOWS = 4, 32
#: a family must predict at least this share of the held-out windows' residual (beyond a
#: linear spring and damper) for a kind to be named: below, the windows' loops are noise
MIN_KIND_SHARE = 0.1
#: what each kind is, in words
KIND_WORDS = {"hysteresis": "rate-independent hysteresis (a loop that follows the path of x: "
                            "it changes with the amplitude, not with the frequency)",
              "relaxation": "rate-dependent relaxation (a linear loop that changes with the "
                            "frequency, not its shape with the amplitude)"}


@dataclass(frozen=True)
class MemoryKind:
    """What the windows of a residual say about its memory.

    Parameters
    ----------
    kind : str     "hysteresis", "relaxation" or "none" (no family predicts the windows, or
        the two do equally well: the kind is not determined by this record)
    shares : dict  share of the held-out windows' residual variance (beyond a linear spring and
        damper fitted the same way) that each family predicts: ``{"hysteresis": h,
        "relaxation": r}``
    loops : tuple of RecordLoop   the residual's equivalent loop per window
    explanation : str   the verdict in words and numbers
    """

    kind: str
    shares: dict[str, float]
    loops: tuple[RecordLoop, ...]
    explanation: str

    @property
    def laws(self) -> tuple[str, ...]:
        """The memory laws fitted for this kind (none for "none")."""
        return tuple(lw for lw in FITTED_LAWS if LAW_KIND.get(lw) == self.kind)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready."""
        return {"kind": self.kind, "shares": dict(self.shares),
                "windows": [lp.to_dict() for lp in self.loops], "explanation": self.explanation}


def _family(name: str, t: Array, x: Array, f0: float) -> Array:
    span = float(np.ptp(x)) or 1.0
    if name == "hysteresis":
        return np.column_stack([play(x, c * span) for c in PLAY_WIDTHS])
    w = 2.0 * math.pi * max(f0, 1e-6)
    return np.column_stack([maxwell_state(t, x, c / w) for c in TAU_FACTORS])


def _held_out_sse(A: Array, y: Array, edges: Array) -> float:
    """Sum of squares of each window predicted by a least-squares fit to the others."""
    scale = np.sqrt(np.sum(A * A, axis=0))
    scale[scale == 0] = 1.0
    As = A / scale
    G = As.T @ As
    b = As.T @ y
    sse = 0.0
    for k in range(edges.size - 1):
        sl = slice(int(edges[k]), int(edges[k + 1]))
        Ak, yk = As[sl], y[sl]
        coef, *_ = np.linalg.lstsq(G - Ak.T @ Ak, b - Ak.T @ yk, rcond=None)
        e = yk - Ak @ coef
        sse += float(e @ e)
    return sse


def _window_loop(t: Array, x: Array, v: Array, r: Array) -> RecordLoop:
    A = np.column_stack([x - x.mean(), v, np.ones_like(x)])
    coef, *_ = np.linalg.lstsq(A, r, rcond=None)
    return RecordLoop(dominant_frequency(t, x), math.sqrt(2.0) * float(np.std(x)),
                      float(coef[0]), float(coef[1]))


def memory_kind(t: ArrayLike, x: ArrayLike, v: ArrayLike, residual: ArrayLike, *,
                windows: int | None = None) -> MemoryKind:
    """Name the memory of a residual force by how its loop changes across the record.

    Parameters
    ----------
    t, x, v : arrays (n,)  [s], [m], [m/s]   the link's time and relative motion
    residual : array (n,)  [N]   the link's force minus its model along the measured path
    windows : int, optional   contiguous time windows, each predicted from the others
        (default: windows of ``KIND_CYCLES`` cycles of the dominant frequency, within
        ``MIN_WINDOWS`` .. ``MAX_WINDOWS``)

    Returns
    -------
    MemoryKind
    """
    ta, xa, va, ra = (np.asarray(a, float) for a in (t, x, v, residual))
    n = ta.size
    if any(a.ndim != 1 or a.size != n for a in (xa, va, ra)):
        raise InputError("memory_kind: t, x, v and the residual must be 1-D arrays of one length")
    if windows is not None and (isinstance(windows, bool) or not isinstance(
            windows, (int, np.integer)) or windows < 2):
        raise InputError(f"memory_kind: windows must be an integer >= 2, got {windows!r}")
    if not all(np.all(np.isfinite(a)) for a in (ta, xa, va, ra)):
        raise InputError("memory_kind: t, x, v and the residual must be finite")
    if windows is None:
        cycles = dominant_frequency(ta, xa) * float(ta[-1] - ta[0])
        windows = int(min(max(round(cycles / KIND_CYCLES), MIN_WINDOWS), MAX_WINDOWS))
    if n < 64 * windows:
        raise InputError(f"memory_kind: {n} samples are too few for {windows} windows "
                         f"(need >= {64 * windows})")
    from joints.effects.library import smooth_states

    # the states low-passed above their motion band: a play operator of a small width would
    # otherwise follow the noise of x, and a Maxwell state of a short time the noise of v
    xs, vs, _ = smooth_states(ta, xa, va)
    edges = np.linspace(0, n, int(windows) + 1).astype(int)
    f0 = dominant_frequency(ta, xs)
    base = np.column_stack([xs, vs, np.ones(n)])
    sse0 = _held_out_sse(base, ra, edges)
    shares = {}
    for name in ("hysteresis", "relaxation"):
        A = np.column_stack([base, _family(name, ta, xs, f0)])
        shares[name] = max(0.0, 1.0 - _held_out_sse(A, ra, edges) / sse0) if sse0 > 0 else 0.0
    loops = tuple(_window_loop(ta[a:b], xs[a:b], vs[a:b], ra[a:b])
                  for a, b in zip(edges[:-1], edges[1:], strict=True))
    h, rl = shares["hysteresis"], shares["relaxation"]
    if max(h, rl) < MIN_KIND_SHARE:
        kind = "none"
    elif h > rl + KIND_MARGIN:
        kind = "hysteresis"
    elif rl > h + KIND_MARGIN:
        kind = "relaxation"
    else:
        kind = "none"
    amps = [lp.amplitude for lp in loops]
    freqs = [lp.frequency for lp in loops]
    q = [lp.loss_stiffness for lp in loops]
    facts = (f"{windows} windows at amplitudes {min(amps):.3g}-{max(amps):.3g} m, dominant "
             f"frequencies {min(freqs):.3g}-{max(freqs):.3g} Hz, the residual's loss stiffness "
             f"{min(q):.3g}-{max(q):.3g} N/m; each window predicted from the others: play "
             f"operators (rate-independent) explain {h:.1%}, Maxwell states (rate-dependent) "
             f"{rl:.1%} beyond a linear spring and damper")
    if kind == "none":
        expl = f"memory kind not determined: {facts}"
    else:
        expl = f"{KIND_WORDS[kind]}: {facts}"
    return MemoryKind(kind, shares, loops, expl)
