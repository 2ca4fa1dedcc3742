"""Memory in a force-state map: is the map single-valued, and if not, what kind of memory?

A joint's force is a function of its state ``(x, v)`` only when it has no memory; a joint with
hysteresis (microslip, a spring and slider) or relaxation (a Maxwell element, an air dashpot's
compressibility) needs internal states.  The force-state map hides this on one steady orbit (a
sine of one amplitude visits each ``(x, v)`` once) and shows it wherever the motion revisits a
state along another history.  :func:`memory_diagnostic` reports three things:

1. **Single-valuedness.**  In each map cell the net force is fitted by a local plane in
   ``(x, v)``; the pooled rms of its residual (``scatter``) is compared with what noise alone
   leaves there (``expected``: the force noise plus the plane's slopes times the noise of x
   and v, each from the white floor of the channel's spectrum).  ``scatter_ratio =
   scatter / expected`` near 1: single-valued; above :data:`SCATTER_LIMIT`: not.
2. **Loops against state.**  The residual of the cell planes (what no memoryless map can
   hold) is regressed on two families of history states computed from the measured ``x``:
   *play operators* (the slip displacement of Jenkins elements of several yield widths, the
   states of rate-independent hysteresis) and *Maxwell states* (``dz/dt = v - z / tau`` for
   several ``tau``, the states of rate-dependent relaxation).  The share of the residual each
   family explains names the kind: ``hysteresis`` or ``relaxation``.
3. **Rate.**  With several records (drives), each family is fitted on all records but one and
   predicts the one left out: hysteresis generalises across drive frequencies, relaxation
   across amplitudes only with its rate.  Per record the equivalent ``k_eq``, ``c_eq`` and loss
   stiffness ``c_eq w`` at its dominant frequency are listed.

:func:`fit_memory` then fits a memory law beside a linear term by equation error along the
measured path, starting from the map (the slope after velocity reversals gives the stiffness,
the loop area the dissipation); :func:`compare_memory` scores the memoryless model and the
memory candidates on held-out time blocks for ``--terms auto``.  The simulation-error
refinement (``structure.refine``) then polishes the chosen law.

Examples
--------
>>> import numpy as np
>>> t = np.arange(0.0, 4.0, 5e-4)
>>> x = 1e-3 * np.sin(np.pi * t / 4) * np.sin(2 * np.pi * 5 * t)
>>> f = 9000.0 * x + 1.5e4 * play(x, 1e-4)   # a linear spring beside a Jenkins element
>>> noise = np.random.default_rng(1).normal(0, 0.02, t.size)
>>> d = memory_diagnostic(t, x, np.gradient(x, t), f + noise)
>>> d.single_valued, d.kind
(False, 'hysteresis')

Where the loops are fixed by the state (a steady sine of one amplitude; a yield width that is a
large share of the amplitude, as 2.5e-4 here), the map can be close to single-valued or the
kind undetermined: the diagnostic says so rather than guess.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from joints.errors import InputError, NumericalError
from joints.laws.base import Term
from joints.laws.memory import Jenkins, Maxwell
from joints.laws.surface import Surface
from joints.laws.terms import Linear

Array = NDArray[np.float64]

#: the map is called not single-valued when the within-cell scatter exceeds what noise leaves
#: by this factor (noise estimates from spectral floors are good to ~20 %; loops of a
#: memory effect that matters stand far above: measured 3.9-60 on rig records with Jenkins and
#: Maxwell joints)
SCATTER_LIMIT = 1.5
#: a kind is named when its family explains this much more of the residual than the other
KIND_MARGIN = 0.1
#: cells of the scatter test, per axis, and the fewest samples a cell's plane is fitted on
GRID = 16
MIN_CELL = 12
#: history states of the two families: yield widths as fractions of the x range, relaxation
#: times as multiples of 1 / (2 pi f_dominant)
PLAY_WIDTHS = (0.005, 0.01, 0.02, 0.04, 0.08, 0.16, 0.32)
TAU_FACTORS = (0.03, 0.1, 0.3, 1.0, 3.0, 10.0)
#: the memory kinds and the laws fitted for them
KIND_LAWS = {"hysteresis": "jenkins", "relaxation": "maxwell"}
LAW_KIND = {"jenkins": "hysteresis", "iwan": "hysteresis", "bouc_wen": "hysteresis",
            "maxwell": "relaxation"}


# -- history states from the measured displacement ---------------------------------------------
def play(x: ArrayLike, d: float) -> Array:
    """Play (backlash) operator of half-width ``d`` [m] on ``x`` [m], from rest at ``x[0]``.

    ``p[n+1] = clip(p[n] + x[n+1] - x[n], -d, d)``: the spring elongation of a Jenkins element
    of yield displacement ``d = fs / k`` (its force is ``k p``), exact for any path through the
    samples that is monotone between them.  Built from x, not v (as the Maxwell state of
    :mod:`joints.effects.library`): it carries x's own noise.
    """
    xs = np.asarray(x, float)
    if not d > 0:
        return np.zeros_like(xs)
    dx = np.diff(xs).tolist()
    out = [0.0] * xs.size
    p = 0.0
    for i, step in enumerate(dx, start=1):
        p += step
        if p > d:
            p = d
        elif p < -d:
            p = -d
        out[i] = p
    return np.asarray(out)


def maxwell_state(t: ArrayLike, x: ArrayLike, tau: float) -> Array:
    """Spring elongation [m] of a Maxwell element of relaxation time ``tau`` [s] along ``x(t)``,
    relaxed at ``t[0]`` (``dz/dt = v - z / tau``, exact for x linear between samples)."""
    from joints.effects.library import _maxwell_state

    return _maxwell_state(np.asarray(t, float), np.asarray(x, float), float(tau))


def path_force(term: Term, t: ArrayLike, x: ArrayLike) -> Array:
    """Force [N] of a ``maxwell`` or ``jenkins`` term along the measured path ``x(t)`` from rest.

    Jenkins: ``k play(x, fs / k)`` clipped to ``fs``; Maxwell: ``k maxwell_state(t, x, c / k)``.
    (Both agree with integrating the law's own ``state_rate``; ``tests/test_memory_ident.py``.)
    """
    if isinstance(term, Jenkins):
        if term.k <= 0 or term.fs <= 0:
            return np.zeros(np.asarray(x).shape)
        return term.k * play(x, term.fs / term.k)
    if isinstance(term, Maxwell):
        if term.k <= 0 or term.c <= 0:
            return np.zeros(np.asarray(x).shape)
        return term.k * maxwell_state(t, x, term.tau)
    raise InputError(f"path_force: {term.type} is not fitted along the path here "
                     "(jenkins and maxwell are)")


def dominant_frequency(t: Array, x: Array) -> float:
    """Frequency [Hz] of the largest peak of x's spectrum (above the record's lowest bin)."""
    dt = float(np.median(np.diff(t)))
    X = np.abs(np.fft.rfft((x - x.mean()) * np.hanning(x.size)))
    f = np.fft.rfftfreq(x.size, dt)
    X[:2] = 0.0
    return float(f[int(np.argmax(X))]) if X.size > 2 else 0.0


def _noise(y: Array, dt: float) -> float:
    from joints.measure.differentiators import channel_band

    if y.size < 64:
        return 0.0
    return float(channel_band(y, dt)[2])


# -- the diagnostic -----------------------------------------------------------------------------
@dataclass(frozen=True)
class RecordLoop:
    """The equivalent loop of one record: ``f ~ k_eq x + c_eq v + f0`` at its dominant
    frequency ``frequency`` [Hz], ``amplitude`` [m] (``sqrt(2) rms(x)``), ``k_eq`` [N/m],
    ``c_eq`` [N s/m], ``loss_stiffness`` = ``c_eq w`` [N/m]."""

    frequency: float
    amplitude: float
    k_eq: float
    c_eq: float

    @property
    def loss_stiffness(self) -> float:
        """``c_eq * 2 pi f`` [N/m]."""
        return self.c_eq * 2.0 * math.pi * self.frequency

    def to_dict(self) -> dict[str, float]:
        """JSON-ready."""
        return {"frequency": self.frequency, "amplitude": self.amplitude, "k_eq": self.k_eq,
                "c_eq": self.c_eq, "loss_stiffness": self.loss_stiffness}


@dataclass(frozen=True)
class MemoryDiagnostic:
    """Whether a net-force map is single-valued, and what memory it shows.

    Parameters
    ----------
    single_valued : bool     ``scatter_ratio <= SCATTER_LIMIT``
    scatter : float  [N]     pooled rms of the net force about each cell's local plane
    expected : float  [N]    what noise alone leaves there
    scatter_ratio : float    ``scatter / expected``
    noise : dict  [N, m, m/s]   noise std of the net force, x and v (spectral floors)
    cells : int              cells with a plane (>= MIN_CELL samples)
    hysteresis_share, relaxation_share : float   share of the cell-plane residual explained
        by play operators / Maxwell states of the measured x
    kind : str               "none", "hysteresis", "relaxation" or "undetermined"
    rate : str               "rate-independent", "rate-dependent" or "undetermined" (needs
        records at different drive frequencies)
    cross_record : dict or None   with several records: held-out-record share of each family
    loops : tuple of RecordLoop   per record
    frequency : float  [Hz]  dominant frequency of the (first) record
    """

    single_valued: bool
    scatter: float
    expected: float
    scatter_ratio: float
    noise: dict[str, float]
    cells: int
    hysteresis_share: float
    relaxation_share: float
    kind: str
    rate: str
    cross_record: dict[str, float] | None = None
    loops: tuple[RecordLoop, ...] = field(default=())
    frequency: float = 0.0

    @property
    def warning(self) -> str:
        """The warning for a map that is not single-valued ("" when it is)."""
        if self.single_valued:
            return ""
        what = {"hysteresis": "rate-independent hysteresis (loops that follow the path of x)",
                "relaxation": "rate-dependent relaxation (loops that follow the filtered "
                              "velocity)"}.get(self.kind, "memory of an undetermined kind")
        return (f"the force-state map is not single-valued: the force scatters within the "
                f"cells {self.scatter_ratio:.3g} times more than noise explains "
                f"({self.scatter:.3g} N against {self.expected:.3g} N); it shows {what}. "
                f"A memoryless surface is only the equivalent of this drive: fit a memory law "
                f"(--terms auto, or --terms linear,{KIND_LAWS.get(self.kind, 'jenkins')})")

    def lines(self) -> list[str]:
        """What ``forcestate identify`` prints."""
        sv = "yes" if self.single_valued else "NO"
        out = [f"memory: map single-valued: {sv} (within-cell scatter {self.scatter:.3g} N, "
               f"noise explains {self.expected:.3g} N, ratio {self.scatter_ratio:.3g}, limit "
               f"{SCATTER_LIMIT:g}; {self.cells} cells)",
               f"  loops against state: play operators (hysteresis) explain "
               f"{self.hysteresis_share:.1%} of the residual, Maxwell states (relaxation) "
               f"{self.relaxation_share:.1%}: kind {self.kind}"]
        if self.cross_record is not None:
            out.append(f"  across drives (held-out record): hysteresis "
                       f"{self.cross_record['hysteresis']:.1%}, relaxation "
                       f"{self.cross_record['relaxation']:.1%}: {self.rate}")
        else:
            out.append(f"  rate: {self.rate} (one drive; records at other drive frequencies "
                       f"tell rate-dependent from rate-independent loops)")
        for lp in self.loops:
            out.append(f"  loop at {lp.frequency:.4g} Hz, amplitude {lp.amplitude:.3g} m: "
                       f"k_eq {lp.k_eq:.4g} N/m, c_eq {lp.c_eq:.4g} N s/m, loss stiffness "
                       f"{lp.loss_stiffness:.4g} N/m")
        return out

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready (the ``memory`` field of ``identify --json``)."""
        return {"single_valued": self.single_valued, "scatter": self.scatter,
                "expected": self.expected, "scatter_ratio": self.scatter_ratio,
                "scatter_limit": SCATTER_LIMIT, "noise": dict(self.noise), "cells": self.cells,
                "hysteresis_share": self.hysteresis_share,
                "relaxation_share": self.relaxation_share, "kind": self.kind, "rate": self.rate,
                "cross_record": self.cross_record, "frequency": self.frequency,
                "loops": [lp.to_dict() for lp in self.loops], "warning": self.warning}


