"""Fixed-step RK4 of the rig on Python floats, with event location at the kinks of its force.

The scalar inner loop takes ~2 us per step.  A step that crosses a kink of the memoryless
force (bumper contact ``|x| = gap``, where the contact damping makes the force jump; the
ends ``|v| = v_slip`` of a microslip ramp) is split at the crossing, each piece integrated
as the smooth extension of its side, so the convergence stays fourth order.  The callers
are in :mod:`joints.rig.integrate`.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from typing import TypeVar

from joints.laws.terms import Constant, Coulomb, Cubic, Deadband, Linear, QuadraticDamping, Term

T = TypeVar("T")


def scalar_force(terms: Sequence[Term]) -> tuple[Callable[[float, float], float],
                                                 Callable[[float, float, float, float], float]]:
    """The memoryless force for Python floats, for the integrator's inner loop.

    Returns ``force(x, v)`` and ``force_at(x, v, xd, vd)``: the same force but with every
    "which piece" decision (contact or not, on the microslip ramp or not) taken at the
    decision point ``(xd, vd)`` -- the smooth extension of the piece that contains that
    point, which event location integrates over.  ``force(x, v) == force_at(x, v, x, v)``
    to rounding (the microslip ramp multiplies in another order).  ``force`` is written out
    rather than calling ``force_at`` because it is the hot path (four calls per RK4 step).

    The formulas are those of the terms' ``force`` (``joints.laws.terms``), written for scalars
    because numpy's per-call overhead (~1 us) would make a 10^6-step loop take tens of
    seconds; a test checks they agree.  Terms of other types fall back to their own
    ``force`` (correct, slower; no event location for their kinks).
    """
    K = sum(t.k for t in terms if type(t) is Linear)
    C = sum(t.c for t in terms if type(t) is Linear)
    K3 = sum(t.k3 for t in terms if type(t) is Cubic)
    C2 = sum(t.c2 for t in terms if type(t) is QuadraticDamping)
    F0 = sum(t.f0 for t in terms if type(t) is Constant)
    FS = sum(t.fc for t in terms if type(t) is Coulomb and t.v_slip == 0.0)
    ramps = tuple((t.fc, 1.0 / t.v_slip) for t in terms
                  if type(t) is Coulomb and t.v_slip > 0.0 and t.fc != 0.0)
    dead = tuple((t.gap, t.k, t.c) for t in terms if type(t) is Deadband)
    known = (Linear, Cubic, QuadraticDamping, Constant, Coulomb, Deadband)
    other = tuple(t for t in terms if type(t) not in known)

    def force_at(x: float, v: float, xd: float, vd: float) -> float:
        f = K * x + C * v
        if K3:
            f += K3 * x * x * x
        if C2:
            f += C2 * v * abs(v)
        if F0:
            f += F0
        if FS:
            f += FS if vd > 0.0 else (-FS if vd < 0.0 else 0.0)
        for fc, ivs in ramps:
            r = vd * ivs
            f += fc if r >= 1.0 else (-fc if r <= -1.0 else fc * v * ivs)
        for gap, kc, cc in dead:
            if xd > gap:
                f += kc * (x - gap) + cc * v
            elif xd < -gap:
                f += kc * (x + gap) + cc * v
        for t in other:
            f += float(t.force(x, v))
        return f

    def force(x: float, v: float) -> float:
        f = K * x + C * v
        if K3:
            f += K3 * x * x * x
        if C2:
            f += C2 * v * abs(v)
        if F0:
            f += F0
        if FS:
            f += FS if v > 0.0 else (-FS if v < 0.0 else 0.0)
        for fc, ivs in ramps:
            r = v * ivs
            f += fc if r >= 1.0 else (-fc if r <= -1.0 else fc * r)
        for gap, kc, cc in dead:
            if x > gap:
                f += kc * (x - gap) + cc * v
            elif x < -gap:
                f += kc * (x + gap) + cc * v
        for t in other:
            f += float(t.force(x, v))
        return f

    return force, force_at


def kink_points(terms: Sequence[Term]) -> tuple[tuple[float, ...], tuple[float, ...]]:
    """Where the memoryless force is not smooth: displacements (deadband contact, where the
    contact damping makes the force jump) and velocities (ends of the microslip ramps, or
    v = 0 of a pure sign)."""
    xk: set[float] = set()
    vk: set[float] = set()
    for t in terms:
        if type(t) is Deadband and (t.k != 0.0 or t.c != 0.0):
            xk.update((t.gap, -t.gap))
        elif type(t) is Coulomb and t.fc != 0.0:
            vk.update((t.v_slip, -t.v_slip))
    return tuple(sorted(xk)), tuple(sorted(vk))


Force = Callable[[float, float, float, float], float]


def _quad(th: float, f0: float, fm: float, f1: float) -> float:
    """The applied force inside a grid step: quadratic through ``f0, fm, f1`` at 0, 1/2, 1."""
    return f0 * (1.0 - th) * (1.0 - 2.0 * th) + fm * 4.0 * th * (1.0 - th) \
        + f1 * th * (2.0 * th - 1.0)


def _sub(fat: Force, m: float, ka: Sequence[float], rt: Sequence[float], z: list[float],
         d: tuple[float, float], ta: float, tb: float, h: float, f0: float, fm: float,
         f1: float) -> list[float]:
    """One RK4 step of ``z = [x, v, s_1 ..]`` from fraction ``ta`` to ``tb`` of a grid step
    of length ``h`` (force :func:`_quad`), the joint force's pieces locked to those at the
    decision point ``d = (xd, vd)`` (its smooth extension)."""
    xd, vd = d
    M = len(ka)
    H = (tb - ta) * h
    fa, fmid, fb = _quad(ta, f0, fm, f1), _quad(0.5 * (ta + tb), f0, fm, f1), _quad(tb, f0, fm, f1)
    if M <= 1:
        # the common case (no dashpot or one), unrolled
        k_, r_ = (ka[0], rt[0]) if M else (0.0, 0.0)
        x, v, s = z[0], z[1], (z[2] if M else 0.0)
        a1 = (fa - fat(x, v, xd, vd) - s) / m
        d1 = k_ * v - r_ * s
        x2, v2, s2 = x + 0.5 * H * v, v + 0.5 * H * a1, s + 0.5 * H * d1
        a2 = (fmid - fat(x2, v2, xd, vd) - s2) / m
        d2 = k_ * v2 - r_ * s2
        x3, v3, s3 = x + 0.5 * H * v2, v + 0.5 * H * a2, s + 0.5 * H * d2
        a3 = (fmid - fat(x3, v3, xd, vd) - s3) / m
        d3 = k_ * v3 - r_ * s3
        x4, v4, s4 = x + H * v3, v + H * a3, s + H * d3
        a4 = (fb - fat(x4, v4, xd, vd) - s4) / m
        d4 = k_ * v4 - r_ * s4
        out = [x + H / 6.0 * (v + 2.0 * (v2 + v3) + v4), v + H / 6.0 * (a1 + 2.0 * (a2 + a3) + a4)]
        return out + [s + H / 6.0 * (d1 + 2.0 * (d2 + d3) + d4)] if M else out
    idx = range(M)

    def rhs(f: float, q: list[float]) -> list[float]:
        a = (f - fat(q[0], q[1], xd, vd) - sum(q[2:])) / m
        return [q[1], a] + [ka[i] * q[1] - rt[i] * q[2 + i] for i in idx]

    k1 = rhs(fa, z)
    k2 = rhs(fmid, [zi + 0.5 * H * ki for zi, ki in zip(z, k1, strict=True)])
    k3 = rhs(fmid, [zi + 0.5 * H * ki for zi, ki in zip(z, k2, strict=True)])
    k4 = rhs(fb, [zi + H * ki for zi, ki in zip(z, k3, strict=True)])
    return [zi + H / 6.0 * (a + 2.0 * (b + c) + e)
            for zi, a, b, c, e in zip(z, k1, k2, k3, k4, strict=True)]


def illinois(g: Callable[[float], tuple[float, T]], a: float, b: float, ga: float, gb: float,
             tol: float, width: float, maxiter: int, at_b: T) -> tuple[float, T]:
    """Root of ``g`` in ``(a, b)`` by Illinois regula falsi (the event locator of the rig).

    Parameters
    ----------
    g : callable   ``c -> (value, payload)``: the function whose sign changes over the bracket,
        and what was computed to get it (a state), returned with the root
    a, b : float   the bracket; ga, gb : float   ``g`` at its ends (opposite signs)
    tol : float   stop when ``|g(c)| <= tol``; width : float   or when ``b - a <= width``
    maxiter : int   at most this many evaluations
    at_b : payload returned when no evaluation is made (``maxiter`` 0)

    Returns
    -------
    (c, payload at c)
    """
    side, c, payload = 0, b, at_b
    for _ in range(maxiter):
        c = (a * gb - b * ga) / (gb - ga)
        if not a < c < b:
            c = 0.5 * (a + b)
        gc, payload = g(c)
        if abs(gc) <= tol or b - a <= width:
            break
        if (gc > 0.0) == (gb > 0.0):
            b, gb = c, gc
            if side == -1:
                ga *= 0.5
            side = -1
        else:
            a, ga = c, gc
            if side == 1:
                gb *= 0.5
            side = 1
    return c, payload


def _event_step(fat: Force, m: float, ka: Sequence[float], rt: Sequence[float],
                z: list[float], h: float, f0: float, fm: float, f1: float,
                xk: tuple[float, ...], vk: tuple[float, ...]) -> list[float]:
    """One grid step split at every kink it crosses (event location).

    Each piece is integrated as the smooth extension of the force's piece it starts in
    (decision point ``d``) to the instant the state reaches the next kink (Illinois regula
    falsi on RK4 sub-steps, to 1e-10 of the step's change); the decision point then moves
    just across that kink.  So no RK4 stage mixes two pieces: the jump of the contact
    damping force and the slope changes at the microslip ramp ends cost no order of
    accuracy (a test shows fourth-order convergence).
    """
    ta = 0.0
    d = (z[0], z[1])
    for _ in range(16):
        zn = _sub(fat, m, ka, rt, z, d, ta, 1.0, h, f0, fm, f1)
        first: tuple[float, list[float], int, float, float] | None = None
        for i, ks in ((0, xk), (1, vk)):
            for k in ks:
                if (d[i] > k) == (zn[i] > k):
                    continue
                # locate z[i] == k on the smooth extension
                ga, gb = z[i] - k, zn[i] - k

                def g(c: float, i: int = i, k: float = k, z: list[float] = z,
                      d: tuple[float, float] = d, ta: float = ta) -> tuple[float, list[float]]:
                    zc = _sub(fat, m, ka, rt, z, d, ta, c, h, f0, fm, f1)
                    return zc[i] - k, zc

                c, zc = illinois(g, ta, 1.0, ga, gb, 1e-10 * abs(gb - ga), 1e-14, 60, zn)
                if first is None or c < first[0]:
                    first = (c, zc, i, k, zn[i] - z[i])
        if first is None:
            return zn
        ta, z, i, k, dz = first
        # the new piece, decided just across the kink (any offset beyond rounding will do)
        off = math.copysign(1e-9 * (abs(k) + abs(dz)), dz)
        d = (k + off, z[1]) if i == 0 else (z[0], k + off)
    return _sub(fat, m, ka, rt, z, d, ta, 1.0, h, f0, fm, f1)


def rk4(m: float, fnl: Callable[[float, float], float],
        fat: Callable[[float, float, float, float], float], ka: float, rt: float,
        kinks: tuple[tuple[float, ...], tuple[float, ...]], F: list[float], Fm: list[float],
        h: float, x: float, v: float) -> tuple[list[float], list[float], list[float]]:
    """Classical RK4 for ``m a = F - fnl(x, v) - s``, ``ds/dt = ka v - rt s`` (one air
    dashpot, or none with ``ka = rt = 0``); ``F`` at grid points, ``Fm`` at midpoints.

    Unrolled for speed; a step whose end lies on the other side of a kink than its start
    is redone by :func:`_event_step`.
    """
    n = len(Fm)
    X = [0.0] * (n + 1)
    V = [0.0] * (n + 1)
    S = [0.0] * (n + 1)
    X[0], V[0] = x, v
    s = 0.0
    xk, vk = kinks
    check = bool(xk or vk)
    kas, rts = ((ka,), (rt,)) if (ka or rt) else ((), ())
    im, h2, h6 = 1.0 / m, 0.5 * h, h / 6.0
    for j in range(n):
        fm = Fm[j]
        a1 = (F[j] - fnl(x, v) - s) * im
        d1 = ka * v - rt * s
        x2, v2, s2 = x + h2 * v, v + h2 * a1, s + h2 * d1
        a2 = (fm - fnl(x2, v2) - s2) * im
        d2 = ka * v2 - rt * s2
        x3, v3, s3 = x + h2 * v2, v + h2 * a2, s + h2 * d2
        a3 = (fm - fnl(x3, v3) - s3) * im
        d3 = ka * v3 - rt * s3
        x4, v4, s4 = x + h * v3, v + h * a3, s + h * d3
        a4 = (F[j + 1] - fnl(x4, v4) - s4) * im
        d4 = ka * v4 - rt * s4
        xn = x + h6 * (v + 2.0 * (v2 + v3) + v4)
        vn = v + h6 * (a1 + 2.0 * (a2 + a3) + a4)
        sn = s + h6 * (d1 + 2.0 * (d2 + d3) + d4)
        if check:
            hit = False
            for k in xk:
                if (x > k) != (xn > k):
                    hit = True
                    break
            if not hit:
                for k in vk:
                    if (v > k) != (vn > k):
                        hit = True
                        break
            if hit:
                z = _event_step(fat, m, kas, rts, [x, v, s][: 2 + len(kas)], h, F[j], fm,
                                F[j + 1], xk, vk)
                xn, vn, sn = z[0], z[1], (z[2] if kas else 0.0)
        x, v, s = xn, vn, sn
        X[j + 1], V[j + 1], S[j + 1] = x, v, s
    return X, V, S


def rk4_many(m: float, fat: Callable[[float, float, float, float], float],
             ka: Sequence[float], rt: Sequence[float], kinks: tuple[tuple[float, ...], tuple[float, ...]],
             F: list[float], Fm: list[float], h: float, x: float,
             v: float) -> tuple[list[float], list[float], list[list[float]]]:
    """RK4 with several air dashpots (generic lists; slower, rarely needed)."""
    xk, vk = kinks
    z = [x, v] + [0.0] * len(ka)
    Z = [z]
    for j in range(len(Fm)):
        z = _event_step(fat, m, ka, rt, z, h, F[j], Fm[j], F[j + 1], xk, vk)
        Z.append(z)
    return [q[0] for q in Z], [q[1] for q in Z], [q[2:] for q in Z]
