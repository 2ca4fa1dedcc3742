"""Simulation-error refinement: fit a joint law so that its simulated response meets the record.

The force-state fit (``joints.identify``) minimises the *equation* error of the net force
``F - M a``; derivative errors and noise in ``a`` and ``v`` bias it.  A user judges the
*simulated* response.  :func:`refine` starts from the force-state law and minimises, over
the law's parameters ``theta`` (and the test mass when it is estimated),

    J(theta) = 1/(n c) * sum_segments sum_samples [ (x_sim - x)^2 / rms(x)^2
                                                    + (v_sim - v)^2 / rms(v)^2 ]

(the ``v`` term only when ``v`` was measured; ``c`` the number of channels fitted), with each
segment simulated from its own initial state (multiple shooting, :mod:`structure.refine.
segments`).  The initial states are estimated with the law (variable projection): for a given
``theta`` each segment's ``(x0, v0)`` takes one Gauss-Newton step from the measured state on
the sensitivities of its response to them (two extra simulations of all segments at once),
kept only where it lowers that segment's error.  The outer problem is solved by
``scipy.optimize.least_squares`` (trust-region reflective, the bounded form of
Levenberg-Marquardt) in parameters scaled by their magnitudes, with a forward-difference
Jacobian whose columns are independent simulations (run in threads: the compiled core
releases the GIL), projected orthogonally to the initial-state sensitivities (Kaufman's
variable-projection Jacobian).

A lookup table gets a correction on a coarse grid over its cells (``structure.refine.params``)
with the penalty ``smooth * |L c / f_rms|^2`` (``L`` the grid's second differences).

Covariance: ``C = (J'J)^-1 s^2 tau`` with ``s^2 = RSS / (n - p)`` the residual variance and
``tau`` the residual's integrated autocorrelation time in samples (the simulation error of a
good model is coloured noise, so ``n / tau`` samples are worth independent ones).

Examples
--------
>>> import numpy as np
>>> from joints.io.record import Record
>>> from joints.laws.surface import Surface
>>> from joints.laws.terms import Linear
>>> from structure.discover.compare import rig_boom
>>> from structure.simulate.integrate import simulate
>>> from structure.simulate.loads import Sampled
>>> t = np.arange(2000) / 500.0
>>> f = 10 * np.sin(2 * np.pi * 3 * t) + 5 * np.sin(2 * np.pi * 17 * t)
>>> r = simulate(rig_boom(Surface((Linear(k=4000.0, c=3.0),)), 1.0), Sampled(t, f[:, None], (1,)),
...              float(t[-1]), dt=1 / 4000.0, output_interval=1 / 500.0, energy=False)
>>> rec = Record(t, f, r.x[:, 0], r.v[:, 0])
>>> ref = refine(Surface((Linear(k=4200.0, c=2.0),)), 1.0, rec, n_segments=4, substeps=8,
...              interp="linear")
>>> [round(float(v), 3) for v in ref.values], ref.objective_end < ref.objective_start
([4000.0, 3.0], True)
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from typing import Any, cast

import numpy as np
from numpy.typing import NDArray

from joints.errors import InputError
from joints.io.record import Record
from joints.laws.surface import Surface
from joints.laws.table import Table
from structure.refine import params as P
from structure.refine import stats
from structure.refine.segments import Segments, Simulator, choose_substeps, merge, split

Array = NDArray[np.float64]
#: default segment length in natural periods of the law's median tangent stiffness: long
#: enough to hold the dynamics (a few damping times at 2 % of critical is ~8 periods),
#: short enough that a drifting trial spoils little
SEGMENT_PERIODS = 20.0
#: relative size of the initial-state perturbations (of the channel's RMS) and of the
#: forward-difference steps (of each parameter's scale); the simulation is deterministic to
#: rounding, so a step of 1e-6 leaves ~1e-10 of rounding in each difference
STATE_STEP = 1e-3
FD_STEP = 1e-6
#: ridge of the 2 x 2 initial-state solve, relative to its diagonal (keeps a segment whose
#: response hardly depends on one of them from jumping)
STATE_RIDGE = 1e-6


@dataclass(frozen=True)
class SimError:
    """Simulation error of x (and v when measured).

    Parameters
    ----------
    rmse_x : float  [m]     nrmse_x : float  [-]
    rmse_v, nrmse_v : float or None  [m/s], [-]   when v was measured
    """

    rmse_x: float
    nrmse_x: float
    rmse_v: float | None = None
    nrmse_v: float | None = None

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready."""
        return {"rmse_x": self.rmse_x, "nrmse_x": self.nrmse_x, "rmse_v": self.rmse_v,
                "nrmse_v": self.nrmse_v}

    def describe(self, x_unit: str = "m", v_unit: str = "m/s") -> str:
        """One line: RMSE and NRMSE per channel."""
        out = f"x: RMSE {self.rmse_x:.4g} {x_unit}, NRMSE {self.nrmse_x:.3%}"
        if self.rmse_v is not None and self.nrmse_v is not None:
            out += f"; v: RMSE {self.rmse_v:.4g} {v_unit}, NRMSE {self.nrmse_v:.3%}"
        return out


