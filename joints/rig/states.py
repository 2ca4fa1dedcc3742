"""Fixed-step RK4 of a rig that holds laws with internal states (memory laws as elements).

The state is ``[x, v, s_1 .. s_D, z]``: position, velocity, the air dashpots' forces and the
memory laws' internal states ``z`` (their ``N_STATES`` each, in order).  The memory laws are
integrated with their OWN ``state_rate`` and ``force_state`` (:mod:`joints.laws.memory`), the
same functions the describing function uses; nothing of their physics is written here.

A slider state (``Term.slip_limits`` finite: Jenkins, each element of an Iwan law) switches its
rate where ``|z_i|`` reaches its limit.  A fixed step across that switch would be first order
(the law's own docstring: the state may pass the limit by ``h k |v|``), which would shift
every loop of the ground truth by up to ``h |v|``.  So the switch is located like the kinks of
the memoryless force: within a step every state that starts inside its limit is advanced on
its elastic branch (its rate evaluated at the state clipped just inside the limit), the
instant the first one reaches its limit is found by regula falsi on that smooth extension,
the state is set exactly to the limit there, and the step goes on from that instant with the
new branches.  A state at its limit then has the law's own slip rate (0 while the motion
pushes on, elastic once it reverses).  The memoryless force is evaluated at each stage's state
(its kinks are not located in this path).

Speed: every stage calls the laws' numpy functions (~20-90 us a call on the shared machine),
so this path is ~10-50x slower per step than :mod:`joints.rig.rk4`; keep rig records with
memory laws to a few thousand samples per second of record.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

from joints.laws.base import Term
from joints.rig.rk4 import _quad, illinois

Array = NDArray[np.float64]

#: states closer than this (relative to their limit) to a limit count as at the limit
LIMIT_TOL = 1e-12
#: most switch events located in one grid step (an Iwan law with many elements may see a few)
MAX_EVENTS = 256


class MemoryLaws:
    """The memory laws of a rig with their state slices and limits."""

    def __init__(self, laws: Sequence[Term]) -> None:
        self.laws = tuple(laws)
        sizes = [t.N_STATES for t in self.laws]
        self.n = int(sum(sizes))
        edges = np.concatenate([[0], np.cumsum(sizes)]).astype(int)
        self.slices = [slice(int(a), int(b)) for a, b in zip(edges[:-1], edges[1:], strict=True)]
        lim = [np.asarray(t.slip_limits(), float) if hasattr(t, "slip_limits")
               else np.full(t.N_STATES, np.inf) for t in self.laws]
        self.limits = np.concatenate(lim) if lim else np.zeros(0)
        self.inner = self.limits * (1.0 - LIMIT_TOL)
        self.has_limits = bool(np.any(np.isfinite(self.limits)))

    def initial(self) -> Array:
        """Internal states at rest."""
        if not self.laws:
            return np.zeros(0)
        return np.concatenate([np.asarray(t.initial_state(), float) for t in self.laws])

    def force(self, x: float | Array, v: float | Array, z: Array) -> float | Array:
        """Sum of the laws' ``force_state`` [N] (vectorised over leading axes of ``z``)."""
        f: float | Array = 0.0
        for t, sl in zip(self.laws, self.slices, strict=True):
            f = f + t.force_state(x, v, z[..., sl])
        return f

    def rate(self, x: float | Array, v: float | Array, z: Array) -> Array:
        """The laws' ``state_rate`` (vectorised over leading axes of ``z``)."""
        if len(self.laws) == 1:
            return np.asarray(self.laws[0].state_rate(x, v, z), float)
        return np.concatenate([np.asarray(t.state_rate(x, v, z[..., sl]), float)
                               for t, sl in zip(self.laws, self.slices, strict=True)], axis=-1)


def _substep(m: float, fnl: Callable[[float, float], float], ka: Sequence[float],
             rt: Sequence[float], laws: MemoryLaws, lock: NDArray[np.bool_] | None,
             x: float, v: float, s: list[float], z: Array, ta: float, tb: float, h: float,
             f0: float, fm: float, f1: float) -> tuple[float, float, list[float], Array]:
    """One RK4 step from fraction ``ta`` to ``tb`` of a grid step of length ``h``; states
    where ``lock`` is True are advanced on their elastic branch (rate at the state clipped
    just inside the limit)."""
    H = (tb - ta) * h
    fa, fmid, fb = _quad(ta, f0, fm, f1), _quad(0.5 * (ta + tb), f0, fm, f1), _quad(tb, f0, fm, f1)
    inner = laws.inner
    D = len(ka)

    def rhs(f: float, xq: float, vq: float, sq: list[float], zq: Array
            ) -> tuple[float, list[float], Array]:
        zr = zq if lock is None else np.where(lock, np.clip(zq, -inner, inner), zq)
        fmem = float(laws.force(xq, vq, zq))
        a = (f - fnl(xq, vq) - sum(sq) - fmem) / m
        ds = [ka[i] * vq - rt[i] * sq[i] for i in range(D)]
        return a, ds, laws.rate(xq, vq, zr)

    a1, d1, e1 = rhs(fa, x, v, s, z)
    x2, v2 = x + 0.5 * H * v, v + 0.5 * H * a1
    s2 = [s[i] + 0.5 * H * d1[i] for i in range(D)]
    a2, d2, e2 = rhs(fmid, x2, v2, s2, z + 0.5 * H * e1)
    x3, v3 = x + 0.5 * H * v2, v + 0.5 * H * a2
    s3 = [s[i] + 0.5 * H * d2[i] for i in range(D)]
    a3, d3, e3 = rhs(fmid, x3, v3, s3, z + 0.5 * H * e2)
    x4, v4 = x + H * v3, v + H * a3
    s4 = [s[i] + H * d3[i] for i in range(D)]
    a4, d4, e4 = rhs(fb, x4, v4, s4, z + H * e3)
    xn = x + H / 6.0 * (v + 2.0 * (v2 + v3) + v4)
    vn = v + H / 6.0 * (a1 + 2.0 * (a2 + a3) + a4)
    sn = [s[i] + H / 6.0 * (d1[i] + 2.0 * (d2[i] + d3[i]) + d4[i]) for i in range(D)]
    zn = z + H / 6.0 * (e1 + 2.0 * (e2 + e3) + e4)
    return xn, vn, sn, zn