def _cells(x: Array, v: Array, grid: int) -> list[NDArray[np.intp]]:
    """Sample indices of each cell with >= MIN_CELL samples."""
    ix = np.clip(((x - x.min()) / (np.ptp(x) or 1.0) * grid).astype(int), 0, grid - 1)
    iv = np.clip(((v - v.min()) / (np.ptp(v) or 1.0) * grid).astype(int), 0, grid - 1)
    cell = ix * grid + iv
    order = np.argsort(cell, kind="stable")
    bounds = np.flatnonzero(np.diff(cell[order])) + 1
    return [idx for idx in np.split(order, bounds) if idx.size >= MIN_CELL]


def _deplane(x: Array, v: Array, cells: list[NDArray[np.intp]], Y: Array) -> Array:
    """Columns of ``Y`` minus their local plane in (x, v) per cell (0 outside the cells): the
    part of each that no memoryless map holds."""
    out = np.zeros_like(Y)
    for idx in cells:
        A = np.column_stack([np.ones(idx.size), x[idx] - x[idx].mean(), v[idx] - v[idx].mean()])
        coef, *_ = np.linalg.lstsq(A, Y[idx], rcond=None)
        out[idx] = Y[idx] - A @ coef
    return out


def _cell_planes(x: Array, v: Array, f: Array, grid: int, sx: float, sv: float, sf: float,
                 f_all: Array | None = None) -> tuple[Array, float, float, int]:
    """Residual of a local plane per cell, the pooled rms and what noise leaves (with the
    slopes of the whole force ``f_all`` when ``f`` is a residual about a baseline: the noise
    of x and v enters through the baseline too)."""
    fa = f if f_all is None else f_all
    ix = np.clip(((x - x.min()) / (np.ptp(x) or 1.0) * grid).astype(int), 0, grid - 1)
    iv = np.clip(((v - v.min()) / (np.ptp(v) or 1.0) * grid).astype(int), 0, grid - 1)
    cell = ix * grid + iv
    order = np.argsort(cell, kind="stable")
    bounds = np.flatnonzero(np.diff(cell[order])) + 1
    res = np.zeros_like(f)
    used = np.zeros(f.size, bool)
    rss = exp = 0.0
    dof = 0
    cells = 0
    for idx in np.split(order, bounds):
        if idx.size < MIN_CELL:
            continue
        A = np.column_stack([np.ones(idx.size), x[idx] - x[idx].mean(), v[idx] - v[idx].mean()])
        coef, *_ = np.linalg.lstsq(A, f[idx], rcond=None)
        r = f[idx] - A @ coef
        if f_all is not None:
            coef, *_ = np.linalg.lstsq(A, fa[idx], rcond=None)
        res[idx] = r
        used[idx] = True
        if v[idx].min() < 0.0 < v[idx].max():
            # a friction step at v = 0 is memoryless but no plane: out of the scatter test
            continue
        k = idx.size - 3
        rss += float(r @ r)
        exp += k * (sf**2 + (coef[1] * sx) ** 2 + (coef[2] * sv) ** 2)
        dof += k
        cells += 1
    if dof <= 0:
        raise NumericalError("memory diagnostic: no map cell holds enough samples")
    res[~used] = 0.0
    return res, math.sqrt(rss / dof), math.sqrt(exp / dof), cells


