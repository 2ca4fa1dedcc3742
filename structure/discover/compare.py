"""Model versus measurement: simulate with the measured force, align the start, measure the gap.

The question after a test: the simulation and the measurement disagree -- by how much, and
*where in time*?  :func:`compare` drives the model with the measured external force history
(linearly interpolated between samples, integrated with ``substeps`` RK4 steps per sample),
starts it from the measured state of every node at the first sample (the initial conditions
aligned, so a start-up transient is not counted against the model), and measures the gap.

The gap is the normalised RMS error of displacement and velocity, pooled over the nodes:

    g_x = rms(x_sim - x_meas) / rms(x_meas),    g_v likewise for v,
    gap = sqrt((g_x^2 + g_v^2) / 2).

``g_x`` is the product's NRMSE of the displacement (``structure.refine.stats.nrmse``): the
denominators are the rms of the measured signals themselves.  The gap per window uses the
same whole-record denominators, so that the windows show where the error is in absolute
terms and ``gap^2`` is the mean of the windows' squares (for equal windows).

A single joint on the rig is a one-node boom on a fixed base (:func:`rig_boom`):
``m a = F - f(x, v)``.

Examples
--------
>>> import numpy as np
>>> t = np.linspace(0.0, 1.0, 101)
>>> x = np.sin(2 * np.pi * t)[:, None]
>>> g = gap(t, 1.1 * x, x, x, x, n_windows=4)
>>> round(g.x, 6), round(g.v, 6), round(g.overall, 6)
(0.1, 0.0, 0.070711)
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from joints.errors import InputError
from joints.io.record import BoomRecord, Record
from joints.laws.surface import Surface
from joints.laws.table import Table
from structure.boom import Boom, Link

Array = NDArray[np.float64]

#: default number of time windows of the gap
DEFAULT_WINDOWS = 10
#: default RK4 steps per measured sample: the measured force is known only at the samples
#: (linear in between), and four steps per sample keep the integration error well below
#: that interpolation error for records sampled >= 20 x the highest mode
DEFAULT_SUBSTEPS = 4


@dataclass(frozen=True, eq=False)
class Gap:
    """Normalised RMS error of a simulation against a measurement (module docstring).

    Parameters
    ----------
    overall : float   ``sqrt((g_x^2 + g_v^2) / 2)``
    x : float   displacement gap ``g_x``, pooled over nodes
    v : float   velocity gap ``g_v``, pooled over nodes
    windows : ndarray (n_windows,)   overall gap per time window (whole-record denominators)
    window_edges : ndarray (n_windows + 1,)  [s]
    node_x, node_v : ndarray (N,)   per-node gaps (each node's own denominator)
    """

    overall: float
    x: float
    v: float
    windows: Array
    window_edges: Array
    node_x: Array
    node_v: Array

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready form."""
        return {"overall": self.overall, "x": self.x, "v": self.v,
                "windows": self.windows.tolist(), "window_edges": self.window_edges.tolist(),
                "node_x": self.node_x.tolist(), "node_v": self.node_v.tolist()}


def _as2d(a: ArrayLike, name: str) -> Array:
    out = np.asarray(a, dtype=float)
    if out.ndim == 1:
        out = out[:, None]
    if out.ndim != 2:
        raise InputError(f"{name} must be (n_samples,) or (n_samples, n_nodes), got {out.shape}")
    return out


def gap(t: ArrayLike, x_sim: ArrayLike, v_sim: ArrayLike, x_meas: ArrayLike, v_meas: ArrayLike,
        n_windows: int = DEFAULT_WINDOWS) -> Gap:
    """Normalised RMS gap of simulated against measured displacement and velocity.

    Parameters
    ----------
    t : array (n,)  [s]
    x_sim, v_sim, x_meas, v_meas : array (n,) or (n, N)  [m], [m/s]
    n_windows : int   time windows of equal duration

    Returns
    -------
    Gap
    """
    ta = np.asarray(t, dtype=float)
    xs, vs, xm, vm = (_as2d(a, n) for a, n in ((x_sim, "x_sim"), (v_sim, "v_sim"),
                                                (x_meas, "x_meas"), (v_meas, "v_meas")))
    if ta.ndim != 1 or not (xs.shape == vs.shape == xm.shape == vm.shape) or xs.shape[0] != ta.size:
        raise InputError(f"gap: t {ta.shape} and the motions {xs.shape}, {vs.shape}, {xm.shape}, "
                         f"{vm.shape} must agree in shape")
    if isinstance(n_windows, bool) or not isinstance(n_windows, (int, np.integer)) or n_windows < 1:
        raise InputError(f"n_windows must be an integer >= 1, got {n_windows!r}")
    dx, dv = xs - xm, vs - vm
    sx = np.sum(xm * xm)
    sv = np.sum(vm * vm)
    if not (sx > 0 and sv > 0):
        raise InputError("gap: the measured displacement or velocity is zero throughout")
    gx = math.sqrt(np.sum(dx * dx) / sx)
    gv = math.sqrt(np.sum(dv * dv) / sv)
    edges = np.linspace(ta[0], ta[-1], int(n_windows) + 1)
    win = np.minimum(np.searchsorted(edges, ta, side="right") - 1, n_windows - 1)
    n = ta.size
    ex = np.bincount(win, weights=np.sum(dx * dx, axis=1), minlength=n_windows)
    ev = np.bincount(win, weights=np.sum(dv * dv, axis=1), minlength=n_windows)
    cnt = np.maximum(np.bincount(win, minlength=n_windows), 1)
    # per window: mean square error over the window, against the whole record's mean square
    windows = np.sqrt(0.5 * (ex / cnt / (sx / n) + ev / cnt / (sv / n)))
    with np.errstate(invalid="ignore", divide="ignore"):
        node_x = np.sqrt(np.sum(dx * dx, 0) / np.sum(xm * xm, 0))
        node_v = np.sqrt(np.sum(dv * dv, 0) / np.sum(vm * vm, 0))
    return Gap(math.sqrt(0.5 * (gx * gx + gv * gv)), gx, gv, windows, edges,
               np.nan_to_num(node_x, nan=0.0), np.nan_to_num(node_v, nan=0.0))


@dataclass(frozen=True, eq=False)
class Comparison:
    """A model simulated against a measured record.

    Parameters
    ----------
    t : ndarray (n,)  [s]
    x_meas, v_meas : ndarray (n, N)  [m], [m/s]   measured node motion
    x_sim, v_sim : ndarray (n, N)  [m], [m/s]     simulated from the measured force
    gap : Gap
    success : bool   False when the simulation stopped early (the gap is then over the
        simulated part and ``message`` says why)
    message : str
    """

    t: Array
    x_meas: Array
    v_meas: Array
    x_sim: Array
    v_sim: Array
    gap: Gap
    success: bool = True
    message: str = "ok"

    def to_dict(self) -> dict[str, Any]:
        """The gap and the status, JSON-ready (no time series)."""
        return {"gap": self.gap.to_dict(), "success": self.success, "message": self.message,
                "n": int(self.t.size)}


def rig_boom(law: Surface | Table, mass: float, source: str = "rig") -> Boom:
    """The rig as a boom: one node of ``mass`` [kg] on a fixed base, joined by ``law``.

    ``m a = F - f(x, v)``, the paper's Eq. (2).
    """
    return Boom((float(mass),), (Link(law, source=source),), base="fixed", source=source)


def as_boom_record(record: Record | BoomRecord) -> BoomRecord:
    """A rig :class:`~joints.io.record.Record` as a one-node boom record (a boom record as is)."""
    if isinstance(record, BoomRecord):
        return record
    if not isinstance(record, Record):
        raise InputError(f"expected a Record or a BoomRecord, got {type(record).__name__}")
    col = {c: (None if getattr(record, c) is None else getattr(record, c)[:, None])
           for c in ("force", "x", "v", "a")}
    return BoomRecord(t=record.t, **col, source=record.source, meta=dict(record.meta))


def _need(rec: BoomRecord, names: tuple[str, ...]) -> None:
    missing = [c for c in names if getattr(rec, c) is None]
    if missing:
        raise InputError(f"{rec.source}: channel(s) {missing} needed to compare a model with it "
                         "(derive v and a with joints.measure.channels.complete)")


#: fewest simulated samples a gap is measured over (a tenth of the record, at least this)
MIN_COMPARED = 5


def compare(boom: Boom, record: Record | BoomRecord, *, n_windows: int = DEFAULT_WINDOWS,
            substeps: int = DEFAULT_SUBSTEPS) -> Comparison:
    """Simulate ``boom`` driven by the record's measured forces from its measured start.

    Parameters
    ----------
    boom : Boom   the model (gravity as in the boom: the record is taken to be measured
        about the same state, e.g. displacements from the 1 g rest position in a 1 g test)
    record : BoomRecord (or a rig Record for a one-node boom)   with ``force``, ``x``, ``v``
    n_windows : int   time windows of the gap
    substeps : int    RK4 steps per record sample

    Returns
    -------
    Comparison
    """
    rec = as_boom_record(record)
    _need(rec, ("force", "x", "v"))
    if rec.n_nodes != boom.n_nodes:
        raise InputError(f"{rec.source}: the record has {rec.n_nodes} node(s), the model "
                         f"{boom.source} has {boom.n_nodes}")
    if isinstance(substeps, bool) or not isinstance(substeps, (int, np.integer)) or substeps < 1:
        raise InputError(f"substeps must be an integer >= 1, got {substeps!r}")
    rx, rv = rec.require("x"), rec.require("v")
    x, v, ok, msg = _simulate(boom, rec.t, rec.require("force"), rx[0], rv[0], int(substeps))
    n = x.shape[0]
    if not ok and n < max(MIN_COMPARED, rec.t.size // 10):
        from joints.errors import NumericalError

        raise NumericalError(f"the model's simulation diverged after {n} of {rec.t.size} "
                             f"samples ({msg.split(';')[0]}), so no gap can be measured: check "
                             f"the masses (a tiny mass on a stiff link needs steps far below "
                             f"the record's sample interval) and the model's units")
    g = gap(rec.t[:n], x, v, rx[:n], rv[:n], n_windows)
    return Comparison(rec.t[:n], rx[:n], rv[:n], x, v, g, ok, msg)


# -- simulation -----------------------------------------------------------------------------


def _simulate(boom: Boom, t: Array, force: Array, x0: Array, v0: Array,
              substeps: int) -> tuple[Array, Array, bool, str]:
    """Node motion at the record's times from the measured start, driven by the forces."""
    from structure.simulate.integrate import simulate
    from structure.simulate.loads import Sampled

    dt = np.diff(t)
    if np.max(np.abs(dt - dt.mean())) > 1e-6 * dt.mean():
        raise InputError("compare: the record must be uniformly sampled")
    h = float(t[-1] - t[0]) / (t.size - 1)
    load = Sampled(t - t[0], force, tuple(range(1, boom.n_nodes + 1)), source="measured force")
    # gravity acts as in the test: "earth" keeps it (from the measured start, not statics)
    state = "earth" if boom.g_eff != 0.0 else "orbit"
    r = simulate(boom, load, float(t[-1] - t[0]), state=state, x0=x0, v0=v0, dt=h / substeps,
                 output_interval=h, energy=False)
    n = min(r.x.shape[0], t.size)
    return r.x[:n], r.v[:n], bool(r.success and n == t.size), r.message


def virtual_test(boom: Boom, load: Any, t_end: float, fs: float, *, noise_rel: float = 0.0,
                 seed: int | np.random.Generator | None = None, state: str = "orbit",
                 substeps: int = 8) -> BoomRecord:
    """A synthetic measured record of a boom test: the boom's counterpart of the virtual rig.

    The boom is simulated under ``load`` (``structure.simulate.integrate``, ``substeps`` RK4 steps per
    sample); the node accelerations follow from the link forces,
    ``a_i = (F_i + m_i g_eff - f_i + f_{i+1}) / m_i``; every channel of every node then gets
    white noise of ``noise_rel`` times its RMS (about its mean).

    Parameters
    ----------
    boom : Boom   the truth
    load : structure.simulate.loads load   external forces (the record's ``force`` channels)
    t_end : float  [s]
    fs : float  [Hz]   sample rate
    noise_rel : float   noise as a fraction of each channel's RMS (e.g. 0.005)
    seed : int or Generator   the noise (required when ``noise_rel > 0``)
    state : str   "orbit" (no gravity, from rest) or "earth" (from the 1 g equilibrium)
    substeps : int   integration steps per sample

    Returns
    -------
    BoomRecord   ``t``, ``force``, ``x``, ``v``, ``a`` (n, N)
    """
    from structure.simulate.integrate import simulate

    if not (isinstance(fs, (int, float)) and math.isfinite(fs) and fs > 0):
        raise InputError(f"fs must be a rate > 0 Hz, got {fs!r}")
    if not (isinstance(noise_rel, (int, float)) and math.isfinite(noise_rel) and noise_rel >= 0):
        raise InputError(f"noise_rel must be a number >= 0, got {noise_rel!r}")
    if noise_rel > 0 and seed is None:
        raise InputError("virtual_test: noise needs a seed (an int or a numpy Generator)")
    h = 1.0 / fs
    r = simulate(boom, load, t_end, state=state, dt=h / substeps, output_interval=h,
                 energy=False)
    if not r.success:
        raise InputError(f"virtual_test: the simulation failed: {r.message}")
    t = r.t
    N = boom.n_nodes
    F = np.zeros((t.size, N))
    if load is not None:
        vals = np.asarray(load.forces(t), float)
        for c, node in enumerate(load.nodes):
            if node >= 1:
                F[:, node - 1] += vals[:, c]
    m = np.asarray(boom.masses)
    g = boom.g_eff if state == "earth" else 0.0
    fl = r.link_force
    outer = np.hstack([fl[:, 1:], np.zeros((t.size, 1))])
    a = (F + m * g - fl + outer) / m
    chans = {"force": F, "x": r.x, "v": r.v, "a": a}
    if noise_rel > 0:
        rng = seed if isinstance(seed, np.random.Generator) else np.random.default_rng(seed)
        for name, arr in chans.items():
            sd = np.std(arr, axis=0)
            chans[name] = arr + rng.normal(0.0, 1.0, arr.shape) * (noise_rel * sd)
    return BoomRecord(t=t, **chans, source=f"virtual test of {boom.source}",
                      meta={"kind": "virtual boom test", "noise_rel": noise_rel, "fs": fs})