def _grid_step(m: float, fnl: Callable[[float, float], float], ka: Sequence[float],
               rt: Sequence[float], laws: MemoryLaws, x: float, v: float, s: list[float],
               z: Array, h: float, f0: float, fm: float, f1: float
               ) -> tuple[float, float, list[float], Array, int]:
    """One grid step with the slider switches located; returns the new state and the number
    of switches met."""
    if not laws.has_limits:
        xn, vn, sn, zn = _substep(m, fnl, ka, rt, laws, None, x, v, s, z, 0.0, 1.0, h, f0, fm, f1)
        return xn, vn, sn, zn, 0
    lim = laws.limits
    ta = 0.0
    events = 0
    for _ in range(MAX_EVENTS):
        lock = np.abs(z) < laws.inner
        xn, vn, sn, zn = _substep(m, fnl, ka, rt, laws, lock, x, v, s, z, ta, 1.0, h, f0, fm, f1)
        hit = lock & (np.abs(zn) >= lim)
        if not hit.any():
            return xn, vn, sn, zn, events
        # the first state to reach its limit, on the smooth elastic extension
        best: tuple[float, int, tuple[float, float, list[float], Array]] | None = None
        for i in np.flatnonzero(hit):
            sgn = 1.0 if zn[i] > 0 else -1.0
            ga, gb = sgn * z[i] - lim[i], sgn * zn[i] - lim[i]

            def g(c: float, i: int = int(i), sgn: float = sgn, lock: Any = lock, x: Any = x,
                  v: Any = v, s: Any = s, z: Any = z, ta: float = ta) -> tuple[float, Any]:
                st = _substep(m, fnl, ka, rt, laws, lock, x, v, s, z, ta, c, h, f0, fm, f1)
                return sgn * st[3][i] - lim[i], st

            c, st = illinois(g, ta, 1.0, ga, gb, 1e-12 * (abs(lim[i]) + abs(gb - ga)), 1e-15,
                             80, (xn, vn, sn, zn))
            if best is None or c < best[0]:
                best = (c, int(i), st)
        assert best is not None
        ta, _, (x, v, s, z) = best
        z = z.copy()
        # every state at (or, to the locating tolerance, past) its limit sits exactly on it
        near = lock & (np.abs(z) >= laws.inner)
        z[near] = np.sign(z[near]) * lim[near]
        events += 1
        if ta >= 1.0:
            return x, v, s, z, events
    xn, vn, sn, zn = _substep(m, fnl, ka, rt, laws, None, x, v, s, z, ta, 1.0, h, f0, fm, f1)
    return xn, vn, sn, zn, events


def rk4_states(m: float, fnl: Callable[[float, float], float], laws: MemoryLaws,
               ka: Sequence[float], rt: Sequence[float], F: list[float], Fm: list[float],
               h: float, x: float, v: float) -> tuple[Array, Array, Array, Array, int]:
    """RK4 for ``m a = F - fnl(x, v) - sum s - sum f_law(x, v, z)`` with the dashpots
    ``ds_i/dt = ka_i v - rt_i s_i`` and the laws' ``dz/dt = state_rate(x, v, z)`` from rest.

    Parameters
    ----------
    m : float  [kg]
    fnl : memoryless force ``f(x, v)`` [N] for floats
    laws : MemoryLaws
    ka, rt : dashpot stiffnesses [N/m] and inverse relaxation times [1/s]
    F, Fm : applied force [N] at the grid points and the midpoints
    h : float  [s]   x, v : float  [m, m/s]   initial state

    Returns
    -------
    X, V : (n + 1,)   S : (n + 1, D) dashpot forces [N]   Z : (n + 1, N) law states
    events : int      slider switches located
    """
    n = len(Fm)
    X = np.empty(n + 1)
    V = np.empty(n + 1)
    S = np.empty((n + 1, len(ka)))
    Z = np.empty((n + 1, laws.n))
    s = [0.0] * len(ka)
    z = laws.initial()
    X[0], V[0], S[0], Z[0] = x, v, s, z
    events = 0
    for j in range(n):
        x, v, s, z, e = _grid_step(m, fnl, ka, rt, laws, x, v, s, z, h, F[j], Fm[j], F[j + 1])
        events += e
        X[j + 1], V[j + 1], S[j + 1], Z[j + 1] = x, v, s, z
    return X, V, S, Z, events
