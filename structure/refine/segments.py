"""A record cut into segments, each simulated from its own initial state by the compiled core.

Multiple shooting: a long record is split into ``n`` consecutive segments; segment ``s``
starts from a state ``(x0_s, v0_s)`` -- the measured one, or one estimated with the law --
and is driven by the measured force over its own samples only.  A model that drifts, or is
unstable on the way to the optimum, then spoils one segment's error instead of the whole
record's, and the segments' simulations are independent of each other (any order, any
worker).

The measured force is known at the samples; between them the simulation needs it at the
RK4 stage times.  Linear interpolation attenuates content near Nyquist (by ``sinc^2(f/fs)``,
23 % at 0.28 fs), so the force is first interpolated band-limited onto the step grid
(``interp="bandlimited"``: a polyphase FIR, ``scipy.signal.resample_poly``; ``"periodic"``:
zero-padded spectrum, for a record of whole periods; ``"linear"``: as the samples are).

The single joint is the fixed-base one-node boom ``m a = F - f(x, v)``
(:func:`structure.discover.compare.rig_boom`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from joints.errors import InputError
from joints.laws.surface import Surface
from joints.laws.table import Table
from structure.boom import Boom, Link

Array = NDArray[np.float64]
INTERP = ("bandlimited", "periodic", "linear")
#: RK4 steps per shortest natural period bound (as structure.simulate.integrate.OMEGA_H)
OMEGA_H = 0.15
#: fewest segment samples: a segment must hold a few natural periods to say anything
MIN_SEGMENT = 16
#: simulated values are clipped to this many times the largest measured one, so that a
#: diverging trial keeps a finite, large error instead of overflowing
CLIP = 10.0
#: band-limited interpolation filter: half length in input samples and Kaiser beta
FIR_HALF = 64
FIR_BETA = 10.0


def upsample(f: Array, r: int, how: str) -> Array:
    """``f`` on a grid ``r`` times finer, ``(n - 1) r + 1`` values; sample ``j`` at ``j r``."""
    n = f.size
    if r == 1 or how == "linear":
        tf = np.arange((n - 1) * r + 1) / r
        return np.interp(tf, np.arange(n), f)
    if how == "periodic":
        S = np.fft.rfft(f)
        if n % 2 == 0:
            S[-1] = 0.0   # the Nyquist bin of an even record has no defined phase
        P = np.zeros(n * r // 2 + 1, complex)
        P[:S.size] = S
        return np.fft.irfft(P * r, n=n * r)[:(n - 1) * r + 1]
    from scipy.signal import firwin, resample_poly

    # a long Kaiser-windowed sinc: interpolation error ~2e-6 of the amplitude up to 0.8 of
    # Nyquist (scipy's default window leaves a 1e-3 passband ripple, a 0.1 % force gain)
    window = firwin(2 * FIR_HALF * r + 1, 1.0 / r, window=("kaiser", FIR_BETA))
    return resample_poly(f, r, 1, padtype="line", window=window)[:(n - 1) * r + 1]


@dataclass(frozen=True, eq=False)
class Segments:
    """A record prepared for segment simulation.

    Parameters
    ----------
    t : ndarray (n,)  [s]   uniform sample times
    force : ndarray (n,)  [N]
    x : ndarray (n,)  [m]   measured displacement
    v : ndarray (n,)  [m/s]   velocity (measured or derived): the starting states
    v_measured : bool   True when ``v`` is a measured channel (then also fitted)
    starts : ndarray (n_seg,) int   first sample of each segment
    stops : ndarray (n_seg,) int    one past the last sample of each segment
    substeps : int   RK4 steps per sample
    f_fine : ndarray ((n - 1) substeps + 1,)  [N]   the force on the step grid
    interp : str   how ``f_fine`` was made
    """

    t: Array
    force: Array
    x: Array
    v: Array
    v_measured: bool
    starts: NDArray[np.int64]
    stops: NDArray[np.int64]
    substeps: int
    f_fine: Array
    interp: str

    @property
    def n_segments(self) -> int:
        """Number of segments."""
        return int(self.starts.size)

    @property
    def dt(self) -> float:
        """Sample interval [s]."""
        return float(self.t[1] - self.t[0])

    @property
    def h(self) -> float:
        """RK4 step [s]."""
        return self.dt / self.substeps

    @property
    def index(self) -> NDArray[np.int64]:
        """Sample indices of all segments, concatenated."""
        return np.concatenate([np.arange(a, b) for a, b in zip(self.starts, self.stops,
                                                                strict=True)])

    def x0(self) -> Array:
        """Measured displacement at each segment's start [m]."""
        return self.x[self.starts].copy()

    def v0(self) -> Array:
        """Velocity at each segment's start [m/s]."""
        return self.v[self.starts].copy()