def _families(t: Array, x: Array, f0: float) -> dict[str, Array]:
    span = float(np.ptp(x)) or 1.0
    w = 2.0 * math.pi * max(f0, 1e-6)
    hyst = np.column_stack([play(x, c * span) for c in PLAY_WIDTHS])
    relax = np.column_stack([maxwell_state(t, x, c / w) for c in TAU_FACTORS])
    return {"hysteresis": hyst, "relaxation": relax}


def _share(r: Array, A: Array) -> float:
    if not float(r @ r) > 0:
        return 0.0
    A = A - A.mean(axis=0)
    coef, *_ = np.linalg.lstsq(A, r - r.mean(), rcond=None)
    e = r - r.mean() - A @ coef
    return max(0.0, 1.0 - float(e @ e) / float(r @ r))


def _loop(t: Array, x: Array, v: Array, f: Array) -> RecordLoop:
    A = np.column_stack([x, v, np.ones_like(x)])
    coef, *_ = np.linalg.lstsq(A, f, rcond=None)
    return RecordLoop(dominant_frequency(t, x), math.sqrt(2.0) * float(np.std(x)),
                      float(coef[0]), float(coef[1]))


def _check(name: str, t: Any, x: Any, v: Any, f: Any) -> tuple[Array, Array, Array, Array]:
    arrs = [np.asarray(a, float) for a in (t, x, v, f)]
    n = arrs[0].size
    if any(a.ndim != 1 or a.size != n for a in arrs):
        raise InputError(f"{name}: t, x, v and the force must be 1-D arrays of one length")
    if n < 4 * MIN_CELL:
        raise InputError(f"{name}: {n} samples are too few (need >= {4 * MIN_CELL})")
    if not all(np.all(np.isfinite(a)) for a in arrs):
        raise InputError(f"{name}: t, x, v and the force must be finite")
    return arrs[0], arrs[1], arrs[2], arrs[3]


