"""Forced response curves by pseudo-arclength continuation in frequency or force amplitude.

The branch ``R(Q, lam) = 0`` (``structure.harmonic.solve``; ``lam`` the excitation frequency
``w`` or the force amplitude ``F``) is followed in scaled unknowns
``z = [Q / q_scale, (lam - lam0) / lam_scale]`` (``q_scale`` the peak of the tangent-linear
response over the range, ``lam_scale`` the range), so that one unit of arclength is the
range in the parameter or the peak in the response.  Each step:

* **predictor** -- the unit tangent ``t`` solving ``[dR/dz; t_prev'] t = [0; 1]``;
  ``z_p = z + ds t``;
* **corrector** -- Newton on ``R(z) = 0``, ``t . (z - z_p) = 0`` (Keller's pseudo-arclength
  condition), which passes turning points where ``dR/dQ`` is singular; a step whose
  residual grows is halved (up to ``BACKTRACK`` times: across the kinks of a non-smooth
  law's slopes a full Newton step can cycle), and the corrector may run past
  ``CORRECTOR_MAXITER`` while it keeps contracting;
* **linear algebra** -- both are bordered systems ``[[dR/dQ, dR/dlam], [t']]``, solved by
  block elimination on the block-tridiagonal ``dR/dQ`` (``solve.Factor.bordered``: one
  refinement step, the full matrix only where that leaves a residual above 1e-11);
* **adaptive step** -- ``ds`` grows by 1.5 after a corrector of at most 3 iterations, shrinks
  after a slow one, and is halved and the step retried when the corrector fails or the
  tangent turns by more than ``MAX_TURN`` rad; the curve ends with a message when ``ds``
  falls below ``ds_min``;
* **turning points** -- where ``dlam/ds`` changes sign; the fold's parameter is the vertex of
  the parabola ``lam(s)`` through the three points around it;
* **stability** -- Floquet multipliers (or Hill's method, ``structure.harmonic.stability``)
  for every point, computed at every point (the default for Hill's method, whose small
  problems are cheap) or by this rule (the default for Floquet multipliers, k =
  ``STABILITY_STRIDE``): computed at the ends, at every k-th point and at the four points
  around each turning point; then, between two computed neighbours, at the midpoint
  whenever their verdicts differ, a turning point lies between them, either spectral radius
  (the largest non-rigid ``|mu|``) is within ``STABILITY_MARGIN`` of 1, or the two radii
  differ by more than ``STABILITY_MARGIN``, until no pair asks for more; a point left
  between two computed ones takes their common verdict (``Branch.assessed`` tells which
  were computed).  A change of stability is a multiplier crossing the unit circle: the rule
  computes every point next to one whose radius is within the margin of 1, and between
  computed points the radius moved by less than the margin; what it could miss is a
  multiplier that crosses the circle and comes back between two computed points whose
  radii both stay farther than the margin from 1.

The last point is corrected onto ``lam = lam_end`` exactly.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from joints.errors import InputError, NumericalError
from structure.harmonic import stability
from structure.harmonic.aft import amplitude_of, first_harmonic
from structure.harmonic.solve import Bands, Evaluation, Factor, Problem, evaluate_point, initial_guess, newton

Array = NDArray[np.float64]
#: corrector: tolerance (residual relative to the force scale), iterations
CORRECTOR_RTOL = 1e-9
#: a turn above MAX_TURN is accepted as a corner of the curve within this many halvings of
#: the least step
CORNER_STEPS = 2
CORRECTOR_MAXITER = 12
#: ... and at most this many while a damped corrector keeps contracting (the residual
#: falling by a quarter or more per iteration: a Newton step halved across a kink of a
#: non-smooth law's slopes converges linearly)
CORRECTOR_MAXITER_DAMPED = 40
#: halvings of a Newton step whose residual grows
BACKTRACK = 4
#: largest angle between consecutive tangents [rad]
MAX_TURN = 0.5
DEFAULT_POINTS = 100
#: stability rule (module notes): every k-th point, and the margin of the spectral radius
STABILITY_STRIDE = 8
STABILITY_MARGIN = 0.05


@dataclass(frozen=True, eq=False)
class Branch:
    """A forced response curve.

    Parameters
    ----------
    parameter : str   "frequency" or "force": what was continued
    frequency : ndarray (n,)  [Hz]
    force : ndarray (n,)  [N]   force amplitude of ``F sin(w t)``
    Q : ndarray (n, n_dof, 2H+1)  [m]   displacement coefficients (a free base first)
    stable : ndarray (n,) bool   Floquet multipliers (or Hill's method), at every point by
        the rule of the module notes
    exponents : ndarray (n, 2 n_dof) complex  [1/s]   Floquet exponents (NaN where not assessed)
    turning : tuple of dict   turning points: index (the point before it), frequency [Hz], force [N]
    iterations : ndarray (n,) int   corrector iterations
    success : bool   False when the curve ended before the range did
    message : str
    problem : Problem
    assessed : ndarray (n,) bool or None   points whose stability was computed (the others
        take the verdict of the assessed points around them); None: stability not assessed
    """

    parameter: str
    frequency: Array
    force: Array
    Q: Array
    stable: NDArray[np.bool_]
    exponents: NDArray[np.complex128]
    turning: tuple[dict[str, Any], ...]
    iterations: NDArray[np.intp]
    success: bool
    message: str
    problem: Problem = field(repr=False)
    assessed: NDArray[np.bool_] | None = None

    @property
    def n_points(self) -> int:
        """Points on the curve."""
        return int(self.frequency.size)

    def nodes(self) -> Array:
        """Coefficients of the nodes 1..N (n, N, 2H+1) [m]."""
        return self.Q[:, self.problem.node_slice]

    def h1(self) -> Array:
        """First-harmonic amplitude of every node (n, N) [m]."""
        return first_harmonic(self.nodes())

    def amplitude(self) -> Array:
        """Half peak-to-peak displacement of every node over the period (n, N) [m]."""
        return amplitude_of(self.problem.basis, self.nodes())

    def summary(self) -> dict[str, Any]:
        """JSON-ready facts of the curve."""
        amp = self.amplitude()
        d = self.problem.node if self.problem.node >= 1 else self.problem.boom.n_nodes
        i = int(np.argmax(amp[:, d - 1]))
        return {"parameter": self.parameter, "points": self.n_points, "success": self.success,
                "message": self.message, "harmonics": self.problem.basis.n_harmonics,
                "time_samples": self.problem.basis.n_time, "state": self.problem.state,
                "node": self.problem.node, "stable_points": int(np.sum(self.stable)),
                "stability_assessed_points": (None if self.assessed is None
                                              else int(np.sum(self.assessed))),
                "turning_points": list(self.turning),
                "peak": {"frequency": float(self.frequency[i]), "force": float(self.force[i]),
                         "node": d, "amplitude": float(amp[i, d - 1])}}


def _q_scale_frequency(pb: Problem, w0: float, w1: float, F: float) -> float:
    ws = np.linspace(w0, w1, 200)
    peak = 0.0
    for w in ws:
        Q = initial_guess(pb, w, F)
        peak = max(peak, float(np.max(np.abs(Q[pb.node_slice, 1:]))))
    return peak if peak > 0 else 1e-6


@dataclass
class _Point:
    z: Array
    ev: Evaluation
    t: Array
    it: int


class _Lin:
    """The continuation's ``dR/dz = [A, col]``: ``A`` the scaled block-tridiagonal ``dR/dQ``,
    ``col`` the scaled ``dR/dlam``; solved with the arclength row as a bordered system."""

    def __init__(self, A: Bands, col: Array) -> None:
        self.A, self.col = A, col
        self._lu: Factor | None = None

    def finite(self) -> bool:
        return self.A.finite() and bool(np.isfinite(self.col).all())

    def factor(self) -> Factor:
        if self._lu is None:
            self._lu = self.A.factor()
        return self._lu

    def bordered(self, t: Array, r: Array, g: float) -> tuple[Array, float]:
        """``[[A, col], [t']] [x; y] = [r; g]``."""
        try:
            lu = self.factor()
        except np.linalg.LinAlgError:
            # an exactly singular A (at a fold): the bordered matrix in full
            n = self.A.n
            M = np.empty((n + 1, n + 1))
            M[:n, :n] = self.A.dense()
            M[:n, n] = self.col
            M[n] = t
            z = np.linalg.solve(M, np.concatenate([r, [g]]))
            return z[:n], float(z[n])
        return lu.bordered(self.col, t[:-1], float(t[-1]), r, g)


class _Tracer:
    def __init__(self, pb: Problem, param: str, fixed: float, lam0: float, lam1: float,
                 qs: float) -> None:
        self.pb, self.param, self.fixed = pb, param, fixed
        self.lam0, self.ls, self.qs = lam0, lam1 - lam0, qs
        self.shape = (pb.n_dof, pb.basis.n_coeff)

    def unpack(self, z: Array) -> tuple[Array, float, float]:
        Q = (z[:-1] * self.qs).reshape(self.shape)
        lam = self.lam0 + z[-1] * self.ls
        return (Q, lam, self.fixed) if self.param == "frequency" else (Q, self.fixed, lam)

    def pack(self, Q: Array, lam: float) -> Array:
        return np.concatenate([Q.ravel() / self.qs, [(lam - self.lam0) / self.ls]])

    def lam(self, z: Array) -> float:
        return self.lam0 + float(z[-1]) * self.ls

    def eval(self, z: Array) -> tuple[Evaluation, _Lin]:
        Q, w, F = self.unpack(z)
        ev = evaluate_point(self.pb, Q, w, F)
        dl = ev.dw if self.param == "frequency" else ev.dF
        return ev, _Lin(ev.bands.scaled(self.qs), dl * self.ls)

    def tangent(self, Jz: _Lin, t_prev: Array) -> Array:
        x, y = Jz.bordered(t_prev, np.zeros(Jz.A.n), 1.0)
        t = np.concatenate([x, [y]])
        return t / np.linalg.norm(t)

    def correct(self, zp: Array, t: Array, lam_fixed: float | None = None
                ) -> tuple[Array, Evaluation, _Lin, int] | None:
        z = zp.copy()
        if lam_fixed is not None:
            z[-1] = (lam_fixed - self.lam0) / self.ls
        try:
            ev, Jz = self.eval(z)
        except (NumericalError, FloatingPointError):
            return None
        r_prev = math.inf
        for it in range(CORRECTOR_MAXITER_DAMPED + 1):
            r = float(np.max(np.abs(ev.R)))
            if lam_fixed is None:
                g = float(t @ (z - zp))
                done = r <= CORRECTOR_RTOL * ev.scale and abs(g) < 1e-10
            else:
                done = r <= CORRECTOR_RTOL * ev.scale
            if done:
                return z, ev, Jz, it
            # past CORRECTOR_MAXITER only while the (damped) iterates keep contracting
            if it >= CORRECTOR_MAXITER and not r < 0.75 * r_prev:
                return None
            if it == CORRECTOR_MAXITER_DAMPED or not Jz.finite():
                return None
            r_prev = r
            try:
                if lam_fixed is None:
                    dq, dlam = Jz.bordered(t, -ev.R, -g)
                else:
                    dq, dlam = Jz.factor().solve(-ev.R), 0.0
            except np.linalg.LinAlgError:
                return None
            dz = np.concatenate([dq, [dlam]])
            # damped: halve the step while the residual grows (a Newton cycle across the
            # kinks of a non-smooth law's slopes), at most BACKTRACK times
            step = 1.0
            for k in range(BACKTRACK + 1):
                zt = z + step * dz
                try:
                    evt, Jzt = self.eval(zt)
                except (NumericalError, FloatingPointError):
                    evt = None
                if evt is not None and (float(np.max(np.abs(evt.R))) < r or k == BACKTRACK):
                    break
                step *= 0.5
            if evt is None:
                return None
            z, ev, Jz = zt, evt, Jzt
        return None


def _fold(s: Array, lam: Array) -> float:
    """Vertex of the parabola through three (s, lam) points."""
    c = np.polyfit(s - s[1], lam, 2)
    if c[0] == 0.0:
        return float(lam[1])
    return float(np.polyval(c, -c[1] / (2 * c[0])))


def trace(pb: Problem, param: str, lam_start: float, lam_end: float, fixed: float, *,
          points: int = DEFAULT_POINTS, max_points: int | None = None,
          stability_method: str | None = "auto", stability_stride: int | None = None,
          q_scale: float | None = None) -> Branch:
    """Continue the forced response in one parameter (module notes).

    Parameters
    ----------
    pb : Problem
    param : str   "frequency" (``lam`` is w [rad/s], ``fixed`` the force [N]) or "force"
        (``lam`` is F [N], ``fixed`` the frequency w [rad/s])
    lam_start, lam_end : float   the range, ``lam_start < lam_end``
    fixed : float   the other parameter
    points : int   about how many points the curve should have (sets the first step)
    max_points : int, optional   hard limit (default ``20 points``)
    stability_method : str or None   "auto" (default), "floquet", "hill", or None (not
        assessed), as ``stability.stability``
    stability_stride : int, optional   assess every k-th point (and more by the rule of the
        module notes); default 1 for Hill's method, ``STABILITY_STRIDE`` for Floquet
        multipliers; 1 assesses every point
    q_scale : float, optional  [m]   response scale of the arclength (default: module notes)

    Raises
    ------
    NumericalError
        The first point does not converge (a law that diverges, or no solution).
    """
    if stability_method not in ("auto", "floquet", "hill", None):
        raise InputError(f"stability_method must be 'auto', 'floquet', 'hill' or None, "
                         f"got {stability_method!r}")
    if param not in ("frequency", "force"):
        raise InputError(f"param must be 'frequency' or 'force', got {param!r}")
    if not (math.isfinite(lam_start) and math.isfinite(lam_end) and lam_start < lam_end):
        raise InputError(f"the range must be finite and increasing, got {lam_start!r}:{lam_end!r}")
    if stability_stride is not None and (isinstance(stability_stride, bool) or not isinstance(
            stability_stride, int) or stability_stride < 1):
        raise InputError(f"stability_stride must be an integer >= 1, got {stability_stride!r}")
    if isinstance(points, bool) or not isinstance(points, int) or points < 2:
        raise InputError(f"points must be an integer >= 2, got {points!r}")
    max_points = max_points or 20 * points
    if param == "frequency":
        w0, F0 = lam_start, fixed
        qs = q_scale or _q_scale_frequency(pb, lam_start, lam_end, fixed)
    else:
        w0, F0 = fixed, lam_start
    first = newton(pb, initial_guess(pb, w0, F0), w0, F0)
    if param == "force":
        qs = q_scale or max(float(np.max(np.abs(first.Q[pb.node_slice, 1:]))) * lam_end / lam_start,
                            1e-12)
    tr = _Tracer(pb, param, fixed, lam_start, lam_end, qs)
    z = tr.pack(first.Q, lam_start)
    ev, Jz = tr.eval(z)
    e = np.zeros(z.size)
    e[-1] = 1.0
    t = tr.tangent(Jz, e)
    if t[-1] < 0:
        t = -t
    # the arclength of one resonance is about 1 (up) + 1 (down) + 0.5 (the range, mostly
    # covered off resonance at the largest step)
    ds0 = 2.5 / points
    ds, ds_max, ds_min = ds0, 2.0 * ds0, 1e-4 * ds0
    pts = [_Point(z, ev, t, first.iterations)]
    arc = [0.0]
    message, success = "ok", True
    while len(pts) < max_points:
        cur = pts[-1]
        zp = cur.z + ds * cur.t
        res = tr.correct(zp, cur.t)
        if res is not None:
            zn, evn, Jzn, it = res
            tn = tr.tangent(Jzn, cur.t)
            turn = math.acos(min(1.0, abs(float(tn @ cur.t))))
            # a turn that stays large as the step shrinks is a corner of the curve (the
            # slip onset of a Jenkins slider, whose loop area grows linearly from it):
            # accepted once the step is within CORNER_STEPS halvings of its limit
            if turn > MAX_TURN and ds > ds_min * 2.0**CORNER_STEPS:
                res = None
        if res is None:
            ds *= 0.5
            if ds < ds_min:
                success = False
                message = (f"continuation stopped at {tr.lam(cur.z):.6g} "
                           f"{'rad/s' if param == 'frequency' else 'N'}: the step fell below its "
                           "limit (the corrector kept failing)")
                break
            continue
        if tr.lam(zn) > lam_end:
            # land on the end of the range exactly
            frac = (lam_end - tr.lam(cur.z)) / max(tr.lam(zn) - tr.lam(cur.z), 1e-300)
            zg = cur.z + min(max(frac, 0.0), 1.0) * (zn - cur.z)
            end = tr.correct(zg, cur.t, lam_fixed=lam_end)
            if end is not None:
                ze, eve, Jze, ite = end
                pts.append(_Point(ze, eve, tr.tangent(Jze, cur.t), ite))
                arc.append(arc[-1] + float(np.linalg.norm(ze - cur.z)))
                break
        if tr.lam(zn) < lam_start - 1e-9 * abs(tr.ls):
            success = False
            message = "the curve turned back out of the range below its start"
            break
        pts.append(_Point(zn, evn, tn, it))
        arc.append(arc[-1] + float(np.linalg.norm(zn - cur.z)))
        grown = float(np.max(np.abs(zn[:-1]))) / 2.0
        if grown > 1.0:
            # the response outgrew the scale that was guessed for it: rescale the arclength
            # metric so that steps keep resolving the curve (the tangent re-normalised)
            for p in pts:
                p.z = p.z.copy()
                p.z[:-1] /= grown
                p.t = p.t.copy()
                p.t[:-1] /= grown
                p.t /= np.linalg.norm(p.t)
            tr.qs *= grown
        if it <= 3:
            ds = min(1.5 * ds, ds_max)
        elif it >= 7:
            ds = max(0.7 * ds, ds_min)
    else:
        success = False
        message = f"stopped after {max_points} points before the end of the range"
    return _branch(pb, tr, param, pts, np.array(arc), success, message, stability_method,
                   stability_stride)


def _branch(pb: Problem, tr: _Tracer, param: str, pts: list[_Point], arc: Array, success: bool,
            message: str, stability_method: str | None, stability_stride: int | None) -> Branch:
    n = len(pts)
    Q = np.zeros((n, pb.n_dof, pb.basis.n_coeff))
    w = np.zeros(n)
    F = np.zeros(n)
    for i, p in enumerate(pts):
        Q[i], w[i], F[i] = tr.unpack(p.z)
    lam = w if param == "frequency" else F
    turning = []
    tl = np.array([p.t[-1] for p in pts])
    for i in range(1, n - 1):
        if tl[i] * tl[i + 1] < 0 or (tl[i] == 0.0 and tl[i - 1] * tl[i + 1] < 0):
            k = i if i + 1 < n - 1 else i - 1
            lf = _fold(arc[k - 1:k + 2] if k >= 1 else arc[:3], lam[max(k - 1, 0):max(k - 1, 0) + 3])
            wf = lf if param == "frequency" else w[i]
            ff = F[i] if param == "frequency" else lf
            turning.append({"index": i, "frequency": wf / (2 * math.pi), "force": ff})
    nd = 2 * pb.n_dof
    ex = np.full((n, nd), np.nan + 0j)
    stable = np.ones(n, bool)
    assessed = np.zeros(n, bool)
    if stability_method is not None:
        stride = stability_stride
        if stride is None:
            stride = 1 if stability.resolve(pb, stability_method) == "hill" else STABILITY_STRIDE
        rho = np.full(n, np.nan)

        def assess(i: int) -> None:
            stable[i], sx = stability.stability(pb, Q[i], w[i], F[i], stability_method)
            ex[i, :sx.size] = sx
            rho[i] = stability.spectral_radius(pb, sx, w[i])
            assessed[i] = True

        _assess_by_rule(n, stride, [int(tp["index"]) for tp in turning], assess, stable, rho,
                        assessed)
    return Branch(param, w / (2 * math.pi), F, Q, stable, ex, tuple(turning),
                  np.array([p.it for p in pts]), success, message, pb,
                  assessed if stability_method is not None else None)


def _assess_by_rule(n: int, stride: int, turns: list[int], assess: Any, stable: NDArray[np.bool_],
                    rho: Array, assessed: NDArray[np.bool_]) -> None:
    """Stability at every point of a curve by the rule of the module notes.

    ``assess(i)`` fills ``stable[i]``, ``rho[i]`` and ``assessed[i]``; the points left between
    two assessed ones take their common verdict.
    """
    first = set(range(0, n, stride)) | {n - 1}
    for i in turns:
        first |= {k for k in (i - 1, i, i + 1, i + 2) if 0 <= k < n}
    for i in sorted(first):
        assess(i)
    tp = np.zeros(n + 1, int)
    tp[np.array(turns, int) + 1] = 1       # a turning point between index i and i + 1
    cum = np.cumsum(tp)
    while True:
        idx = np.flatnonzero(assessed)
        more = []
        for a, b in zip(idx[:-1], idx[1:], strict=True):
            if b - a < 2:
                continue
            close = min(abs(rho[a] - 1.0), abs(rho[b] - 1.0)) < STABILITY_MARGIN
            fast = abs(rho[a] - rho[b]) > STABILITY_MARGIN
            if stable[a] != stable[b] or cum[b] != cum[a] or close or fast:
                more.append((a + b) // 2)
        if not more:
            break
        for i in more:
            assess(i)
    idx = np.flatnonzero(assessed)
    for a, b in zip(idx[:-1], idx[1:], strict=True):
        stable[a + 1:b] = stable[a]




def frequency_response(pb: Problem, force: float, f_start: float, f_end: float,
                       **kwargs: Any) -> Branch:
    """Forced response curve over a band at a force amplitude.

    Parameters
    ----------
    pb : Problem
    force : float  [N]   amplitude of ``F sin(w t)``, != 0
    f_start, f_end : float  [Hz]   the band, ``0 < f_start < f_end``
    **kwargs : passed to :func:`trace`
    """
    if not (math.isfinite(force) and force != 0.0):
        raise InputError(f"force must be a finite, non-zero amplitude [N], got {force!r}")
    if not (math.isfinite(f_start) and math.isfinite(f_end) and 0 < f_start < f_end):
        raise InputError(f"band must be 0 < F1 < F2 [Hz], got {f_start!r}:{f_end!r}")
    return trace(pb, "frequency", 2 * math.pi * f_start, 2 * math.pi * f_end, float(force),
                 **kwargs)


def force_response(pb: Problem, frequency: float, a_start: float, a_end: float,
                   **kwargs: Any) -> Branch:
    """Response at one frequency continued in the force amplitude.

    Parameters
    ----------
    pb : Problem
    frequency : float  [Hz]   > 0
    a_start, a_end : float  [N]   ``0 < a_start < a_end``
    """
    if not (math.isfinite(frequency) and frequency > 0):
        raise InputError(f"frequency must be > 0 Hz, got {frequency!r}")
    if not (math.isfinite(a_start) and math.isfinite(a_end) and 0 < a_start < a_end):
        raise InputError(f"force range must be 0 < A1 < A2 [N], got {a_start!r}:{a_end!r}")
    return trace(pb, "force", float(a_start), float(a_end), 2 * math.pi * frequency, **kwargs)