def _omega_bound(law: Surface | Table, mass: float, x: Array, v: Array) -> float:
    """An upper bound of the tangent natural frequency [rad/s] over the measured states."""
    sel = slice(None, None, max(1, x.size // 2000))
    k = float(np.max(np.abs(law.dfdx(x[sel], v[sel]))))
    c = float(np.max(np.abs(law.dfdv(x[sel], v[sel]))))
    return math.sqrt(k / mass) + c / mass


def choose_substeps(law: Surface | Table, mass: float, x: Array, v: Array, dt: float) -> int:
    """RK4 steps per sample: ``0.15`` rad per step at the stiffest measured state, >= 1."""
    om = _omega_bound(law, mass, x, v)
    return max(1, math.ceil(dt * om / OMEGA_H)) if om > 0 else 1


def split(t: Array, force: Array, x: Array, v: Array, v_measured: bool, *,
          n_segments: int | None = None, segment_length: float | None = None,
          substeps: int = 1, interp: str = "bandlimited") -> Segments:
    """Cut a record into consecutive segments of (nearly) equal length.

    Parameters
    ----------
    t, force, x, v : arrays (n,)   [s], [N], [m], [m/s]
    v_measured : bool
    n_segments : int, optional    number of segments
    segment_length : float, optional  [s]   instead: the length of each (the last takes the
        remainder); give at most one of the two (neither: one segment)
    substeps : int   RK4 steps per sample
    interp : str   "bandlimited", "periodic" or "linear" (module docstring)
    """
    t = np.asarray(t, float)
    n = t.size
    if n < MIN_SEGMENT:
        raise InputError(f"refine: the record has {n} samples, need >= {MIN_SEGMENT}")
    dt = np.diff(t)
    if np.max(np.abs(dt - dt.mean())) > 1e-6 * dt.mean():
        raise InputError("refine: the record must be uniformly sampled")
    if interp not in INTERP:
        raise InputError(f"interp must be one of {INTERP}, got {interp!r}")
    if n_segments is not None and segment_length is not None:
        raise InputError("give the number of segments or their length, not both")
    if segment_length is not None:
        if not (math.isfinite(segment_length) and segment_length > 0):
            raise InputError(f"segment length must be > 0 s, got {segment_length!r}")
        n_segments = max(1, int((n - 1) * dt.mean() // segment_length))
    ns = 1 if n_segments is None else n_segments
    if isinstance(ns, bool) or not isinstance(ns, (int, np.integer)) or ns < 1:
        raise InputError(f"segments must be an integer >= 1, got {n_segments!r}")
    if n // ns < MIN_SEGMENT:
        raise InputError(f"{ns} segments of a {n}-sample record are shorter than "
                         f"{MIN_SEGMENT} samples; use fewer")
    edges = np.round(np.linspace(0, n, int(ns) + 1)).astype(np.int64)
    f_fine = upsample(np.asarray(force, float), int(substeps), interp)
    return Segments(t, np.asarray(force, float), np.asarray(x, float), np.asarray(v, float),
                    bool(v_measured), edges[:-1], edges[1:], int(substeps), f_fine, interp)


class Simulator:
    """Simulates every segment of a :class:`Segments` for one law and mass.

    The compiled core runs each segment in one call (``structure.simulate.compiled.run``;
    ctypes releases the GIL, so several simulators run in threads at once); without a
    compiler, or for a law the core cannot pack, the numpy reference path of
    ``structure.simulate.integrate`` runs instead (``method`` says which).
    """

    def __init__(self, seg: Segments, law: Surface | Table, mass: float) -> None:
        self.seg = seg
        self.boom = Boom((float(mass),), (Link(law, source="refine"),), base="fixed",
                         source="refine")
        self.model = None
        self.method = "reference"
        try:
            from structure.simulate import compiled
            from structure.simulate.pack import pack

            self.model = compiled.CModel(pack(self.boom))
            self.method = "compiled"
        except Exception:  # noqa: BLE001 - no compiler, or a law the core does not pack
            self.model = None

    def run(self, x0: Array, v0: Array) -> tuple[list[Array], list[Array], NDArray[np.bool_]]:
        """Simulated x [m] and v [m/s] of each segment at its samples, and which succeeded.

        A segment that diverges keeps its outputs up to there; the rest are set to the
        clip level (module constant ``CLIP`` times the largest measured value), as is any
        output beyond it, so that its error is large and finite.
        """
        seg = self.seg
        xlim = CLIP * float(np.max(np.abs(seg.x))) or 1.0
        vlim = CLIP * float(np.max(np.abs(seg.v))) or 1.0
        xs, vs, ok = [], [], np.ones(seg.n_segments, bool)
        for s, (a, b) in enumerate(zip(seg.starts, seg.stops, strict=True)):
            L = int(b - a)
            x, v, good = self._one(int(a), L, float(x0[s]), float(v0[s]))
            ok[s] = good and x.size == L
            if x.size < L:
                x = np.concatenate([x, np.full(L - x.size, xlim)])
                v = np.concatenate([v, np.full(L - v.size, vlim)])
            xs.append(np.clip(np.nan_to_num(x, nan=xlim), -xlim, xlim))
            vs.append(np.clip(np.nan_to_num(v, nan=vlim), -vlim, vlim))
        return xs, vs, ok

    def _one(self, a: int, L: int, x0: float, v0: float) -> tuple[Array, Array, bool]:
        seg = self.seg
        r = seg.substeps
        n_steps = (L - 1) * r
        f = seg.f_fine[a * r: a * r + n_steps + 1]
        if L == 1:
            return np.array([x0]), np.array([v0]), True
        if self.model is not None:
            from structure.simulate import compiled

            nst = self.model.n_state
            state0 = np.zeros(nst)
            # positions, then velocities (structure/native/boom_core.h); any internal law
            # states after them start relaxed
            state0[0], state0[1] = x0, v0
            out = compiled.run(self.model, seg.h, n_steps, [0], f[:, None], r, state0,
                               energy=False)
            return out.state[:, 0], out.state[:, 1], out.status == compiled.FS_OK
        from structure.simulate.integrate import simulate
        from structure.simulate.loads import Sampled

        tf = np.arange(n_steps + 1, dtype=float) * seg.h
        load = Sampled(tf, f[:, None], (1,), source="measured force")
        res = simulate(self.boom, load, float(tf[-1]), x0=[x0], v0=[v0], dt=seg.h,
                       output_interval=seg.h * r, method="reference", energy=False)
        return res.x[:, 0], res.v[:, 0], bool(res.success)


def merge(parts: list[Segments]) -> Segments:
    """Several records' segments as one :class:`Segments` (no segment crosses a record).

    The records are laid end to end; each record's force on the step grid is padded to
    ``n substeps`` values so that sample ``j`` of the whole stays at step ``j substeps``.
    """
    if len(parts) == 1:
        return parts[0]
    first = parts[0]
    for p in parts[1:]:
        if p.substeps != first.substeps or abs(p.dt - first.dt) > 1e-9 * first.dt:
            raise InputError("refine: the records must share one sample interval")
        if p.v_measured != first.v_measured:
            raise InputError("refine: either every record measures v or none does")
    r = first.substeps
    t, F, x, v, ff, starts, stops = [], [], [], [], [], [], []
    at = 0
    for p in parts:
        n = p.t.size
        t.append(first.dt * (at + np.arange(n)))
        F.append(p.force)
        x.append(p.x)
        v.append(p.v)
        ff.append(np.concatenate([p.f_fine, np.zeros(n * r - p.f_fine.size)]))
        starts.append(p.starts + at)
        stops.append(p.stops + at)
        at += n
    return Segments(np.concatenate(t), np.concatenate(F), np.concatenate(x), np.concatenate(v),
                    first.v_measured, np.concatenate(starts), np.concatenate(stops), r,
                    np.concatenate(ff), first.interp)