def memory_diagnostic(t: ArrayLike, x: ArrayLike, v: ArrayLike, f_net: ArrayLike, *,
                      noise: tuple[float | None, float | None, float | None] | None = None,
                      baseline: ArrayLike | None = None, grid: int = GRID,
                      others: Sequence[tuple[ArrayLike, ArrayLike, ArrayLike, ArrayLike]] = ()
                      ) -> MemoryDiagnostic:
    """Is the net-force map single-valued; if not, hysteresis or relaxation (module docstring).

    Parameters
    ----------
    t, x, v, f_net : arrays (n,)   [s], [m], [m/s], [N]: a record's states and net force
    noise : (s_f [N], s_x [m], s_v [m/s]) or None   noise std of the channels as they enter
        (None, or a None entry: from the white floor of that channel's spectrum; a derived
        v's floor is its own, so give the measured noise when v was differentiated)
    baseline : array (n,) [N] or None   a memoryless model's force at the samples (the fitted
        surface): the scatter is taken about it plus the cell planes, so that a kink of a
        memoryless law inside a cell (a friction step, a contact corner) is not taken for
        memory; cells whose velocity range holds v = 0 are left out of the scatter for the
        same reason
    grid : int   cells per axis of the scatter test
    others : sequence of (t, x, v, f_net)   records at other drives, for the rate test

    Returns
    -------
    MemoryDiagnostic
    """
    t, x, v, f = _check("memory diagnostic", t, x, v, f_net)
    dt = float(np.median(np.diff(t)))
    given = (None, None, None) if noise is None else tuple(noise)
    sf = _noise(f, dt) if given[0] is None else float(given[0])
    sx = _noise(x, dt) if given[1] is None else float(given[1])
    sv = _noise(v, dt) if given[2] is None else float(given[2])
    fb = f if baseline is None else f - np.asarray(baseline, float)
    res, scatter, expected, cells = _cell_planes(x, v, fb, int(grid), sx, sv, sf,
                                                 None if baseline is None else f)
    ratio = scatter / expected if expected > 0 else math.inf
    single = bool(ratio <= SCATTER_LIMIT)
    f0 = dominant_frequency(t, x)
    fam = _families(t, x, f0)
    cl = _cells(x, v, int(grid))
    shares = {k: _share(res, _deplane(x, v, cl, A)) for k, A in fam.items()}
    if single:
        kind = "none"
    elif shares["hysteresis"] > shares["relaxation"] + KIND_MARGIN:
        kind = "hysteresis"
    elif shares["relaxation"] > shares["hysteresis"] + KIND_MARGIN:
        kind = "relaxation"
    else:
        kind = "undetermined"
    loops = [_loop(t, x, v, f)]
    cross = None
    rate = "undetermined"
    recs = [(t, x, v, f)] + [_check("memory diagnostic (other record)", *o) for o in others]
    loops += [_loop(*r) for r in recs[1:]]
    freqs = [lp.frequency for lp in loops]
    if len(recs) > 1 and max(freqs) > 1.5 * max(min(freqs), 1e-12):
        cross = _cross_record(recs, f0)
        if cross["hysteresis"] > cross["relaxation"] + KIND_MARGIN:
            rate = "rate-independent"
        elif cross["relaxation"] > cross["hysteresis"] + KIND_MARGIN:
            rate = "rate-dependent"
    elif kind == "hysteresis":
        rate = "rate-independent (from the loop's shape; one drive frequency)"
    elif kind == "relaxation":
        rate = "rate-dependent (from the loop's shape; one drive frequency)"
    return MemoryDiagnostic(single, scatter, expected, ratio, {"force": sf, "x": sx, "v": sv},
                            cells, shares["hysteresis"], shares["relaxation"], kind, rate,
                            cross, tuple(loops), f0)