@dataclass(frozen=True, eq=False)
class Refinement:
    """What :func:`refine` found.

    Parameters
    ----------
    law : Surface or Table   the refined law (a surface's terms carry their new std)
    mass : float  [kg]   test mass (refined when ``mass_estimated``)
    mass_std : float  [kg]
    mass_estimated : bool
    names, units : tuple of str   the free parameters
    start, values, std : ndarray (p,)   starting values, refined values, standard errors
    covariance : ndarray (p, p)
    objective_start, objective_end : float   the minimised ``J`` (module docstring)
    segments_before, segments_after : SimError   error over the segments (estimated starts)
    free_before, free_after : SimError   error of one simulation of the whole record from
        its measured start
    n_segments : int   substeps : int   interp : str
    correlation_time : float  [samples]   effective_samples : float
    nfev : int   success : bool   message : str
    held : tuple of str   parameters kept fixed, with why
    x0, v0 : ndarray (n_segments,)  [m], [m/s]   estimated segment starts
    """

    law: Surface | Table
    mass: float
    mass_std: float
    mass_estimated: bool
    names: tuple[str, ...]
    units: tuple[str, ...]
    start: Array
    values: Array
    std: Array
    covariance: Array
    objective_start: float
    objective_end: float
    segments_before: SimError
    segments_after: SimError
    free_before: SimError
    free_after: SimError
    n_segments: int
    substeps: int
    interp: str
    correlation_time: float
    effective_samples: float
    nfev: int
    success: bool
    message: str
    held: tuple[str, ...] = ()
    x0: Array = field(default_factory=lambda: np.zeros(0))
    v0: Array = field(default_factory=lambda: np.zeros(0))

    def to_dict(self, with_covariance: bool = True) -> dict[str, Any]:
        """JSON-ready summary (no time series)."""
        named = len(self.names) <= 40
        d: dict[str, Any] = {
            "objective_start": self.objective_start, "objective_end": self.objective_end,
            "segments": {"before": self.segments_before.to_dict(),
                         "after": self.segments_after.to_dict()},
            "free_run": {"before": self.free_before.to_dict(), "after": self.free_after.to_dict()},
            "n_segments": self.n_segments, "substeps": self.substeps, "interp": self.interp,
            "correlation_time": self.correlation_time,
            "effective_samples": self.effective_samples, "nfev": self.nfev,
            "success": self.success, "message": self.message, "held": list(self.held),
            "mass": {"value": self.mass, "std": self.mass_std, "estimated": self.mass_estimated},
        }
        if named:
            d["parameters"] = [{"name": n, "unit": u, "start": float(s), "value": float(v),
                                "std": float(e)}
                               for n, u, s, v, e in zip(self.names, self.units, self.start,
                                                        self.values, self.std, strict=True)]
            if with_covariance:
                d["covariance"] = {"names": list(self.names),
                                   "matrix": self.covariance.tolist()}
        else:
            d["table_correction"] = {"nodes": len(self.names),
                                     "max_abs": float(np.max(np.abs(self.values)))}
        return d


