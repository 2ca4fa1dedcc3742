"""Time response of the nonlinear boom: fixed-step classical RK4, compiled (C core) or reference.

Scheme
------
Classical fourth-order Runge-Kutta with a fixed step ``h`` on the first-order form
``y = [x, v]``, ``y' = F(t, y)`` of the chain (``structure.boom``)::

    m_i a_i = f_ext_i(t) + m_i g_eff - f_i(d_i, w_i) + f_{i+1}(d_{i+1}, w_{i+1})

    k1 = F(t, y),  k2 = F(t + h/2, y + h/2 k1),  k3 = F(t + h/2, y + h/2 k2),
    k4 = F(t + h, y + h k3),         y(t + h) = y + h/6 (k1 + 2 k2 + 2 k3 + k4)

with the external force interpolated linearly across each step (from its values at the
step's ends).  Why a fixed step:

* the same arithmetic gives the same numbers in C (``structure/native/boom_core.c``), in the
  numpy reference here and inside the exported FMU, which co-simulation tools step on a
  fixed grid anyway: the three agree to round-off (tested to 1e-8 on smooth laws);
* a step costs four evaluations of the link forces, O(N) for a chain of N links, with no
  Jacobian, no linear solve and no step-size logic: cheap enough for long records and sweeps;
* non-smooth laws (Coulomb steps, deadband contacts, table cells) are integrated as they are,
  without event location: across a switch the local error drops to O(h^2) and the global
  order to about 1.  Its accuracy is *demonstrated* instead of assumed: a convergence study
  (``tests/test_simulate.py``) measures the observed order and bounds the error, and
  ``rtol=`` here halves the step until a Richardson estimate of the error meets the request.
  Sticking under Coulomb friction appears as chatter of the relative velocity about zero,
  of size O(h fc / m), that vanishes with the step (and books a spurious dissipation of
  ~0.31 h fc^2 / m per second, the energy balance's non-smooth bound, ``structure.simulate.energy``).
  Measured (``tests/test_simulate.py``): order 4.0 on linear laws; 2.2 with bilinear tables
  and quadratic damping (laws with kinks in their slopes), and 2 under a load that is not
  linear within a step; 0.98 with Coulomb steps and deadband contacts (least-squares slope
  over h = 5e-4 .. 1.6e-5 s on the test boom; error 1.0e-3 of the response range at
  h = 1.25e-4 s).

The energy terms (``structure.simulate.energy``) are integrated by the same RK4 stages as augmented
states, so that the balance closes to the integration error.

Two paths, one scheme: ``method="compiled"`` runs the whole simulation in one call of the C
driver ``fs_run`` (``structure.simulate.compiled``); ``method="reference"`` is plain numpy, vectorised
over the links that share a law, evaluating each law through its own ``law.force`` -- an
independent check of the C and the fallback when no C compiler is present.

Examples
--------
>>> from joints.laws.surface import Surface
>>> from joints.laws.terms import Linear
>>> from structure.boom import Boom, Link
>>> boom = Boom((1.0,), (Link(Surface((Linear(k=400.0),)), kind="linear"),))
>>> r = simulate(boom, None, 0.5, x0=[0.01], dt=1e-3, output_interval=0.05, method="reference")
>>> r.success, r.x.shape, round(float(r.x[-1, 0]), 6)      # 0.01 cos(20 t) at t = 0.5
(True, (11, 1), -0.008391)
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, cast

import numpy as np
from numpy.typing import ArrayLike, NDArray

from joints.errors import ForcestateError, InputError, OutOfRangeError
from joints.laws.surface import Surface
from joints.laws.table import Table
from structure.boom import Boom
from structure.simulate import compiled
from structure.simulate import energy as energy_mod
from structure.simulate import feedback as feedback_mod
from structure.simulate.loads import Feedback, Load

Array = NDArray[np.float64]
METHODS = ("compiled", "reference")
#: ``Response.status`` by the core's ``enum fs_status``, and the step-halving outcome
STATUSES = ("ok", "out_of_range", "nonfinite", "bad_model", "no_memory", "rtol_not_met")
STATES = ("orbit", "earth")
#: steps per shortest period bound and damping bound of the default step (see suggest_dt)
OMEGA_H = 0.15
DAMPING_H = 0.5
LOAD_STEPS = 10


@dataclass(frozen=True, eq=False)
class Response:
    """Time response of a boom, time first.

    Parameters
    ----------
    t : ndarray (n,)  [s]   output times, multiples of the output interval from 0
    x : ndarray (n, N)  [m]   node displacements
    v : ndarray (n, N)  [m/s]   node velocities
    link_force : ndarray (n, N)  [N]   link forces ``f_j`` (``structure.boom``)
    energy : Energy or None   energy terms (``structure.simulate.energy``)
    base_x, base_v : ndarray (n,) or None  [m], [m/s]   a free base's motion
    success : bool   False when the integration stopped early (see ``message``)
    message : str   "ok", or what went wrong and where; notes on fallbacks
    method : str   the path that ran: "compiled" or "reference"
    dt : float  [s]   the step used
    state : str   "orbit" or "earth"
    n_steps : int   completed steps
    error_estimate : float or None   Richardson estimate of the relative error (``rtol=``)
    status : str   what ended the run, one of :data:`STATUSES`: "ok"; "out_of_range" (a
        table's range left under extrapolation "error"); "nonfinite" (diverged); "bad_model";
        "no_memory"; "rtol_not_met" (``rtol=`` not reached by the halvings)
    notes : tuple of str   remarks on the run (fallbacks, the step, a 1 g fixture), also
        appended to ``message``
    z : ndarray (n, n_z) or None   internal states of the laws with memory (``joints.laws.memory``)
        in the core's order (``PackedBoom.internal_names``); None when the boom has none
    """

    t: Array
    x: Array
    v: Array
    link_force: Array
    energy: energy_mod.Energy | None
    base_x: Array | None
    base_v: Array | None
    success: bool
    message: str
    method: str
    dt: float
    state: str
    n_steps: int
    error_estimate: float | None = None
    status: str = "ok"
    notes: tuple[str, ...] = ()
    z: Array | None = None

    @property
    def n_nodes(self) -> int:
        """Number of nodes N."""
        return int(self.x.shape[1])

    def base(self) -> tuple[Array, Array]:
        """The free base's displacement [m] and velocity [m/s]; :class:`InputError` when fixed."""
        if self.base_x is None or self.base_v is None:
            raise InputError("the response has no base motion (the base is fixed)")
        return self.base_x, self.base_v

    def summary(self) -> dict[str, Any]:
        """JSON-ready summary: run facts, extremes, energy balance."""
        out: dict[str, Any] = {
            "success": self.success, "status": self.status, "message": self.message,
            "method": self.method,
            "state": self.state, "dt": self.dt, "n_steps": self.n_steps,
            "n_outputs": int(self.t.size), "t_end": float(self.t[-1]) if self.t.size else 0.0,
        }
        if self.t.size:
            out["max_abs_x"] = np.max(np.abs(self.x), axis=0).tolist()
            out["max_abs_link_force"] = np.max(np.abs(self.link_force), axis=0).tolist()
        if self.energy is not None and self.t.size:
            out["energy"] = self.energy.summary()
        if self.error_estimate is not None:
            out["error_estimate"] = self.error_estimate
        return out


# -- step choice ------------------------------------------------------------------------------
def _link_bounds(law: Surface | Table, d0: float, w0: float) -> tuple[float, float]:
    """Upper bounds of a link's tangent stiffness [N/m] and damping [N s/m]."""
    if isinstance(law, Table):
        f = law.force_grid
        kx = np.max(np.abs(np.diff(f, axis=0)) / np.diff(law.x)[:, None])
        cv = np.max(np.abs(np.diff(f, axis=1)) / np.diff(law.v)[None, :])
        return float(kx), float(cv)
    d_ref, w_ref = abs(d0), abs(w0)
    if law.valid is not None:
        d_ref = max(d_ref, *map(abs, law.valid[0]))
        w_ref = max(w_ref, *map(abs, law.valid[1]))
    k = c = 0.0
    for t in law.terms:
        kt, ct = t.step_bounds(d0, w0, d_ref, w_ref)
        k += kt
        c += ct
    return k, c


def _rate_bound(boom: Boom) -> float:
    """Fastest rate [1/s] of the internal states of the boom's memory laws (0: none)."""
    out = 0.0
    for lk in boom.links:
        if isinstance(lk.law, Surface):
            rng = lk.law.valid or ((0.0, 0.0), (0.0, 0.0))
            d_ref = max(map(abs, rng[0]))
            w_ref = max(map(abs, rng[1]))
            for t in lk.law.terms:
                if t.N_STATES:
                    out = max(out, t.rate_bound(d_ref, w_ref))
    return out


def suggest_dt(boom: Boom, x0: ArrayLike | None = None, v0: ArrayLike | None = None,
               load: Load | None = None) -> float:
    """A step for the boom: ``h = min(0.15 / omega_max, 0.5 / lambda_c, resolution / 10)``.

    ``omega_max^2 <= max_i 2 (k_i + k_{i+1}) / m_i`` and ``lambda_c <= max_i 2 (c_i + c_{i+1})
    / m_i`` bound the chain's highest frequency and damping rate (Gershgorin) with the links'
    tangent stiffness ``k`` and damping ``c`` bounded over the initial state and, where a
    surface states one, its valid range (cubic and quadratic terms grow with the amplitude:
    a response far beyond both may need a smaller step; it then fails with a message).
    ``0.15`` rad per step keeps RK4's phase error near ``(omega h)^4 / 120 ~ 4e-6`` per
    radian; the load is resolved with 10 steps per quarter period (or pulse quarter); the
    internal states of laws with memory keep ``h <= 0.5 / rate`` (``Term.rate_bound``, e.g.
    ``1 / tau`` of a Maxwell element).

    Parameters
    ----------
    boom : Boom
    x0, v0 : array (N,) or (N + 1,), optional  [m], [m/s]   initial state (see simulate)
    load : Load, optional

    Returns
    -------
    float  [s]

    Raises
    ------
    InputError
        When nothing bounds the step (no stiffness, damping or load feature): give ``dt``.
    """
    nd = boom.n_nodes + (boom.base == "free")
    xs = _initial(boom, x0, nd, "x0") if x0 is not None else np.zeros(nd)
    vs = _initial(boom, v0, nd, "v0") if v0 is not None else np.zeros(nd)
    if boom.base == "fixed":
        xs, vs = np.concatenate([[0.0], xs]), np.concatenate([[0.0], vs])
    d, w = np.diff(xs), np.diff(vs)
    kc = np.array([_link_bounds(lk.law, d[j], w[j]) for j, lk in enumerate(boom.links)])
    k, c = np.append(kc[:, 0], 0.0), np.append(kc[:, 1], 0.0)
    m = np.array(boom.masses)
    om2 = np.max(2 * (k[:-1] + k[1:]) / m)
    lam = np.max(2 * (c[:-1] + c[1:]) / m)
    if boom.base == "free":
        om2 = max(om2, 2 * k[0] / boom.base_mass)
        lam = max(lam, 2 * c[0] / boom.base_mass)
    bounds = []
    if om2 > 0:
        bounds.append(OMEGA_H / math.sqrt(om2))
    if lam > 0:
        bounds.append(DAMPING_H / lam)
    if load is not None and math.isfinite(load.resolution):
        bounds.append(load.resolution / LOAD_STEPS)
    rate = _rate_bound(boom)
    if rate > 0:
        # an internal state relaxing at this rate: RK4 is stable to h rate < 2.78, accurate
        # like the damping bound at h rate <= 0.5
        bounds.append(DAMPING_H / rate)
    if not bounds:
        raise InputError("dt: the boom has no stiffness or damping and the load no time scale "
                         "to choose a step from; give dt")
    return float(min(bounds))


# -- set-up -----------------------------------------------------------------------------------
def _initial(boom: Boom, a: ArrayLike, nd: int, name: str) -> Array:
    """Node values (N,) or, with a free base, (N + 1,) base first -> (n_dof,)."""
    arr = np.asarray(a, float).reshape(-1)
    n = boom.n_nodes
    if arr.size == n and nd == n + 1:
        arr = np.concatenate([[0.0], arr])
    if arr.size != nd:
        want = f"{n}" if nd == n else f"{n} (nodes) or {n + 1} (base first)"
        raise InputError(f"{name}: expected {want} values, got {arr.size}")
    if not np.all(np.isfinite(arr)):
        raise InputError(f"{name}: values must be finite, got {arr.tolist()}")
    return arr


@dataclass(frozen=True, eq=False)
class _Plan:
    boom: Boom            # the boom as simulated (gravity on or off)
    h: float
    n_steps: int
    out_every: int
    driven: NDArray[np.intc]   # 0-based nodes, -1 a free base
    f_drv: Array          # (n_steps + 1, n_driven)
    state0: Array
    notes: tuple[str, ...]


def _plan(boom: Boom, load: Load | None, t_end: float, state: str, x0: ArrayLike | None,
          v0: ArrayLike | None, dt: float | None, output_interval: float | None,
          z0: ArrayLike | None = None) -> _Plan:
    if not isinstance(boom, Boom):
        raise InputError(f"boom must be a structure.boom.Boom, got {type(boom).__name__}")
    if state not in STATES:
        raise InputError(f"state must be 'orbit' or 'earth', got {state!r}")
    if not (isinstance(t_end, (int, float)) and math.isfinite(t_end) and t_end > 0):
        raise InputError(f"t_end must be a finite time > 0 s, got {t_end!r}")
    for name, val in (("dt", dt), ("output_interval", output_interval)):
        if val is not None and not (isinstance(val, (int, float)) and math.isfinite(val)
                                    and val > 0):
            raise InputError(f"{name} must be a finite time > 0 s, got {val!r}")
    if load is not None and not isinstance(load, Load):
        raise InputError(f"load must be a structure.simulate.loads load, got {type(load).__name__}")
    nd = boom.n_nodes + (boom.base == "free")
    notes: list[str] = []
    support = 0.0
    if state == "orbit":
        sim = boom.in_orbit()
        xs = _initial(boom, x0, nd, "x0") if x0 is not None else np.zeros(nd)
    else:
        if boom.g_eff == 0.0:
            raise InputError(f"{boom.source}: state 'earth' needs gravity (g != 0 and offload < 1)")
        sim = boom
        if x0 is not None:
            xs = _initial(boom, x0, nd, "x0")
        else:
            from structure.statics import equilibrium

            eq = equilibrium(boom)
            xs = _initial(boom, eq.x, nd, "x0")
        if boom.base == "free":
            # the 1 g fixture holds the whole weight on the base (structure.statics); it is
            # soft, so the base stays free in the dynamics, with that support force acting
            total = boom.free_base_mass + sum(boom.masses)
            support = -total * boom.g_eff
            notes.append(f"free base held in 1 g by a soft fixture ({support:g} N on the base)")
    vs = _initial(boom, v0, nd, "v0") if v0 is not None else np.zeros(nd)

    if load is not None:
        for n in load.nodes:
            if n == 0 and boom.base != "free":
                raise InputError("load: node 0 (the base) can carry a force only with a free base")
            if not 0 <= n <= boom.n_nodes:
                raise InputError(f"load: node {n} does not exist (the boom has nodes "
                                 f"1..{boom.n_nodes})")
    h_max = dt if dt is not None else suggest_dt(sim, xs, vs, load)
    if output_interval is None:
        # steps land exactly on t_end: h = t_end / ceil(t_end / h_max), an output every step
        n_f = math.ceil(t_end / h_max - 1e-9)
        _check_size(sim, load, n_f, n_f, t_end, h_max)
        n_out = max(1, int(n_f))
        oi = t_end / n_out
        k = 1
    else:
        oi = output_interval
        n_f = math.floor(t_end / oi + 1e-9)
        # steps land on every output time: h = interval / ceil(interval / h_max)
        k_f = max(1, math.ceil(oi / h_max - 1e-9))
        _check_size(sim, load, n_f * k_f, n_f, t_end, oi / k_f)
        n_out = int(n_f)
        k = int(k_f)
        if n_out < 1:
            raise InputError(f"t_end={t_end!r} s is shorter than the output interval {oi!r} s")
        if abs(n_out * oi - t_end) > 1e-9 * t_end:
            notes.append(f"stops at t = {n_out * oi:g} s, the last output time <= t_end")
    h = oi / k
    n_steps = n_out * k
    t_grid = np.arange(n_steps + 1) * h
    if load is not None and load.t_span is not None:
        lo, hi = load.t_span
        # a fraction of a sample beyond the last one (a t_end written with fewer digits than
        # the samples' times) holds the last sample; more is refused
        slack = 0.5 * (load.resolution if math.isfinite(load.resolution) else 0.0)
        if lo > 1e-12 * max(1.0, t_end) or hi < t_grid[-1] * (1 - 1e-12) - slack:
            raise InputError(f"load: samples cover t in [{lo:.10g}, {hi:.10g}] s; the simulation "
                             f"needs [0, {t_grid[-1]:.10g}] s")
    if load is not None and math.isfinite(load.resolution) and h > load.resolution:
        notes.append(f"step {h:g} s is coarser than the load's features ({load.resolution:g} s): "
                     "the load is sampled at the step boundaries")
    if isinstance(load, Feedback):
        # evaluated at every stage from the state (structure.simulate.feedback)
        f_drv = np.zeros((t_grid.size, 0))
        driven = []
    elif load is not None and load.nodes:
        f_drv = np.asarray(load.forces(t_grid), float)
        if f_drv.shape != (t_grid.size, len(load.nodes)):
            raise InputError(f"load: forces() must return shape {(t_grid.size, len(load.nodes))}, "
                             f"got {f_drv.shape}")
        if not np.all(np.isfinite(f_drv)):
            r, c = np.argwhere(~np.isfinite(f_drv))[0]
            raise InputError(f"load: force on node {load.nodes[c]} is not finite at "
                             f"t={t_grid[r]:g} s")
        driven = [n - 1 for n in load.nodes]
    else:
        f_drv = np.zeros((t_grid.size, 0))
        driven = []
    if support != 0.0:
        if -1 in driven:
            f_drv[:, driven.index(-1)] += support
        else:
            driven.append(-1)
            f_drv = np.column_stack([f_drv, np.full(t_grid.size, support)])
    if z0 is None:
        z0 = _internal_start(sim, xs, state)
    else:
        n_z = len(_internal_start(sim, xs, state))
        z0 = np.asarray(z0, float).ravel()
        if z0.size != n_z or not np.all(np.isfinite(z0)):
            raise InputError(f"z0 must hold the boom's {n_z} internal states (finite), got "
                             f"{z0.size} values")
    return _Plan(sim, float(h), int(n_steps), int(k), np.array(driven, dtype=np.intc),
                 np.ascontiguousarray(f_drv), np.concatenate([xs, vs, z0]), tuple(notes))


def internal_layout(boom: Boom) -> list[tuple[int, int, int]]:
    """``(link, term index, offset)`` of every memory term, offsets into the internal states.

    The order is the core's (``structure.simulate.pack``): links in order, terms in order.
    """
    out, off = [], 0
    for j, lk in enumerate(boom.links):
        if isinstance(lk.law, Surface):
            for i, t in enumerate(lk.law.terms):
                if t.N_STATES:
                    out.append((j, i, off))
                    off += t.N_STATES
    return out


def _internal_start(boom: Boom, xs: Array, state: str) -> Array:
    """Internal states at the start: at rest, or after the initial displacement was applied
    slowly from rest (the 1 g load ramped on: ``Term.static_state``)."""
    lay = internal_layout(boom)
    if not lay:
        return np.zeros(0)
    x = xs if boom.base == "free" else np.concatenate([[0.0], xs])
    d = np.diff(x)
    parts = []
    for j, i, _ in lay:
        t = cast(Surface, boom.links[j].law).terms[i]  # memory terms are on surfaces only
        parts.append(t.static_state(float(d[j])) if d[j] != 0.0 else t.initial_state())
    return np.concatenate(parts)


def _check_size(boom: Boom, load: Load | None, n_steps: float, n_out: float, t_end: float,
                h: float) -> None:
    """Refuse a run whose arrays would not fit in memory, before they are made."""
    from joints.limits import check_memory

    nd = boom.n_nodes + (boom.base == "free")
    n_drv = (len(load.nodes) if load is not None else 0) + 1
    # per step: its time and the driven forces (a few temporaries while they are made);
    # per output: the state, link forces, energy accumulators, and their CSV's row buffers
    per_step = 8.0 * (3 + 3 * n_drv)
    per_out = 8.0 * 3 * (2 * nd + boom.n_nodes + 2 + 3 * boom.n_nodes)
    check_memory(per_step * n_steps + per_out * n_out,
                 f"t_end={t_end:g} s at dt={h:.3g} s ({n_steps:.3g} steps, {n_out:.3g} outputs)",
                 "shorten t_end, raise dt or the output interval")


# -- the numpy reference path -------------------------------------------------------------------
_LawFailure = feedback_mod.LawFailure


class _Reference:
    """The chain's right-hand side in numpy, the links grouped by shared law."""

    def __init__(self, boom: Boom) -> None:
        self.n = boom.n_nodes
        self.bf = int(boom.base == "free")
        self.nd = self.n + self.bf
        self.m = np.array(boom.masses)
        self.m0 = boom.free_base_mass if self.bf else 0.0
        self.g = boom.g_eff
        groups: dict[Any, list[int]] = {}
        laws: dict[Any, Surface | Table] = {}
        for j, lk in enumerate(boom.links):
            key = lk.law if isinstance(lk.law, Surface) else id(lk.law)
            groups.setdefault(key, []).append(j)
            laws[key] = lk.law
        self.groups = []
        self.nz = 0
        offsets = {(j, i): off for j, i, off in internal_layout(boom)}
        for j, i, _ in internal_layout(boom):
            self.nz += cast(Surface, boom.links[j].law).terms[i].N_STATES  # surfaces only
        for key, idx in groups.items():
            law = laws[key]
            mem = None
            if isinstance(law, Surface) and any(t.N_STATES for t in law.terms):
                # per memory term: the state indices (len(idx), N_STATES) of its links
                mem = [(i, 2 * self.nd + np.array([offsets[(j, i)] for j in idx])[:, None]
                        + np.arange(t.N_STATES)[None, :])
                       for i, t in enumerate(law.terms) if t.N_STATES]
            self.groups.append((law, np.array(idx), energy_mod.split(law), mem))

    def _d_w(self, y: Array) -> tuple[Array, Array]:
        x, v = y[:self.nd], y[self.nd:2 * self.nd]
        if not self.bf:
            x, v = np.concatenate([[0.0], x]), np.concatenate([[0.0], v])
        return np.diff(x), np.diff(v)

    def forces(self, y: Array, split: bool, zrate: Array | None = None,
               mpow: Array | None = None) -> tuple[Array, Array | None]:
        """Link forces and (split) their dissipative and table parts; with ``zrate`` the
        internal states' rates, with ``mpow`` (2 N) the dissipated and the stored powers of
        the memory laws [W]."""
        d, w = self._d_w(y)
        f = np.zeros(self.n)
        parts = np.zeros(2 * self.n) if split else None  # dissipative, table
        for law, idx, halves, mem in self.groups:
            dj, wj = d[idx], w[idx]
            if mem is not None:
                fj = self._memory_force(cast(Surface, law), mem, y, dj, wj, zrate, mpow, idx)
                f[idx] = fj
                if parts is not None and halves is not None:
                    parts[idx] = halves[1].force(dj, wj)
                continue
            bad = ~(np.isfinite(dj) & np.isfinite(wj))
            if bad.any() and isinstance(law, Table):
                raise _LawFailure(compiled.FS_NONFINITE, int(idx[np.flatnonzero(bad)[0]]))
            try:
                fj = law.force(dj, wj)
            except OutOfRangeError:
                if not isinstance(law, Table):
                    raise
                (x0, x1), (v0, v1) = law.valid_range
                out = (dj < x0) | (dj > x1) | (wj < v0) | (wj > v1)
                raise _LawFailure(compiled.FS_OUT_OF_RANGE, int(idx[np.flatnonzero(out)[0]])) \
                    from None
            f[idx] = fj
            if parts is not None:
                if halves is None:
                    parts[self.n + idx] = fj
                else:
                    parts[idx] = halves[1].force(dj, wj)
        bad = ~np.isfinite(f)
        if bad.any():
            raise _LawFailure(compiled.FS_NONFINITE, int(np.flatnonzero(bad)[0]))
        return f, parts

    def _memory_force(self, law: Surface, mem: list, y: Array, dj: Array, wj: Array,
                      zrate: Array | None, mpow: Array | None, idx: Array) -> Array:
        """Force of a surface holding memory terms (terms in order, as the C core sums them)."""
        fj = np.zeros(dj.shape)
        cols = dict(mem)
        for i, t in enumerate(law.terms):
            if not t.N_STATES:
                fj = fj + (t.force(dj, wj) + 0.0)
                continue
            z = y[cols[i]]
            ft = t.force_state(dj, wj, z)
            fj = fj + ft
            if zrate is not None or mpow is not None:
                dz = t.state_rate(dj, wj, z)
                if zrate is not None:
                    zrate[cols[i] - 2 * self.nd] = dz
                if mpow is not None:
                    pst = t.stored_power(z, dz)
                    mpow[self.n + idx] += pst
                    mpow[idx] += ft * wj - pst
        return fj

    def deriv(self, y: Array, fe: Array, fb: float, with_energy: bool
              ) -> tuple[Array, Array | None]:
        zrate = np.zeros(self.nz) if self.nz else None
        mpow = np.zeros(2 * self.n) if (self.nz and with_energy) else None
        f, parts = self.forces(y, with_energy, zrate, mpow)
        net = (fe + self.m * self.g) - f
        net[:-1] = net[:-1] + f[1:]
        a = net / self.m
        if self.bf:
            a = np.concatenate([[((self.m0 * self.g + fb) + f[0]) / self.m0], a])
        dy = np.concatenate([y[self.nd:2 * self.nd], a])
        if zrate is not None:
            dy = np.concatenate([dy, zrate])
        if not np.all(np.isfinite(dy)):
            raise _LawFailure(compiled.FS_NONFINITE, -1)
        if not with_energy:
            return dy, None
        if parts is None:  # forces() splits the link forces whenever energy is asked for
            raise ForcestateError("reference integrator: link force parts missing")
        v = y[self.nd:2 * self.nd]
        vn = v[self.bf:]
        _, w = self._d_w(y)
        p_ext = (fb * v[0] if self.bf else 0.0) + float(fe @ vn)
        p_grav = self.g * ((self.m0 * v[0] if self.bf else 0.0) + float(self.m @ vn))
        er = np.concatenate([[p_ext, p_grav], parts * np.tile(w, 2), np.zeros(self.n)])
        if mpow is not None:
            er[2:2 + self.n] += mpow[:self.n]
            er[2 + 2 * self.n:] += mpow[self.n:]
        if not np.all(np.isfinite(er)):
            raise _LawFailure(compiled.FS_NONFINITE, -1)
        return dy, er


def _reference_run(plan: _Plan, with_energy: bool) -> compiled.RunOutput:
    # a diverging state overflows on the way to non-finite: that is detected and reported
    # (success=False), so numpy's warnings would only repeat it
    with np.errstate(over="ignore", invalid="ignore"):
        return _reference_steps(plan, with_energy)


def _reference_steps(plan: _Plan, with_energy: bool) -> compiled.RunOutput:
    ref = _Reference(plan.boom)
    n, ns, ne = ref.n, 2 * ref.nd + ref.nz, 2 + 3 * ref.n
    h = plan.h
    h2, h3, h6 = 0.5 * h, h / 3.0, h / 6.0
    n_out = plan.n_steps // plan.out_every + 1
    out_s, out_f = np.zeros((n_out, ns)), np.zeros((n_out, n))
    out_e = np.zeros((n_out, ne)) if with_energy else None
    y = plan.state0.copy()
    e = np.zeros(ne)
    drv = plan.driven
    node_cols = np.flatnonzero(drv >= 0)
    base_col = np.flatnonzero(drv < 0)

    def split_row(row: Array) -> tuple[Array, float]:
        fe = np.zeros(n)
        fe[drv[node_cols]] = row[node_cols]
        return fe, float(row[base_col[0]]) if base_col.size else 0.0

    def record(k: int) -> None:
        out_s[k] = y
        out_f[k] = ref.forces(y, False)[0]
        if out_e is not None:
            out_e[k] = e

    done = 0
    try:
        try:
            record(0)
        except _LawFailure:
            done = -1
            raise
        fe1, fb1 = split_row(plan.f_drv[0])
        for step in range(plan.n_steps):
            fe0, fb0 = fe1, fb1
            fe1, fb1 = split_row(plan.f_drv[step + 1])
            fem, fbm = 0.5 * (fe0 + fe1), 0.5 * (fb0 + fb1)
            if not np.all(np.isfinite(y)):
                raise _LawFailure(compiled.FS_NONFINITE, -1)
            k, er = ref.deriv(y, fe0, fb0, with_energy)
            acc = y + h6 * k
            ytmp = y + h2 * k
            eacc = e + h6 * er if er is not None else None
            for fe, fb, wacc, wnext in ((fem, fbm, h3, h2), (fem, fbm, h3, h), (fe1, fb1, h6, None)):
                k, er = ref.deriv(ytmp, fe, fb, with_energy)
                acc = acc + wacc * k
                if eacc is not None and er is not None:
                    eacc = eacc + wacc * er
                if wnext is not None:
                    ytmp = y + wnext * k
            if not np.all(np.isfinite(acc)):
                raise _LawFailure(compiled.FS_NONFINITE, -1)
            y = acc
            if eacc is not None:
                e = eacc
            done = step + 1
            if done % plan.out_every == 0:
                try:
                    record(done // plan.out_every)
                except _LawFailure:
                    done = step
                    raise
    except _LawFailure as fail:
        valid = done // plan.out_every + 1
        return compiled.RunOutput(out_s[:valid], out_f[:valid],
                                  None if out_e is None else out_e[:valid], done, fail.status,
                                  fail.link)
    return compiled.RunOutput(out_s, out_f, out_e, plan.n_steps, compiled.FS_OK, -1)


# -- running ----------------------------------------------------------------------------------
def _compiled_run(plan: _Plan, with_energy: bool, progress: Any = None
                  ) -> tuple[compiled.RunOutput | None, str]:
    """Run in C; (None, reason) when the compiled path is not available for this boom."""
    from structure.simulate.pack import pack

    try:
        packed = pack(plan.boom)
    except InputError as exc:
        return None, f"compiled path cannot pack this boom ({exc}); used the reference path"
    try:
        model = compiled.CModel(packed)
    except compiled.BuildError as exc:
        return None, f"compiled path unavailable ({exc}); used the reference path"
    return compiled.run(model, plan.h, plan.n_steps, plan.driven, plan.f_drv, plan.out_every,
                        plan.state0, energy=with_energy, progress=progress), ""


def _failure_message(out: compiled.RunOutput, plan: _Plan) -> str:
    t0 = max(out.n_done, 0) * plan.h
    when = f"in the step from t = {t0:g} s" if out.n_done >= 0 else "at the initial state"
    link = out.fail_link
    law = plan.boom.links[link].law if link >= 0 else None
    if out.status == compiled.FS_OUT_OF_RANGE and isinstance(law, Table):
        (x0, x1), (v0, v1) = law.valid_range
        return (f"link {link + 1}: its state left the table's measured range x in [{x0:g}, {x1:g}] m, "
                f"v in [{v0:g}, {v1:g}] m/s (extrapolation 'error') {when}")
    if out.status == compiled.FS_NONFINITE:
        where = f"link {link + 1}: " if link >= 0 else ""
        return (f"{where}a non-finite state or force appeared {when} (diverging: try a smaller "
                f"dt than {plan.h:g} s)")
    return f"integration failed {when}: {compiled.STATUS.get(out.status, out.status)}"


def _link_displacements(s: Array, nd: int, bf: int) -> Array:
    """Link displacements ``x_j - x_{j-1}`` (n, N) [m] of states ``s`` (n, n_state) [m, m/s].

    A fixed base is at 0 (its link's is ``x_1 - 0.0``, as the core forms it), a free base is
    state column 0; one array, no padded copy of the positions.
    """
    d = np.empty((s.shape[0], nd - bf))
    if not bf:
        np.subtract(s[:, 0], 0.0, out=d[:, 0])
    np.subtract(s[:, 1:nd], s[:, :nd - 1], out=d[:, 1 - bf:])
    return d


def _response(plan: _Plan, out: compiled.RunOutput, method: str, state: str,
              notes: list[str], with_energy: bool) -> Response:
    b = plan.boom
    nd, bf = b.n_nodes + (b.base == "free"), int(b.base == "free")
    s = out.state
    t = np.arange(s.shape[0], dtype=float) * (plan.out_every * plan.h)
    en = None
    if with_energy and out.energy is not None:
        masses = np.concatenate([[b.base_mass], b.masses]) if bf else np.array(b.masses)
        # links often share one law: split each law once
        split_of: dict[int, bool] = {}
        for lk in b.links:
            if id(lk.law) not in split_of:
                split_of[id(lk.law)] = energy_mod.split(lk.law) is not None
        known = np.array([split_of[id(lk.law)] for lk in b.links])
        stored = energy_mod.stored_energy([lk.law for lk in b.links], _link_displacements(s, nd, bf))
        en = energy_mod.from_accumulators(t, out.energy, energy_mod.kinetic(masses, s[:, nd:2 * nd]),
                                          stored, known)
    ok = out.status == compiled.FS_OK
    msg = "ok" if ok else _failure_message(out, plan)
    if notes:
        msg += "; " + "; ".join(notes)
    z = s[:, 2 * nd:].copy() if s.shape[1] > 2 * nd else None
    return Response(t, s[:, bf:nd].copy(), s[:, nd + bf:2 * nd].copy(), out.link_force, en,
                    s[:, 0].copy() if bf else None, s[:, nd].copy() if bf else None, ok, msg,
                    method, plan.h, state, max(out.n_done, 0),
                    status=STATUSES[out.status] if 0 <= out.status < 5 else "bad_model",
                    notes=tuple(notes), z=z)


def _feedback_run(plan: _Plan, load: Feedback, method: str, with_energy: bool
                  ) -> tuple[compiled.RunOutput, str, str]:
    """The stage-wise driver: the C core's right-hand side when it builds, else numpy's."""
    b = plan.boom
    nd, bf = b.n_nodes + (b.base == "free"), int(b.base == "free")
    fixed = np.zeros(nd)
    for col, node in enumerate(plan.driven.tolist()):   # a 1 g fixture on a free base
        fixed[0 if node < 0 else bf + node] += plan.f_drv[0, col]
    note = ""
    if method == "compiled":
        from structure.simulate.pack import pack

        try:
            model = compiled.CModel(pack(b))
        except compiled.BuildError as exc:
            method, note = "reference", f"compiled path unavailable ({exc}); used the reference path"
        else:
            def rhs(s: Array, fe: Array) -> tuple[Array, Array]:
                try:
                    return compiled.derivatives(model, s, fe)
                except compiled.CoreError as exc:
                    raise _LawFailure(exc.status, -1) from None

            def flink(s: Array) -> Array:
                try:
                    return compiled.link_forces(model, s)
                except compiled.CoreError as exc:
                    raise _LawFailure(exc.status, -1) from None

    if method == "reference":
        ref = _Reference(b)

        def rhs(s: Array, fe: Array) -> tuple[Array, Array]:
            dy, er = ref.deriv(s, fe[bf:], float(fe[0]) if bf else 0.0, with_energy)
            return dy, (er if er is not None else np.zeros(2 + 3 * b.n_nodes))

        def flink(s: Array) -> Array:
            return ref.forces(s, False)[0]

    with np.errstate(over="ignore", invalid="ignore"):
        out = feedback_mod.run_feedback(rhs, flink, load, plan.h, plan.n_steps, plan.out_every,
                                        plan.state0, b.n_nodes, bf, 2 + 3 * b.n_nodes, fixed,
                                        with_energy)
    return out, method, note


def _run(plan: _Plan, method: str, state: str, with_energy: bool,
         load: Load | None = None, progress: Any = None) -> Response:
    notes = list(plan.notes)
    if isinstance(load, Feedback):
        fb_out, used, note = _feedback_run(plan, load, method, with_energy)
        return _response(plan, fb_out, used, state, notes + ([note] if note else []), with_energy)
    out = None
    used = method
    if method == "compiled":
        out, why = _compiled_run(plan, with_energy, progress)
        if out is None:
            notes.append(why)
            used = "reference"
    if out is None:
        out = _reference_run(plan, with_energy)
    return _response(plan, out, used, state, notes, with_energy)


def _smooth(boom: Boom) -> bool:
    return all(isinstance(lk.law, Surface) and all(t.SMOOTH for t in lk.law.terms)
               for lk in boom.links)


def _difference(a: Response, b: Response) -> float:
    """Largest difference of x and v at the common outputs, each relative to its range."""
    errs = []
    for p, q in ((a.x, b.x), (a.v, b.v)):
        scale = float(np.max(np.abs(q))) if q.size else 0.0
        if scale > 0:
            errs.append(float(np.max(np.abs(p - q))) / scale)
    return max(errs, default=0.0)


def simulate(boom: Boom, load: Load | None, t_end: float, *, state: str = "orbit",
             x0: ArrayLike | None = None, v0: ArrayLike | None = None, dt: float | None = None,
             output_interval: float | None = None, method: str = "compiled",
             energy: bool = True, rtol: float | None = None, max_halvings: int = 10,
             progress: Callable[[int, int], None] | None = None,
             z0: ArrayLike | None = None) -> Response:
    """Integrate the nonlinear boom under a load from an initial state.

    Parameters
    ----------
    boom : Boom
    load : Load or None   external forces (``structure.simulate.loads``); None: free response
    t_end : float  [s]   simulated time (outputs at multiples of the interval up to it)
    state : str   "orbit" (default): no gravity, from rest; "earth": the boom's gravity
        acting, from the 1 g equilibrium (``structure.statics.equilibrium``); a free base is
        then held by a soft fixture carrying the boom's weight
    x0 : array (N,) or (N + 1,), optional  [m]   initial displacements instead (base first
        for a free base with N + 1 values)
    v0 : array, optional  [m/s]   initial velocities (default rest)
    dt : float, optional  [s]   RK4 step (default :func:`suggest_dt`); lowered, if needed, to
        divide the output interval
    output_interval : float, optional  [s]   default the step
    method : str   "compiled" (C core; falls back to the reference path, saying so in the
        message, when no compiler works) or "reference" (numpy)
    energy : bool   integrate the energy balance
    rtol : float, optional   requested relative error of x and v: the step is halved until a
        Richardson estimate (order 4 on smooth laws, 1 on non-smooth ones) meets it
    max_halvings : int   limit of those halvings
    progress : callable, optional   ``progress(steps_done, n_steps)`` after each call of the
        compiled driver (a progress bar); not called on the reference path
    z0 : array, optional  [their units]   initial internal states of the laws with memory, in
        the order of ``Response.z`` (to continue a run: its last row); default at rest, or
        after the initial displacements were applied slowly from rest

    Returns
    -------
    Response
        ``success=False`` with a message naming the link and the time when a table's range
        is left under policy "error", or the state diverges; outputs up to there are kept.
    """
    if method not in METHODS:
        raise InputError(f"method must be 'compiled' or 'reference', got {method!r}")
    plan = _plan(boom, load, t_end, state, x0, v0, dt, output_interval, z0)
    if rtol is None:
        return _run(plan, method, state, energy, load, progress)
    if not (isinstance(rtol, (int, float)) and math.isfinite(rtol) and rtol > 0):
        raise InputError(f"rtol must be a number > 0, got {rtol!r}")
    order = 4 if _smooth(plan.boom) else 1
    coarse = _run(plan, method, state, energy, load)
    for _ in range(max_halvings):
        if not coarse.success:
            return coarse
        finer_plan = _plan(boom, load, t_end, state, x0, v0, plan.h / 2,
                           plan.out_every * plan.h, z0)
        fine = _run(finer_plan, method, state, energy, load)
        if not fine.success:
            return fine
        est = _difference(coarse, fine) / (2**order - 1)
        fine = dataclasses.replace(fine, error_estimate=est)
        if est <= rtol:
            return fine
        plan, coarse = finer_plan, fine
    return dataclasses.replace(coarse, success=False, status="rtol_not_met", message=(
        f"rtol={rtol:g} not reached after {max_halvings} halvings of the step (estimate "
        f"{coarse.error_estimate:g} at dt={coarse.dt:g} s)"))