def _cross_record(recs: list[tuple[Array, Array, Array, Array]], f0: float) -> dict[str, float]:
    """Each family plus a linear spring and damper fitted on all records but one, scored on
    the one left out: the share of its linear-fit residual explained, pooled."""
    span = max(float(np.ptp(r[1])) for r in recs)
    out = {}
    for name in ("hysteresis", "relaxation"):
        cols = []
        for t, x, v, _ in recs:
            if name == "hysteresis":
                fam = np.column_stack([play(x, c * span) for c in PLAY_WIDTHS])
            else:
                w = 2.0 * math.pi * max(f0, 1e-6)
                fam = np.column_stack([maxwell_state(t, x, c / w) for c in TAU_FACTORS])
            cols.append(np.column_stack([x, v, np.ones_like(x), fam]))
        base_rss = rss = 0.0
        for i, (_, x, v, f) in enumerate(recs):
            train = [j for j in range(len(recs)) if j != i]
            A = np.vstack([cols[j] for j in train])
            y = np.concatenate([recs[j][3] for j in train])
            coef, *_ = np.linalg.lstsq(A, y, rcond=None)
            e = f - cols[i] @ coef
            B = np.column_stack([x, v, np.ones_like(x)])
            cb, *_ = np.linalg.lstsq(np.vstack([np.column_stack([recs[j][1], recs[j][2],
                                                                 np.ones_like(recs[j][1])])
                                                for j in train]), y, rcond=None)
            eb = f - B @ cb
            rss += float(e @ e)
            base_rss += float(eb @ eb)
        out[name] = max(0.0, 1.0 - rss / base_rss) if base_rss > 0 else 0.0
    return out


# -- fitting a memory law beside a linear term --------------------------------------------------
@dataclass(frozen=True)
class MemoryFit:
    """A memory law fitted beside a linear term by equation error along the measured path.

    Parameters
    ----------
    surface : Surface        ``(Linear(k, c), <law>)`` with std
    law : str                "jenkins" or "maxwell"
    mass : float or None  [kg]   estimated with the joint (None when given)
    mass_std : float  [kg]
    rms : float  [N]         residual rms
    r2 : float
    start : dict             the values read off the map: ``k_reversal`` [N/m] (slope after
        the velocity reversals), ``k_far`` [N/m] (slope far from them), ``dissipation`` [J per
        cycle], and the law's starting parameters
    shape : float            the searched shape parameter (yield width ``fs / k`` [m] or
        relaxation time ``tau`` [s])
    cond : float             condition number of the column-scaled design
    """

    surface: Surface
    law: str
    mass: float | None
    mass_std: float
    rms: float
    r2: float
    start: dict[str, float]
    shape: float
    cond: float = 1.0


def _reversal_slopes(x: Array, f: Array, window: float) -> tuple[float, float]:
    """Slope df/dx just after the velocity reversals (within ``window`` [m] of travel) and far
    from them (beyond 3 windows): the stiffness of the stuck and of the slipping joint.

    A reversal is an extreme of x that the motion then leaves by more than ``window / 4`` (a
    tracker with that hysteresis, so the noise of x makes none)."""
    thr = 0.25 * window
    xs = x.tolist()
    travel = [0.0] * len(xs)
    seg = [0] * len(xs)
    ext, up = xs[0], True
    start = xs[0]
    k = 0
    for i, xi in enumerate(xs):
        if up:
            if xi > ext:
                ext = xi
            elif ext - xi > thr:
                up, start, ext, k = False, ext, xi, k + 1
        else:
            if xi < ext:
                ext = xi
            elif xi - ext > thr:
                up, start, ext, k = True, ext, xi, k + 1
        travel[i] = abs(xi - start)
        seg[i] = k
    tr, sg = np.asarray(travel), np.asarray(seg)
    near = (tr > thr) & (tr < window)
    far = tr > 3.0 * window

    def slope(mask: NDArray[np.bool_]) -> float:
        # pooled within-stretch regression of f on x (each stretch after one reversal): the
        # spread of x along a stretch stands far above its noise, unlike sample increments
        if mask.sum() < 10:
            return float("nan")
        g = sg[mask]
        xm, fm = x[mask], f[mask]
        cnt = np.bincount(g)
        use = cnt[g] >= 3
        if use.sum() < 10:
            return float("nan")
        g, xm, fm = g[use], xm[use], fm[use]
        cnt = np.bincount(g).astype(float)
        cnt[cnt == 0] = 1.0
        xc = xm - (np.bincount(g, xm) / cnt)[g]
        fc = fm - (np.bincount(g, fm) / cnt)[g]
        den = float(xc @ xc)
        return float(xc @ fc) / den if den > 0 else float("nan")

    return slope(near), slope(far)