def _check_record(record: Record) -> tuple[Array, Array, Array, Array, bool]:
    if not isinstance(record, Record):
        raise InputError(f"refine: expected a single-joint Record, got {type(record).__name__}")
    if record.x is None:
        raise InputError(f"{record.source}: refine needs the displacement x")
    derived = record.meta.get("derived", {}) if isinstance(record.meta, dict) else {}
    v_measured = record.v is not None and "v" not in derived
    v = record.v
    if v is None:
        from joints.measure.channels import complete

        v = complete(record.replace(a=None)).v
    assert v is not None
    for name, arr in (("force", record.force), ("x", record.x), ("v", v)):
        if not np.all(np.isfinite(arr)):
            raise InputError(f"{record.source}: channel {name!r} has non-finite samples")
    if not np.any(record.x):
        raise InputError(f"{record.source}: the displacement x is zero throughout")
    return record.t, record.force, record.x, v, v_measured


def default_segments(law: Surface | Table, mass: float, t: Array, x: Array, v: Array) -> int:
    """Segments of about :data:`SEGMENT_PERIODS` natural periods of the median tangent."""
    sel = slice(None, None, max(1, x.size // 4000))
    k = float(np.median(np.abs(law.dfdx(x[sel], v[sel]))))
    duration = float(t[-1] - t[0])
    if not k > 0:
        return 1
    period = 2.0 * math.pi * math.sqrt(mass / k)
    n = int(duration // (SEGMENT_PERIODS * period))
    return int(np.clip(n, 1, max(1, t.size // 200)))


class _Problem:
    """Residuals and Jacobian of the refinement at a parameter vector (module docstring)."""

    def __init__(self, seg: Segments, par: P.Parameters, estimate_states: bool,
                 workers: int) -> None:
        self.seg, self.par, self.estimate_states, self.workers = seg, par, estimate_states, workers
        self.idx = seg.index
        self.xs = float(np.sqrt(np.mean(seg.x[self.idx] ** 2)))
        self.vs = float(np.sqrt(np.mean(seg.v[self.idx] ** 2))) or 1.0
        self.nch = 2 if seg.v_measured else 1
        self.w = 1.0 / math.sqrt(self.idx.size * self.nch)
        self.cache: dict[bytes, tuple[Array, Array, Array, list[Array]]] = {}

    # -- residuals --------------------------------------------------------------------------
    def _sim(self, theta: Array) -> Simulator | None:
        try:
            law, m = self.par.build(theta)
            return Simulator(self.seg, law, m)
        except InputError:
            return None

    def _seg_res(self, xs: list[Array], vs: list[Array]) -> list[Array]:
        out = []
        for (a, b), x, v in zip(zip(self.seg.starts, self.seg.stops, strict=True), xs, vs,
                                strict=True):
            rx = (x - self.seg.x[a:b]) / self.xs
            if self.seg.v_measured:
                out.append(np.concatenate([rx, (v - self.seg.v[a:b]) / self.vs]))
            else:
                out.append(rx)
        return out

    def states(self, sim: Simulator) -> tuple[Array, Array, list[Array], list[Array]]:
        """Estimated starts, the residual per segment, and the start sensitivities."""
        seg = self.seg
        x0, v0 = seg.x0(), seg.v0()
        r0 = self._seg_res(*sim.run(x0, v0)[:2])
        if not self.estimate_states:
            return x0, v0, r0, []
        dx = STATE_STEP * self.xs
        dv = STATE_STEP * self.vs
        rx = self._seg_res(*sim.run(x0 + dx, v0)[:2])
        rv = self._seg_res(*sim.run(x0, v0 + dv)[:2])
        S = [np.column_stack([(a - r) / dx, (b - r) / dv]) for a, b, r in zip(rx, rv, r0,
                                                                              strict=True)]
        step = np.zeros((seg.n_segments, 2))
        for s, (Ss, r) in enumerate(zip(S, r0, strict=True)):
            G = Ss.T @ Ss
            G = G + STATE_RIDGE * np.diag(np.diag(G)) + 1e-300 * np.eye(2)
            step[s] = -np.linalg.solve(G, Ss.T @ r)
        x1, v1 = x0 + step[:, 0], v0 + step[:, 1]
        r1 = self._seg_res(*sim.run(x1, v1)[:2])
        better = np.array([np.sum(a * a) < np.sum(b * b) for a, b in zip(r1, r0, strict=True)])
        xe, ve = np.where(better, x1, x0), np.where(better, v1, v0)
        res = [a if k else b for a, b, k in zip(r1, r0, better, strict=True)]
        return xe, ve, res, S

    def residual(self, theta: Array) -> Array:
        """Weighted residual vector (data rows, then the table's penalty rows)."""
        key = np.asarray(theta, float).tobytes()
        if key not in self.cache:
            sim = self._sim(theta)
            if sim is None:
                big = np.full(self.idx.size * self.nch, 1e3)
                return np.concatenate([big * self.w, self.par.penalty(theta)])
            x0, v0, res, S = self.states(sim)
            self.cache = {key: (x0, v0, np.concatenate(res), S)}
        r = self.cache[key][2]
        return np.concatenate([r * self.w, self.par.penalty(theta)])

    # -- Jacobian ---------------------------------------------------------------------------
    def _column(self, theta: Array, j: int, x0: Array, v0: Array, r: Array) -> Array:
        h = FD_STEP * self.par.scale[j]
        th = np.array(theta, float)
        th[j] += h
        sim = self._sim(th)
        if sim is None:
            return np.zeros_like(r)
        rj = np.concatenate(self._seg_res(*sim.run(x0, v0)[:2]))
        return (rj - r) / h

    def jacobian(self, theta: Array) -> Array:
        """Forward-difference Jacobian of :meth:`residual`, projected off the start sensitivities."""
        theta = np.asarray(theta, float)
        self.residual(theta)
        x0, v0, r, S = self.cache[theta.tobytes()]
        p = self.par.size
        if self.workers > 1 and p > 1:
            with ThreadPoolExecutor(self.workers) as pool:
                cols = list(pool.map(lambda j: self._column(theta, j, x0, v0, r), range(p)))
        else:
            cols = [self._column(theta, j, x0, v0, r) for j in range(p)]
        J = np.column_stack(cols)
        if S:
            at = 0
            for Ss in S:
                n = Ss.shape[0]
                blk = J[at:at + n]
                coef, *_ = np.linalg.lstsq(Ss, blk, rcond=None)
                J[at:at + n] = blk - Ss @ coef
                at += n
        J *= self.w
        if self.par._laplacian is not None:
            pen = np.zeros((self.par._laplacian.shape[0], p))
            nc = self.par._laplacian.shape[1]
            pen[:, :nc] = np.sqrt(self.par.smooth) * self.par._laplacian / self.par.scale[:nc]
            J = np.vstack([J, pen])
        return J

    def errors(self, theta: Array) -> SimError:
        """RMSE / NRMSE of x (and v) over the segments at ``theta`` (estimated starts)."""
        self.residual(theta)
        r = self.cache[np.asarray(theta, float).tobytes()][2]
        return _errors_from(r, self.seg, self.xs, self.vs)


def _errors_from(r: Array, seg: Segments, xs: float, vs: float) -> SimError:
    n = seg.index.size
    if seg.v_measured:
        parts = np.split(r, np.cumsum([2 * (b - a) for a, b in zip(seg.starts, seg.stops,
                                                                   strict=True)])[:-1])
        rx = np.concatenate([p[:p.size // 2] for p in parts])
        rv = np.concatenate([p[p.size // 2:] for p in parts])
    else:
        rx, rv = r, None
    ex = float(np.sqrt(np.mean(rx * rx))) * xs
    mx = float(np.sqrt(np.mean(seg.x[seg.index] ** 2)))
    if rv is None:
        return SimError(ex, ex / mx)
    ev = float(np.sqrt(np.mean(rv * rv))) * vs
    mv = float(np.sqrt(np.mean(seg.v[seg.index] ** 2)))
    assert rx.size == n
    return SimError(ex, ex / mx, ev, ev / mv)


def free_run_error(law: Surface | Table, mass: float, seg: Segments) -> SimError:
    """Error of one simulation of the whole record from its measured start."""
    whole = Segments(seg.t, seg.force, seg.x, seg.v, seg.v_measured, np.array([0]),
                     np.array([seg.t.size]), seg.substeps, seg.f_fine, seg.interp)
    xs, vs, _ = Simulator(whole, law, mass).run(whole.x0(), whole.v0())
    x, v = xs[0], vs[0]
    ex = stats.rmse(x, seg.x)
    out = SimError(ex, ex / float(np.sqrt(np.mean(seg.x ** 2))))
    if seg.v_measured:
        ev = stats.rmse(v, seg.v)
        out = SimError(out.rmse_x, out.nrmse_x, ev, ev / float(np.sqrt(np.mean(seg.v ** 2))))
    return out


def _free(law: Surface | Table, mass: float, parts: list[Segments]) -> SimError:
    """Free-run error of every record, pooled (per-record mean squares averaged)."""
    errs = [free_run_error(law, mass, p) for p in parts]
    if len(errs) == 1:
        return errs[0]

    def pool(vals: list[float | None]) -> float | None:
        # a channel is in every record or in none (vals[0] tells)
        return None if vals[0] is None else float(np.sqrt(np.mean(np.square(cast(list[float], vals)))))

    return SimError(pool([e.rmse_x for e in errs]), pool([e.nrmse_x for e in errs]),  # type: ignore[arg-type]
                    pool([e.rmse_v for e in errs]), pool([e.nrmse_v for e in errs]))


def _with_std(law: Surface | Table, par: P.Parameters, std: Array) -> Surface | Table:
    if not isinstance(law, Surface):
        return law
    by_slot = {slot: float(s) for slot, s in zip(par._slots, std, strict=False)}
    terms = []
    for i, t in enumerate(law.terms):
        new = {p: by_slot[(i, p)] for p in t.PARAMS if (i, p) in by_slot}
        terms.append(t.replace(std={**t.std, **new}) if new else t)
    return Surface(tuple(terms), law.valid)


def refine(law: Surface | Table, mass: float, record: Record | Sequence[Record], *,
           estimate_mass: bool = False,
           n_segments: int | None = None, segment_length: float | None = None,
           estimate_states: bool = True, substeps: int | None = None,
           interp: str = "bandlimited", hold: tuple[str, ...] | list[str] = (),
           table_grid: tuple[int, int] = P.TABLE_GRID, smooth: float = P.TABLE_SMOOTH,
           max_nfev: int = 50, workers: int | None = None) -> Refinement:
    """Refine a joint law (and mass) on the simulation error of a record.

    Parameters
    ----------
    law : Surface or Table   the starting law (the force-state fit)
    mass : float  [kg]   the test mass (the starting value when ``estimate_mass``)
    record : Record, or a sequence of them   ``t``, ``force``, ``x`` and, when measured,
        ``v`` (fitted too); a ``v`` that ``meta["derived"]`` names as derived, or none, serves
        only for the starts.  Several records (one sample rate) are fitted together, each
        cut into its own segments (``n_segments`` / ``segment_length`` apply to each)
    estimate_mass : bool   refine the mass with the law
    n_segments : int, optional   segments (default: about 20 natural periods each)
    segment_length : float, optional  [s]   instead of ``n_segments``
    estimate_states : bool   estimate each segment's start (else the measured one)
    substeps : int, optional   RK4 steps per sample (default: 0.15 rad per step)
    interp : str   the force between samples: "bandlimited", "periodic" or "linear"
    hold : parameter names to keep fixed (``"linear.c"``, ``"test_mass"``)
    table_grid, smooth : a table's correction grid and penalty weight
    max_nfev : int   most evaluations of the residual by the optimiser
    workers : int, optional   threads for the Jacobian's columns (default: up to 2)

    Returns
    -------
    Refinement
        Its ``objective_end`` is never above ``objective_start``.
    """
    from scipy.optimize import least_squares

    records = [record] if isinstance(record, Record) else list(record)
    if not records:
        raise InputError("refine: no record given")
    checked = [_check_record(r) for r in records]
    par = P.parameters(law, mass, estimate_mass, hold=hold, table_grid=table_grid, smooth=smooth)
    if substeps is None:
        substeps = max(choose_substeps(law, par.mass, c[2], c[3], float(c[0][1] - c[0][0]))
                       for c in checked)
    if isinstance(substeps, bool) or not isinstance(substeps, (int, np.integer)) or substeps < 1:
        raise InputError(f"substeps must be an integer >= 1, got {substeps!r}")
    parts = []
    for t, force, x, v, v_measured in checked:
        ns = n_segments
        if n_segments is None and segment_length is None:
            ns = default_segments(law, par.mass, t, x, v)
        parts.append(split(t, force, x, v, v_measured, n_segments=ns,
                           segment_length=segment_length, substeps=int(substeps), interp=interp))
    seg = merge(parts)
    if workers is None:
        import os

        workers = max(1, min(2, os.cpu_count() or 1))
    prob = _Problem(seg, par, estimate_states, int(workers))
    theta0 = par.values.copy()
    r0 = prob.residual(theta0)
    cost0 = 0.5 * float(r0 @ r0)
    seg_before = prob.errors(theta0)
    res = least_squares(prob.residual, theta0, jac=prob.jacobian, bounds=(par.lower, par.upper),
                        x_scale=par.scale, method="trf", max_nfev=max_nfev, xtol=1e-10,
                        ftol=1e-12, gtol=1e-10)
    theta = np.asarray(res.x, float)
    r1 = prob.residual(theta)
    cost1 = 0.5 * float(r1 @ r1)
    message = str(res.message)
    if not cost1 <= cost0:   # the trust region accepts only steps that lower the cost
        theta, r1, cost1 = theta0, r0, cost0
        message = "no step lowered the simulation error; the starting law is kept"
    assert cost1 <= cost0
    seg_after = prob.errors(theta)
    x0e, v0e = prob.cache[theta.tobytes()][:2]
    J = prob.jacobian(theta)
    nd = prob.idx.size * prob.nch
    e = r1[:nd]
    rss = float(e @ e)
    tau = stats.correlation_time(e)
    p = par.size
    s2 = rss / max(nd - p, 1)
    Js = J * par.scale                    # scaled coordinates: a well-balanced J'J
    cov = np.linalg.pinv(Js.T @ Js) * np.outer(par.scale, par.scale) * s2 * tau
    std = np.sqrt(np.clip(np.diag(cov), 0.0, None))
    law1, m1 = par.build(theta)
    law1 = _with_std(law1, par, std)
    m_std = float(std[par.names.index(P.MASS)]) if par.estimates_mass else 0.0
    law0, m0 = par.build(theta0)
    return Refinement(
        law1, m1, m_std, par.estimates_mass, par.names, par.units, theta0, theta, std, cov,
        cost0, cost1, seg_before, seg_after, _free(law0, m0, parts), _free(law1, m1, parts),
        seg.n_segments, seg.substeps, seg.interp, tau,
        nd / tau, int(res.nfev), bool(res.success), message, par.held, x0e, v0e)