def _columns(law: str, t: Array, x: Array, shape: float) -> Array:
    return play(x, shape) if law == "jenkins" else maxwell_state(t, x, shape)


def _solve(A: Array, y: Array) -> tuple[Array, float, Array]:
    scale = np.sqrt(np.sum(A * A, axis=0))
    scale[scale == 0] = 1.0
    coef, *_ = np.linalg.lstsq(A / scale, y, rcond=None)
    coef = coef / scale
    r = y - A @ coef
    return coef, float(r @ r), r


def fit_memory(t: ArrayLike, x: ArrayLike, v: ArrayLike, force: ArrayLike, law: str, *,
               a: ArrayLike | None = None, mass: float | None = None,
               rows: NDArray[np.bool_] | None = None) -> MemoryFit:
    """Fit ``Linear(k, c) + law`` (``law`` "jenkins" or "maxwell") to the force along the path.

    The force is the net force ``F - M a`` when ``mass`` is given, else the applied force with
    ``M a`` fitted too (``a`` needed).  The law's force is linear in its stiffness once its
    shape is fixed (Jenkins: the yield width ``d = fs / k``, ``f = k play(x, d)``; Maxwell: the
    relaxation time, ``f = k maxwell_state(x, tau)``), so the shape is searched (a log grid
    around the value the map gives, then a bounded scalar search) with the rest solved by
    linear least squares.  Starts from the map: the slope just after velocity reversals is the
    stuck stiffness ``k_lin + k_law``, the slope far from them ``k_lin`` (a slipping Jenkins
    element adds nothing; a Maxwell element adds its relaxed share), the loop area
    ``E = oint f dx`` per cycle the dissipation (Jenkins: ``E = 4 fs (A - fs / k)``).

    Parameters
    ----------
    t, x, v, force : arrays (n,)  [s], [m], [m/s], [N]
    law : {"jenkins", "maxwell"}
    a : array (n,) [m/s^2] or None   with ``mass`` None
    mass : float or None  [kg]
    rows : bool array (n,) or None   samples fitted (the states run over the whole record)

    Returns
    -------
    MemoryFit
    """
    from scipy.optimize import minimize_scalar

    if law not in ("jenkins", "maxwell"):
        raise InputError(f"fit_memory: law must be 'jenkins' or 'maxwell', got {law!r}")
    t, x, v, y = _check("fit_memory", t, x, v, force)
    if mass is None:
        if a is None:
            raise InputError("fit_memory: without a mass, give a [m/s^2] to fit M a")
        acc = np.asarray(a, float)
        f_est = y
    else:
        acc = None
        f_est = y
    sel = np.ones(x.size, bool) if rows is None else np.asarray(rows, bool)
    # the states low-passed above the band where they carry motion: the noise of x would
    # otherwise wobble the play state below its plateau while slipping (fs biased up) and
    # attenuate the stiffness (errors in variables)
    from joints.effects.library import smooth_states

    x, v, _ = smooth_states(t, x, v)
    span = float(np.ptp(x)) or 1.0
    f0 = dominant_frequency(t, x)
    w = 2.0 * math.pi * max(f0, 1e-6)
    # the map's own numbers: slopes after reversals and far from them, the loop area
    if acc is not None:
        # a rough net force for the slopes: remove M a with the mass of a plain linear fit
        B = np.column_stack([acc, x, v, np.ones_like(x)])
        cb, *_ = np.linalg.lstsq(B, y, rcond=None)
        f_est = y - cb[0] * acc
    k_rev, k_far = _reversal_slopes(x, f_est, 0.02 * span)
    cyc = max(1.0, f0 * float(t[-1] - t[0]))
    # work done on the joint over the record per cycle (a spring's share returns to ~0)
    energy = float(np.sum(0.5 * (f_est[1:] + f_est[:-1]) * np.diff(x))) / cyc
    amp = math.sqrt(2.0) * float(np.std(x))
    start: dict[str, float] = {"k_reversal": k_rev, "k_far": k_far,
                               "dissipation": energy, "frequency": f0, "amplitude": amp}
    k_law0 = k_rev - k_far if math.isfinite(k_rev) and math.isfinite(k_far) and k_rev > k_far \
        else float("nan")
    if law == "jenkins":
        fs0 = abs(energy) / (4.0 * amp) if amp > 0 else float("nan")
        if math.isfinite(k_law0) and k_law0 > 0 and fs0 > 0:
            d0 = fs0 / k_law0
            start.update(k=k_law0, fs=fs0)
        else:
            d0 = 0.05 * span
        d0 = min(max(d0, 1e-4 * span), 0.5 * span)
        grid = d0 * np.geomspace(0.2, 5.0, 15)
    else:
        tau0 = 1.0 / w
        if math.isfinite(k_law0) and k_law0 > 0:
            start.update(k=k_law0)
        grid = tau0 * np.geomspace(0.01, 100.0, 21)

    def design(shape: float) -> Array:
        cols = [x, v, _columns(law, t, x, shape)]
        if acc is not None:
            cols.append(acc)
        return np.column_stack(cols)

    def cost(log_shape: float) -> float:
        A = design(math.exp(log_shape))
        return _solve(A[sel], y[sel])[1]

    costs = [cost(math.log(g)) for g in grid]
    i = int(np.argmin(costs))
    lo, hi = grid[max(i - 1, 0)], grid[min(i + 1, grid.size - 1)]
    if lo < hi:
        res = minimize_scalar(cost, bounds=(math.log(lo), math.log(hi)), method="bounded",
                              options={"xatol": 1e-5})
        shape = math.exp(float(res.x)) if float(res.fun) <= costs[i] else float(grid[i])
    else:
        shape = float(grid[i])
    A = design(shape)
    coef, rss, r = _solve(A[sel], y[sel])
    n, p = int(sel.sum()), A.shape[1] + 1
    s2 = rss / max(n - p, 1)
    cov = np.linalg.pinv(A[sel].T @ A[sel]) * s2
    std = np.sqrt(np.clip(np.diag(cov), 0.0, None))
    k_lin, c_lin, k_law = float(coef[0]), float(coef[1]), float(coef[2])
    if not k_law > 0:
        raise NumericalError(f"fit_memory: the {law} element came out with stiffness "
                             f"{k_law:.4g} N/m (not positive): the record shows no such memory")
    lin = Linear(k=k_lin, c=c_lin, std={"k": float(std[0]), "c": float(std[1])})
    if law == "jenkins":
        term: Term = Jenkins(k=k_law, fs=k_law * shape,
                             std={"k": float(std[2]), "fs": float(std[2]) * shape})
    else:
        term = Maxwell(k=k_law, c=k_law * shape,
                       std={"k": float(std[2]), "c": float(std[2]) * shape})
    m = float(coef[3]) if acc is not None else None
    m_std = float(std[3]) if acc is not None else 0.0
    yy = y[sel] - y[sel].mean()
    r2 = 1.0 - rss / float(yy @ yy) if float(yy @ yy) > 0 else 0.0
    lo_x, hi_x = float(np.min(x)), float(np.max(x))
    lo_v, hi_v = float(np.min(v)), float(np.max(v))
    surf = Surface((lin, term), valid=((lo_x, hi_x), (lo_v, hi_v)))
    As = A[sel] / np.sqrt(np.sum(A[sel] ** 2, axis=0))
    cond = float(np.linalg.cond(As))
    return MemoryFit(surf, law, m, m_std, math.sqrt(rss / max(n, 1)), r2, start, shape, cond)


def memory_force(surface: Surface, t: ArrayLike, x: ArrayLike, v: ArrayLike) -> Array:
    """Force [N] of a surface with memory laws along the measured path (memoryless terms at
    the state, ``jenkins`` / ``maxwell`` along the path from rest)."""
    xs, vs = np.asarray(x, float), np.asarray(v, float)
    out = np.zeros(xs.shape)
    for term in surface.terms:
        out = out + (path_force(term, t, xs) if term.N_STATES else term.force(xs, vs))
    return out


# -- held-out comparison for --terms auto -------------------------------------------------------
@dataclass(frozen=True)
class MemoryChoice:
    """What :func:`compare_memory` found: held-out rms [N] per model and the winner."""

    scores: dict[str, float]
    winner: str
    fit: MemoryFit | None
    explanation: str

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready."""
        return {"heldout_rms": dict(self.scores), "winner": self.winner,
                "explanation": self.explanation}


def compare_memory(t: ArrayLike, x: ArrayLike, v: ArrayLike, force: ArrayLike,
                   memoryless_rms: float, *, a: ArrayLike | None = None,
                   mass: float | None = None, laws: Sequence[str] = ("jenkins", "maxwell"),
                   n_folds: int = 4, min_improvement: float = 0.01) -> MemoryChoice:
    """Score ``linear + law`` for each memory law on held-out contiguous time blocks (fitted
    on all blocks but one, scored on the one left out) against the memoryless model's held-out
    rms ``memoryless_rms`` [N]; the best wins when it cuts that rms by ``min_improvement``.

    The states run along the whole record (a block's state carries its history in), only the
    fitted rows change.  Returns the winner ("memoryless" or the law) and its fit on every
    sample.
    """
    t, x, v, y = _check("compare_memory", t, x, v, force)
    n = x.size
    edges = np.linspace(0, n, n_folds + 1).astype(int)
    scores: dict[str, float] = {"memoryless": float(memoryless_rms)}
    fits: dict[str, MemoryFit] = {}
    for law in laws:
        rss = 0.0
        cnt = 0
        ok = True
        for k in range(n_folds):
            test = np.zeros(n, bool)
            test[edges[k]:edges[k + 1]] = True
            try:
                mf = fit_memory(t, x, v, y, law, a=a, mass=mass, rows=~test)
            except (NumericalError, InputError):
                ok = False
                break
            pred = memory_force(mf.surface, t, x, v)
            if mf.mass is not None:
                assert a is not None
                pred = pred + mf.mass * np.asarray(a, float)
            e = (y - pred)[test]
            rss += float(e @ e)
            cnt += int(test.sum())
        scores[law] = math.sqrt(rss / cnt) if ok and cnt else math.inf
        if ok:
            try:
                fits[law] = fit_memory(t, x, v, y, law, a=a, mass=mass)
            except (NumericalError, InputError):
                scores[law] = math.inf
    best = min((lw for lw in laws), key=lambda lw: scores[lw])
    if scores[best] < (1.0 - min_improvement) * scores["memoryless"] and best in fits:
        winner = best
        expl = (f"memory: linear + {best} (held-out rms {scores[best]:.4g} N) beats the "
                f"memoryless model ({scores['memoryless']:.4g} N)"
                + "".join(f", linear + {lw} {scores[lw]:.4g} N" for lw in laws if lw != best))
    else:
        winner = "memoryless"
        expl = (f"memory: no memory law cuts the memoryless model's held-out rms "
                f"({scores['memoryless']:.4g} N) by {min_improvement:.0%}"
                + "".join(f"; linear + {lw} {scores[lw]:.4g} N" for lw in laws))
    return MemoryChoice(scores, winner, fits.get(winner), expl)


# -- the pipeline's use -------------------------------------------------------------------------
#: memory laws :func:`fit_memory` fits beside a linear term
FITTED_LAWS = ("jenkins", "maxwell")


def given_memory_law(terms: Any) -> tuple[str | None, Any]:
    """Split a memory law off a list of term types given by the user.

    Returns ``(law or None, the other terms)``.  Fitted along the path: ``linear`` plus one of
    :data:`FITTED_LAWS`; any other memory law, or more than one, or other terms beside it, is
    an :class:`InputError` (those are fitted by the simulation-error refinement, starting from
    a joint file that holds them).
    """
    if isinstance(terms, str):
        return None, terms
    names = [t if isinstance(t, str) else getattr(t, "type", None) for t in terms]
    from joints.laws.base import TERM_TYPES

    mem = [n for n in names if isinstance(n, str) and n in TERM_TYPES and TERM_TYPES[n].N_STATES]
    if not mem:
        return None, terms
    if len(mem) > 1 or mem[0] not in FITTED_LAWS or any(
            n not in ("linear", mem[0]) for n in names):
        raise InputError(f"terms {', '.join(str(n) for n in names)}: a memory law is fitted "
                         f"from a record as 'linear,<law>' with <law> one of "
                         f"{', '.join(FITTED_LAWS)}; other memory laws and combinations are "
                         "refined from a joint file that holds them (forcestate refine)")
    return mem[0], ["linear"]


def as_surface_fit(mf: MemoryFit, force: ArrayLike) -> Any:
    """A :class:`joints.identify.fit.SurfaceFit` of a :class:`MemoryFit` (the pipeline's form)."""
    from joints.identify.fit import SurfaceFit
    from joints.io.jointfile import TestMass

    names, vals, sds = [], [], []
    for term in mf.surface.terms:
        for p in term.PARAMS:
            names.append(f"{term.type}.{p}")
            vals.append(getattr(term, p))
            sds.append(float(term.std.get(p, 0.0)))
    if mf.mass is not None:
        names.append("mass")
        vals.append(mf.mass)
        sds.append(mf.mass_std)
    return SurfaceFit(mf.surface, TestMass(mf.mass, mf.mass_std) if mf.mass is not None else None,
                      tuple(names), np.array(vals), np.diag(np.square(sds)), mf.rms, mf.r2,
                      int(np.asarray(force).size), mf.cond, True,
                      f"linear + {mf.law} fitted along the measured path (equation error; "
                      f"shape {mf.shape:.4g} searched, the rest linear least squares)",
                      std_method="iid", method="path")


def describe_fit(mf: MemoryFit) -> str:
    """One line: the fitted terms and the map's starting values."""
    terms = ", ".join(f"{t.type}(" + ", ".join(f"{p}={getattr(t, p):.5g}" for p in t.PARAMS) + ")"
                      for t in mf.surface.terms)
    st = mf.start
    start = (f"from the map: slope after reversals {st['k_reversal']:.4g} N/m, far from them "
             f"{st['k_far']:.4g} N/m, loop area {st['dissipation']:.3g} J per cycle")
    return f"{terms}; rms {mf.rms:.4g} N; {start}"
