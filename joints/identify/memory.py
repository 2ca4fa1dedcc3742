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

:func:`fit_memory` then fits a memory law (jenkins, maxwell, iwan or bouc_wen) beside a
linear term by equation error along the measured path, starting from the map (the slope after
velocity reversals gives the stiffness, the loop area the dissipation, the growth of the loop
area with the loop amplitude Iwan's exponent); :func:`compare_memory` scores the memoryless
model and the memory candidates on held-out time blocks for ``--terms auto`` (the simpler
law unless a richer one is clearly better).  The simulation-error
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
from joints.laws.memory import IWAN_ELEMENTS, IWAN_PHI_MIN, BoucWen, Iwan, Jenkins, Maxwell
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
#: the diagnostic's sample budget: a longer record is decimated to about this many samples
#: (every k-th), keeping at least MIN_PER_CYCLE samples per period of the highest frequency of
#: its motion (where 99.9 % of the displacement's power lies), so that its loops, cells and
#: history states are those of the whole record (a reversal is then caught within
#: pi^2 / (2 * 50^2) = 0.2 % of the amplitude, under the narrowest play width's 1 %); the
#: noise levels come from every sample
MAX_SAMPLES = 400_000
MIN_PER_CYCLE = 50
#: the memory kinds and the laws fitted for them
KIND_LAWS = {"hysteresis": "jenkins", "relaxation": "maxwell"}
LAW_KIND = {"jenkins": "hysteresis", "iwan": "hysteresis", "bouc_wen": "hysteresis",
            "maxwell": "relaxation"}


# -- history states from the measured displacement ---------------------------------------------
def plays(x: ArrayLike, widths: ArrayLike) -> Array:
    """Play operators of half-widths ``widths`` [m] (K,) on ``x`` [m] (n,), from rest at
    ``x[0]``: shape (n, K), column ``j`` equal to ``play(x, widths[j])``.

    The play ``p = x - c`` follows the centre ``c[n] = clip(c[n-1], x[n] - d, x[n] + d)``, a
    chain of clamps.  Clamps compose to clamps (``clip(clip(c, l1, h1), l2, h2) = clip(c,
    clip(l1, l2, h2), clip(h1, l2, h2))``, an associative rule), so every prefix of the chain
    is formed by a parallel prefix scan in ``log2(n)`` array steps: exact (only min and max of
    the samples' ``x -+ d``) and vectorised over samples and widths.  A width <= 0 gives 0.
    """
    xs = np.asarray(x, float)
    d = np.atleast_1d(np.asarray(widths, float))
    out = np.zeros((xs.size, d.size))
    if xs.size < 2:
        return out
    dd = np.where(d > 0, d, 0.0)
    lo = xs[1:, None] - dd
    hi = xs[1:, None] + dd
    # two buffers in turn: each step reads one pair and writes the other (no temporaries)
    lo_b, hi_b = np.empty_like(lo), np.empty_like(hi)
    s = 1
    m = lo.shape[0]
    while s < m:
        l2, h2 = lo[s:], hi[s:]
        lo_b[:s], hi_b[:s] = lo[:s], hi[:s]
        np.minimum(np.maximum(lo[:-s], l2, out=lo_b[s:]), h2, out=lo_b[s:])
        np.minimum(np.maximum(hi[:-s], l2, out=hi_b[s:]), h2, out=hi_b[s:])
        lo, lo_b, hi, hi_b = lo_b, lo, hi_b, hi
        s *= 2
    c = np.minimum(np.maximum(xs[0], lo), hi)
    out[1:] = np.clip(xs[1:, None] - c, -dd, dd)
    out[:, d <= 0] = 0.0
    return out


def play(x: ArrayLike, d: float) -> Array:
    """Play (backlash) operator of half-width ``d`` [m] on ``x`` [m], from rest at ``x[0]``.

    ``p[n+1] = clip(p[n] + x[n+1] - x[n], -d, d)``: the spring elongation of a Jenkins element
    of yield displacement ``d = fs / k`` (its force is ``k p``), exact for any path through the
    samples that is monotone between them (computed by :func:`plays`).  Built from x, not v
    (as the Maxwell state of :mod:`joints.effects.library`): it carries x's own noise.
    """
    xs = np.asarray(x, float)
    if not d > 0:
        return np.zeros_like(xs)
    return plays(xs, [float(d)])[:, 0]


def maxwell_state(t: ArrayLike, x: ArrayLike, tau: float) -> Array:
    """Spring elongation [m] of a Maxwell element of relaxation time ``tau`` [s] along ``x(t)``,
    relaxed at ``t[0]`` (``dz/dt = v - z / tau``, exact for x linear between samples)."""
    from joints.effects.library import _maxwell_state

    return _maxwell_state(np.asarray(t, float), np.asarray(x, float), float(tau))


def iwan_cells(phi_max: float, chi: float) -> tuple[Array, Array]:
    """Yield displacements [m] and stiffness shares of the continuous part of the discretised
    Iwan law (the cells of :func:`joints.laws.memory.iwan_elements`): element ``i`` has
    stiffness ``K_c w_i`` and slip force ``K_c w_i d_i``, with ``K_c = sum`` of the continuous
    stiffnesses.  Both depend on ``phi_max`` and ``chi`` only (``d`` scales with ``phi_max``)."""
    m = IWAN_ELEMENTS - 1
    edges = np.concatenate([[0.0], np.geomspace(IWAN_PHI_MIN, 1.0, m)])
    a, b = edges[:-1], edges[1:]
    k = (b ** (chi + 1.0) - a ** (chi + 1.0)) / (chi + 1.0)
    f = (b ** (chi + 2.0) - a ** (chi + 2.0)) / (chi + 2.0)
    return phi_max * f / k, k / float(np.sum(k))


def iwan_columns(x: ArrayLike, phi_max: float, chi: float) -> Array:
    """The two columns of an Iwan law along ``x`` [m] from rest, (n, 2): the continuous part
    per unit of its stiffness ``K_c`` [m] and the Dirac part per unit of its stiffness ``S``
    [m] (a play of half-width ``phi_max``).  The law's force is ``K_c col0 + S col1``."""
    d, w = iwan_cells(phi_max, chi)
    P = plays(x, np.append(d, phi_max))
    return np.column_stack([P[:, :-1] @ w, P[:, -1]])


def iwan_from_stiffness(k_c: float, s: float, phi_max: float, chi: float) -> dict[str, float]:
    """Segalman's parameters ``fs`` [N], ``kt`` [N/m], ``chi``, ``beta`` of an Iwan law with
    continuous stiffness ``k_c`` [N/m], Dirac stiffness ``s`` [N/m] and ``phi_max`` [m]
    (``kt = k_c + s``, ``beta = s / k_c``, ``fs = sum`` of the elements' slip forces)."""
    d, w = iwan_cells(phi_max, chi)
    return {"fs": float(k_c * (w @ d) + s * phi_max), "kt": float(k_c + s), "chi": float(chi),
            "beta": float(s / k_c) if k_c > 0 else math.inf}


def bouc_wen_paths(x: ArrayLike, a1: ArrayLike, a2: ArrayLike, nu: ArrayLike) -> Array:
    """Normalised Bouc-Wen states ``w`` [m] along ``x`` [m] from rest, for K parameter sets.

    Rate-independent: ``dw/dx = 1 - (a1 sign(dx w) + a2) |w|^nu`` (the law with ``z = alpha
    w``, ``a1 = beta gamma alpha^(nu-1)``, ``a2 = beta delta alpha^(nu-1)`` [m^-nu]), one RK4
    step in ``x`` per sample interval (the sign of ``dx`` is the interval's), for each of the
    parameter sets (arrays (K,), or scalars); returns (n, K).  One python step per sample
    (~4 us): pass a decimated path (:func:`skeleton`) where speed matters.
    """
    xs = np.asarray(x, float)
    g1, g2, nn = np.broadcast_arrays(*(np.atleast_1d(np.asarray(q, float)) for q in (a1, a2, nu)))
    out = np.zeros((xs.size, g1.size))
    dxs = np.diff(xs).tolist()
    big = 1e6 * (float(np.ptp(xs)) + 1e-300)
    # plain floats per parameter set: ~10x faster than numpy on a handful of sets
    for k in range(g1.size):
        p1, p2, e = float(g1[k]), float(g2[k]), float(nn[k])
        w = 0.0
        col = [0.0] * xs.size
        for i, h in enumerate(dxs, start=1):
            if h > 0.0:
                q1 = p1
            elif h < 0.0:
                q1 = -p1
            else:
                col[i] = w
                continue
            # dw/dx = 1 - (q1 sign(w) + p2) |w|^e, one RK4 step of length h
            r1 = 1.0 - (q1 if w > 0 else -q1 if w < 0 else 0.0) * abs(w) ** e - p2 * abs(w) ** e
            u = w + 0.5 * h * r1
            r2 = 1.0 - ((q1 if u > 0 else -q1 if u < 0 else 0.0) + p2) * abs(u) ** e
            u = w + 0.5 * h * r2
            r3 = 1.0 - ((q1 if u > 0 else -q1 if u < 0 else 0.0) + p2) * abs(u) ** e
            u = w + h * r3
            r4 = 1.0 - ((q1 if u > 0 else -q1 if u < 0 else 0.0) + p2) * abs(u) ** e
            w = w + h / 6.0 * (r1 + 2.0 * (r2 + r3) + r4)
            if not -big < w < big:
                # a law that does not saturate along this path: held at a bound (its residual
                # then tells the search away)
                w = big if w > 0 else -big
            col[i] = w
        out[:, k] = col
    return out


def skeleton(x: ArrayLike, step: int) -> NDArray[np.intp]:
    """Indices of every ``step``-th sample of ``x`` plus each local extreme and the last: a
    decimated path on which a rate-independent law's states at the kept samples are those of
    the full path (exact for plays; monotone between kept samples)."""
    xs = np.asarray(x, float)
    n = xs.size
    if step <= 1 or n < 3:
        return np.arange(n)
    dx = np.diff(xs)
    ext = np.flatnonzero(dx[:-1] * dx[1:] < 0) + 1
    return np.unique(np.concatenate([np.arange(0, n, step), ext, [n - 1]]))


def path_force(term: Term, t: ArrayLike, x: ArrayLike) -> Array:
    """Force [N] of a memory term along the measured path ``x(t)`` from rest.

    Jenkins: ``k play(x, fs / k)`` clipped to ``fs``; Maxwell: ``k maxwell_state(t, x, c / k)``;
    Iwan: the sum of its elements' ``k_i play(x, f_i / k_i)``; Bouc-Wen: ``alpha w`` with
    :func:`bouc_wen_paths`.  (All agree with integrating the law's own ``state_rate``;
    ``tests/test_memory_ident.py``.)
    """
    if isinstance(term, Jenkins):
        if term.k <= 0 or term.fs <= 0:
            return np.zeros(np.asarray(x).shape)
        return term.k * play(x, term.fs / term.k)
    if isinstance(term, Maxwell):
        if term.k <= 0 or term.c <= 0:
            return np.zeros(np.asarray(x).shape)
        return term.k * maxwell_state(t, x, term.tau)
    if isinstance(term, Iwan):
        k, f = term.elements()
        use = k > 0
        if not np.any(use):
            return np.zeros(np.asarray(x).shape)
        return plays(x, f[use] / k[use]) @ k[use]
    if isinstance(term, BoucWen):
        al = term.alpha
        if al <= 0:
            return np.zeros(np.asarray(x).shape)
        sc = term.beta * al ** (term.nu - 1.0)
        return al * bouc_wen_paths(x, sc * term.gamma, sc * term.delta, term.nu)[:, 0]
    raise InputError(f"path_force: {term.type} is not fitted along the path here "
                     f"({', '.join(FITTED_LAWS)} are)")


def dominant_frequency(t: Array, x: Array) -> float:
    """Frequency [Hz] of the largest peak of x's spectrum (above the record's lowest bin)."""
    return motion_band(t, x)[0]


def _hann_in_place(y: Array, block: int = 1 << 20) -> None:
    """``y *= np.hanning(y.size)``, the window formed block by block
    (:func:`joints.measure.channels.hann_chunk`): no record-length window."""
    from joints.measure.channels import hann_chunk

    for i0 in range(0, y.size, block):
        i1 = min(i0 + block, y.size)
        y[i0:i1] *= hann_chunk(i0, i1, y.size)


def motion_band(t: Array, x: Array, dt: float | None = None) -> tuple[float, float]:
    """(dominant frequency, band edge) [Hz] of x: the spectrum's largest peak above the
    lowest bins, and the frequency below which 99.9 % of its power lies (``dt`` [s]: the
    sample interval, when the caller has it: else the median of ``diff(t)``)."""
    from scipy import fft as sfft

    dt = float(np.median(np.diff(t))) if dt is None else float(dt)
    # zero-padded to a fast length (a record's own length may have a large prime factor)
    n_fft = sfft.next_fast_len(x.size, real=True)
    # (x - mean) * Hann window, formed in the zero-padded buffer itself (the window in
    # blocks), and the spectrum's magnitude once the complex one is gone: at 10^7 samples
    # this held four record-length temporaries at once, now two
    buf = np.zeros(n_fft)
    np.subtract(x, x.mean(), out=buf[:x.size])
    _hann_in_place(buf[:x.size])
    Z = sfft.rfft(buf, overwrite_x=True)
    del buf
    X = np.abs(Z)
    del Z
    f = np.fft.rfftfreq(n_fft, dt)
    if X.size <= 2:
        return 0.0, 0.0
    X[:2] = 0.0
    p = np.cumsum(X * X)
    edge = float(f[min(int(np.searchsorted(p, 0.999 * p[-1])), f.size - 1)])
    return float(f[int(np.argmax(X))]), edge


def decimation(t: Array, x: Array, dt: float | None = None) -> int:
    """Every how many samples the diagnostic takes (1 up to :data:`MAX_SAMPLES`; ``dt`` [s]
    as :func:`motion_band` takes it)."""
    k = -(-x.size // MAX_SAMPLES)
    if k <= 1:
        return 1
    dt = float(np.median(np.diff(t))) if dt is None else float(dt)
    edge = motion_band(t, x, dt)[1]
    keep = int(1.0 / (MIN_PER_CYCLE * edge * dt)) if edge > 0 else k
    return max(1, min(k, keep))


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
    stride : int             every how many samples of the record the test took
        (:data:`MAX_SAMPLES`)
    n_samples : int          the record's samples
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
    stride: int = 1
    n_samples: int = 0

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
               f"{SCATTER_LIMIT:g}; {self.cells} cells"
               + (f"; 1 sample in {self.stride} of {self.n_samples:,}" if self.stride > 1
                  else "") + ")",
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
                "stride": self.stride, "n_samples": self.n_samples,
                "loops": [lp.to_dict() for lp in self.loops], "warning": self.warning}


def _cell_index(x: Array, v: Array, grid: int) -> NDArray[np.intp]:
    """The map cell of every sample, ``ix * grid + iv`` on a grid x grid over the record."""
    ix = np.clip(((x - x.min()) / (np.ptp(x) or 1.0) * grid).astype(int), 0, grid - 1)
    iv = np.clip(((v - v.min()) / (np.ptp(v) or 1.0) * grid).astype(int), 0, grid - 1)
    return np.asarray(ix * grid + iv, dtype=np.intp)


def _planes(cell: NDArray[np.intp], nc: int, x: Array, v: Array, Y: Array
            ) -> tuple[Array, Array, Array, Array]:
    """Local plane in (x, v) per cell of each column of ``Y`` (n, K): residuals (n, K), the
    slopes (nc, K) on x and on v, and the cells' counts (nc,).

    Every cell at once from its centred sums (two passes: the cell means, then the moments
    about them); a cell whose x and v are nearly collinear (its 2 x 2 moment matrix singular
    to 1e-10) by least squares (minimum norm, as ``lstsq``)."""
    cnt = np.bincount(cell, minlength=nc).astype(float)
    safe = np.maximum(cnt, 1.0)

    def csum(w: Array) -> Array:
        return np.asarray(np.bincount(cell, weights=w, minlength=nc), dtype=float)

    xc = x - (csum(x) / safe)[cell]
    vc = v - (csum(v) / safe)[cell]
    sxx, sxv, svv = csum(xc * xc), csum(xc * vc), csum(vc * vc)
    det = sxx * svv - sxv * sxv
    ok = det > 1e-10 * sxx * svv
    det_safe = np.where(ok, det, 1.0)
    res = np.empty_like(Y)
    b1 = np.zeros((nc, Y.shape[1]))
    b2 = np.zeros((nc, Y.shape[1]))
    bad = np.flatnonzero((cnt >= 3) & ~ok)
    for j in range(Y.shape[1]):
        yc = Y[:, j] - (csum(Y[:, j]) / safe)[cell]
        sxy, svy = csum(xc * yc), csum(vc * yc)
        b1[:, j] = np.where(ok, (svv * sxy - sxv * svy) / det_safe, 0.0)
        b2[:, j] = np.where(ok, (sxx * svy - sxv * sxy) / det_safe, 0.0)
        for c in bad:
            idx = np.flatnonzero(cell == c)
            b1[c, j], b2[c, j] = np.linalg.lstsq(np.column_stack([xc[idx], vc[idx]]), yc[idx],
                                                 rcond=None)[0]
        res[:, j] = yc - b1[cell, j] * xc - b2[cell, j] * vc
    return res, b1, b2, cnt


def _deplane(x: Array, v: Array, grid: int, Y: Array) -> Array:
    """Columns of ``Y`` minus their local plane in (x, v) per cell (0 outside the cells of
    >= MIN_CELL samples): the part of each that no memoryless map holds."""
    cell = _cell_index(x, v, grid)
    res, _, _, cnt = _planes(cell, grid * grid, x, v, Y)
    res[cnt[cell] < MIN_CELL] = 0.0
    return res


def _cell_planes(x: Array, v: Array, f: Array, grid: int, sx: float, sv: float, sf: float,
                 f_all: Array | None = None) -> tuple[Array, float, float, int]:
    """Residual of a local plane per cell, the pooled rms and what noise leaves (with the
    slopes of the whole force ``f_all`` when ``f`` is a residual about a baseline: the noise
    of x and v enters through the baseline too)."""
    cell = _cell_index(x, v, grid)
    nc = grid * grid
    Y = f[:, None] if f_all is None else np.column_stack([f, f_all])
    res2, b1, b2, cnt = _planes(cell, nc, x, v, Y)
    res = res2[:, 0]
    a1, a2 = b1[:, -1], b2[:, -1]
    big = cnt >= MIN_CELL
    res[~big[cell]] = 0.0
    # a friction step at v = 0 is memoryless but no plane: out of the scatter test
    neg = np.bincount(cell, weights=(v < 0.0).astype(float), minlength=nc)
    pos = np.bincount(cell, weights=(v > 0.0).astype(float), minlength=nc)
    scored = big & ~((neg > 0) & (pos > 0))
    k = cnt - 3.0
    dof = float(np.sum(k[scored]))
    if not scored.any() or dof <= 0:
        raise NumericalError("memory diagnostic: no map cell holds enough samples")
    rss = float(np.sum(np.bincount(cell, weights=res * res, minlength=nc)[scored]))
    exp = float(np.sum((k * (sf**2 + (a1 * sx) ** 2 + (a2 * sv) ** 2))[scored]))
    return res, math.sqrt(rss / dof), math.sqrt(exp / dof), int(np.count_nonzero(scored))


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
    n_all = x.size
    if baseline is not None and np.shape(baseline) != (n_all,):
        raise InputError(f"memory diagnostic: baseline must have the samples' shape "
                         f"({n_all},), got {np.shape(baseline)}")
    d = np.diff(t)
    dt = float(np.median(d, overwrite_input=True))   # (the differences are not kept)
    del d
    given = (None, None, None) if noise is None else tuple(noise)
    sf = _noise(f, dt) if given[0] is None else float(given[0])
    sx = _noise(x, dt) if given[1] is None else float(given[1])
    sv = _noise(v, dt) if given[2] is None else float(given[2])
    step = decimation(t, x, dt)
    if step > 1:   # the noise levels above are the whole record's
        t, x, v, f = t[::step], x[::step], v[::step], f[::step]
    # formed on the samples taken only (at 10^7 samples, 8 bytes a sample less)
    fb = f if baseline is None else f - np.asarray(baseline, float)[::step]
    res, scatter, expected, cells = _cell_planes(x, v, fb, int(grid), sx, sv, sf,
                                                 None if baseline is None else f)
    ratio = scatter / expected if expected > 0 else math.inf
    single = bool(ratio <= SCATTER_LIMIT)
    f0 = dominant_frequency(t, x)
    fam = _families(t, x, f0)
    shares = {k: _share(res, _deplane(x, v, int(grid), A)) for k, A in fam.items()}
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
    recs = [(t, x, v, f)]
    for o in others:
        ro = _check("memory diagnostic (other record)", *o)
        k = decimation(ro[0], ro[1])
        recs.append((ro[0][::k], ro[1][::k], ro[2][::k], ro[3][::k]) if k > 1 else ro)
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
                            cross, tuple(loops), f0, step, n_all)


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
    law : str                one of :data:`FITTED_LAWS`
    mass : float or None  [kg]   estimated with the joint (None when given)
    mass_std : float  [kg]
    rms : float  [N]         residual rms
    r2 : float
    start : dict             the values read off the map: ``k_reversal`` [N/m] (slope after
        the velocity reversals), ``k_far`` [N/m] (slope far from them), ``dissipation`` [J per
        cycle], and the law's starting parameters
    shape : float or tuple   the searched shape parameter (yield width ``fs / k`` [m] or
        relaxation time ``tau`` [s]; Iwan: ``(phi_max [m], chi)``; Bouc-Wen: ``(s1, s2,
        log nu)``)
    cond : float             condition number of the column-scaled design
    """

    surface: Surface
    law: str
    mass: float | None
    mass_std: float
    rms: float
    r2: float
    start: dict[str, float]
    shape: Any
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


def _solve_nonneg(A: Array, y: Array, nonneg: Sequence[int]) -> tuple[Array, float, Array]:
    """:func:`_solve` with the coefficients of columns ``nonneg`` held >= 0: a column whose
    coefficient comes out negative is dropped (its coefficient 0) and the rest solved again
    (exact for one such column; the cost stays continuous where it crosses 0)."""
    coef, rss, r = _solve(A, y)
    neg = [j for j in nonneg if coef[j] < 0]
    if not neg:
        return coef, rss, r
    keep = [j for j in range(A.shape[1]) if j not in neg]
    c2, rss, r = _solve(A[:, keep], y)
    coef = np.zeros(A.shape[1])
    coef[keep] = c2
    return coef, rss, r


def fit_memory(t: ArrayLike, x: ArrayLike, v: ArrayLike, force: ArrayLike, law: str, *,
               a: ArrayLike | None = None, mass: float | None = None,
               rows: NDArray[np.bool_] | None = None, shape: Any = None,
               errors: bool = True) -> MemoryFit:
    """Fit ``Linear(k, c) + law`` to the force along the path (``law`` one of
    :data:`FITTED_LAWS`).

    The force is the net force ``F - M a`` when ``mass`` is given, else the applied force with
    ``M a`` fitted too (``a`` needed).  The law's force is linear in its stiffness once its
    shape is fixed (Jenkins: the yield width ``d = fs / k``, ``f = k play(x, d)``; Maxwell: the
    relaxation time, ``f = k maxwell_state(x, tau)``), so the shape is searched (a log grid
    around the value the map gives, then a bounded scalar search) with the rest solved by
    linear least squares.  Starts from the map: the slope just after velocity reversals is the
    stuck stiffness ``k_lin + k_law``, the slope far from them ``k_lin`` (a slipping Jenkins
    element adds nothing; a Maxwell element adds its relaxed share), the loop area
    ``E = oint f dx`` per cycle the dissipation (Jenkins: ``E = 4 fs (A - fs / k)``).

    ``iwan`` and ``bouc_wen`` have more than one shape parameter (:func:`_fit_iwan`,
    :func:`_fit_bouc_wen`): their force is linear in one or two stiffnesses once the shape is
    fixed, the shape is searched by variable projection (a small grid around the map's values,
    then bounded Gauss-Newton on a decimated path, :func:`skeleton`), and the standard errors
    come from the Jacobian of the whole model (shape included) at the solution, taken to the
    law's own parameters by the delta method.

    Parameters
    ----------
    t, x, v, force : arrays (n,)  [s], [m], [m/s], [N]
    law : {"jenkins", "maxwell", "iwan", "bouc_wen"}
    a : array (n,) [m/s^2] or None   with ``mass`` None
    mass : float or None  [kg]
    rows : bool array (n,) or None   samples fitted (the states run over the whole record)
    shape : tuple or None   start of the shape search of iwan / bouc_wen (the ``shape`` of an
        earlier fit; skips the grid)
    errors : bool   compute the standard errors of iwan / bouc_wen (False: 0, faster)

    Returns
    -------
    MemoryFit
    """
    from scipy.optimize import minimize_scalar

    if law not in FITTED_LAWS:
        raise InputError(f"fit_memory: law must be one of {', '.join(FITTED_LAWS)}, "
                         f"got {law!r}")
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
    if law in ("iwan", "bouc_wen"):
        fitter = _fit_iwan if law == "iwan" else _fit_bouc_wen
        return fitter(t, x, v, y, acc, sel, start, k_law0, f_est, shape, errors)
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


# -- laws with several shape parameters: Iwan and Bouc-Wen --------------------------------------
#: samples per dominant cycle kept on the decimated path of the shape search
SEARCH_SAMPLES_PER_CYCLE = 60
#: bounds of the Iwan exponent chi searched (Segalman's bolted joints: -1 < chi <= 0)
IWAN_CHI_BOUNDS = (-0.95, 1.5)
#: bounds of the Bouc-Wen exponent nu searched
BW_NU_BOUNDS = (0.2, 8.0)
#: relative forward-difference step of the shape Jacobians: a play is piecewise linear in its
#: width, and steps of 1e-5 see its kinks (the search stalled 1.4 % off in phi_max on a
#: synthetic Iwan record; 1e-3 reaches the minimum)
FD_STEP = 1e-3
#: evaluations of a shape search started from an earlier fit (a held-out block's refit)
WARM_BUDGET = 40


def loop_scaling(x: Array, f: Array, window: float) -> tuple[float, int]:
    """Exponent ``p`` of the loop area against the loop amplitude, ``E ~ A^p``, over the
    record's cycles (maximum to maximum of x, a reversal taken where x leaves an extreme by
    ``window / 4`` [m]), fitted on the smaller half of the cycles (microslip: an Iwan joint's
    ``p = 3 + chi``; a Jenkins element below slip: no area; a viscous loop: 2).

    Returns ``(p, cycles used)``; ``(nan, 0)`` with fewer than 4 cycles of positive area.
    """
    thr = 0.25 * window
    xs = x.tolist()
    maxima: list[int] = []
    ext_i, up = 0, True
    for i, xi in enumerate(xs):
        if up:
            if xi > xs[ext_i]:
                ext_i = i
            elif xs[ext_i] - xi > thr:
                maxima.append(ext_i)
                up, ext_i = False, i
        else:
            if xi < xs[ext_i]:
                ext_i = i
            elif xi - xs[ext_i] > thr:
                up, ext_i = True, i
    amps, energies = [], []
    for a, b in zip(maxima[:-1], maxima[1:], strict=False):
        seg = slice(a, b + 1)
        amps.append(0.5 * float(np.ptp(x[seg])))
        fx, xx = f[seg], x[seg]
        # the area of the loop closed by the chord from its end back to its start (a spring's
        # share over a cycle whose end maximum differs from its start cancels)
        energies.append(float(np.sum(0.5 * (fx[1:] + fx[:-1]) * np.diff(xx)))
                        + 0.5 * float(fx[0] + fx[-1]) * float(xx[0] - xx[-1]))
    A, E = np.asarray(amps), np.asarray(energies)
    ok = (E > 0) & (A > 0)
    A, E = A[ok], E[ok]
    if A.size < 8:
        return float("nan"), 0
    small = A <= np.median(A)
    if small.sum() < 4:
        return float("nan"), 0
    p = np.polyfit(np.log(A[small]), np.log(E[small]), 1)[0]
    return float(p), int(small.sum())


def _varpro(cols: Any, grid: Array, lo: Array, hi: Array, x: Array, v: Array, y: Array,
            acc: Array | None, sel: NDArray[np.bool_], step: int,
            simplex: Array | None = None, budget: int = 200,
            nonneg: Sequence[int] = ()) -> Array:
    """The shape ``theta`` minimising the residual of ``[x, v, cols(theta), (a)]`` solved by
    linear least squares: the best of ``grid`` (K, p), then bounded Gauss-Newton
    (``scipy.optimize.least_squares``, forward-difference Jacobian formed in one batch of
    ``cols``), on the decimated path ``skeleton(x, step)``; or, with ``simplex`` (the edge
    lengths of a first simplex, (p,)), Nelder-Mead on the residual sum of squares (for a
    residual that is rough on small scales, as plays are in their widths).
    ``cols(x, thetas)`` returns one (n, q) block per row of ``thetas``; ``budget``: the most
    evaluations of the residual (a warm start needs few); ``nonneg``: design columns whose
    coefficients are held >= 0 (:func:`_solve_nonneg`)."""
    from scipy.optimize import least_squares, minimize

    idx = skeleton(x, step)
    m = sel[idx]
    xs, ys = x[idx], y[idx][m]
    base = [x[idx], v[idx]]
    tail = [acc[idx]] if acc is not None else []
    big = 1e3 * (float(np.std(ys)) + 1e-300)

    def resid(thetas: Array) -> list[Array]:
        out = []
        for blk in cols(xs, thetas):
            A = np.column_stack(base + [blk] + tail)[m]
            if not np.all(np.isfinite(A)):
                out.append(np.full(ys.size, big))
                continue
            r = _solve_nonneg(A, ys, nonneg)[2]
            out.append(np.where(np.isfinite(r), r, big))
        return out

    costs = [float(r @ r) for r in resid(grid)]
    th0 = np.clip(grid[int(np.argmin(costs))], lo, hi)
    if simplex is not None:
        sim = np.vstack([th0, th0[None, :] + np.diag(simplex)])
        res_nm = minimize(lambda th: float(np.sum(resid(th[None, :])[0] ** 2)), th0,
                          method="Nelder-Mead", bounds=list(zip(lo, hi, strict=True)),
                          options={"initial_simplex": np.clip(sim, lo, hi), "xatol": 1e-4,
                                   "fatol": 1e-7 * min(costs), "maxfev": budget})
        th = np.asarray(res_nm.x, float)
        return th if float(res_nm.fun) <= min(costs) else th0
    cache: dict[bytes, Array] = {}

    def fun(th: Array) -> Array:
        key = th.tobytes()
        if key not in cache:
            cache.clear()
            cache[key] = resid(th[None, :])[0]
        return cache[key]

    def jac(th: Array) -> Array:
        r0 = fun(th)
        # a step well above the kinks a play's width puts in the residual
        h = FD_STEP * np.maximum(1.0, np.abs(th))
        h = np.where(th + h > hi, -h, h)
        pts = th[None, :] + np.diag(h)
        return np.column_stack([(r - r0) / hj for r, hj in zip(resid(pts), h, strict=True)])

    res = least_squares(fun, th0, jac=jac, bounds=(lo, hi), method="trf", x_scale="jac",
                        xtol=1e-8, ftol=1e-10, max_nfev=max(2, budget // 4))
    th = np.asarray(res.x, float)
    return th if float(res.cost) * 2.0 <= min(costs) else th0


def _finish(law: str, cols: Any, theta: Array, to_law: Any, t: Array, x: Array, v: Array,
            y: Array, acc: Array | None, sel: NDArray[np.bool_], start: dict[str, float],
            errors: bool, nonneg: Sequence[int] = ()) -> MemoryFit:
    """The fit at ``theta`` on every sample: linear solve, law parameters ``to_law(coefs of the
    law's columns, theta) -> dict``, and (``errors``) standard errors by the delta method from
    the Jacobian of the whole model (linear coefficients and shape)."""
    blk = cols(x, theta[None, :])[0]
    q = blk.shape[1]
    cols_all = [x, v, blk] + ([acc[:, None]] if acc is not None else [])
    A = np.column_stack(cols_all)
    coef, rss, _ = _solve_nonneg(A[sel], y[sel], nonneg)
    held = [j for j in nonneg if coef[j] == 0.0]
    n = int(sel.sum())
    lawc = coef[2:2 + q]
    pars = to_law(lawc, theta)
    std_lin = np.zeros(2)
    std_law = {p: 0.0 for p in pars}
    m_std = 0.0
    p_all = A.shape[1] + theta.size
    s2 = rss / max(n - p_all, 1)
    if errors:
        h = FD_STEP * np.maximum(1.0, np.abs(theta))
        pts = theta[None, :] + np.diag(h)
        dcols = [(b @ lawc - blk @ lawc) / hj
                 for b, hj in zip(cols(x, pts), h, strict=True)]
        J = np.column_stack([A] + dcols)[sel]
        J[:, held] = 0.0      # a coefficient held at its bound is not estimated
        sc = np.sqrt(np.sum(J * J, axis=0))
        sc[sc == 0] = 1.0
        cov = np.linalg.pinv((J / sc).T @ (J / sc)) / np.outer(sc, sc) * s2
        std_all = np.sqrt(np.clip(np.diag(cov), 0.0, None))
        std_lin = std_all[:2]
        if acc is not None:
            m_std = float(std_all[2 + q])
        # delta method to the law's parameters: u = (law coefficients, theta)
        ui = list(range(2, 2 + q)) + list(range(A.shape[1], p_all))
        u0 = np.concatenate([lawc, theta])
        cu = cov[np.ix_(ui, ui)]
        names = list(pars)
        G = np.zeros((len(names), u0.size))
        for j in range(u0.size):
            hj = 1e-6 * max(1.0, abs(u0[j]))
            up = u0.copy()
            up[j] += hj
            pj = to_law(up[:q], up[q:])
            G[:, j] = [(pj[p] - pars[p]) / hj for p in names]
        sd = np.sqrt(np.clip(np.diag(G @ cu @ G.T), 0.0, None))
        std_law = {p: float(sd[i]) for i, p in enumerate(names)}
    lin = Linear(k=float(coef[0]), c=float(coef[1]),
                 std={"k": float(std_lin[0]), "c": float(std_lin[1])})
    cls = Iwan if law == "iwan" else BoucWen
    try:
        term = cls(std=std_law, **pars)
    except InputError as exc:
        raise NumericalError(f"fit_memory: the {law} element came out as no such law "
                             f"({exc}): the record shows no such memory") from None
    m = float(coef[2 + q]) if acc is not None else None
    yy = y[sel] - y[sel].mean()
    r2 = 1.0 - rss / float(yy @ yy) if float(yy @ yy) > 0 else 0.0
    surf = Surface((lin, term), valid=((float(np.min(x)), float(np.max(x))),
                                       (float(np.min(v)), float(np.max(v)))))
    As = A[sel] / np.sqrt(np.sum(A[sel] ** 2, axis=0))
    return MemoryFit(surf, law, m, m_std, math.sqrt(rss / max(n, 1)), r2, start,
                     tuple(float(q_) for q_ in theta), float(np.linalg.cond(As)))


def _search_step(t: Array, f0: float) -> int:
    dt = float(np.median(np.diff(t)))
    return max(1, int(1.0 / (max(f0, 1e-9) * dt * SEARCH_SAMPLES_PER_CYCLE)))


def _fit_iwan(t: Array, x: Array, v: Array, y: Array, acc: Array | None,
              sel: NDArray[np.bool_], start: dict[str, float], kt0: float, f_est: Array,
              shape: Any, errors: bool) -> MemoryFit:
    """Iwan (Segalman) beside a linear term: ``f = k x + c v + K_c col_c + S col_d``.

    Given ``phi_max`` and ``chi`` the discretised law is ``K_c`` times a fixed mix of plays
    (the continuous part, :func:`iwan_columns`) plus ``S`` times one play of half-width
    ``phi_max`` (the Dirac part): ``K_c`` and ``S`` enter linearly, ``(log phi_max, chi)``
    are searched.  Starts: ``kt`` from the slope after the reversals less the one far from
    them, ``fs`` from the loop area as a Jenkins element's, ``chi`` from the loop-amplitude
    scaling (``E ~ A^(3 + chi)`` over the smaller cycles, :func:`loop_scaling`).
    Then ``kt = K_c + S``, ``beta = S / K_c``, ``fs`` the sum of the elements' slip forces.

    Identifiable: ``kt`` and ``fs`` when the loops reach macroslip (amplitudes beyond
    ``phi_max``; below it the elements that never slip are one spring with the linear
    ``k``), ``chi`` from how the loops grow with amplitude in microslip, ``beta`` (the
    Dirac share) only as the slope that holds until macroslip: both weaker (their standard
    errors say how much).
    """
    span = float(np.ptp(x)) or 1.0
    amp = start["amplitude"]
    p_exp, n_cyc = loop_scaling(x, f_est, 0.02 * span)
    chi0 = float(np.clip(p_exp - 3.0, -0.8, 0.8)) if math.isfinite(p_exp) else -0.5
    start["loop_exponent"] = p_exp
    fs0 = abs(start["dissipation"]) / (4.0 * amp) if amp > 0 else float("nan")
    phim0 = 2.5 * fs0 / kt0 if math.isfinite(kt0) and kt0 > 0 and fs0 > 0 else 0.2 * amp
    phim0 = float(np.clip(phim0, 1e-3 * span, span))
    start.update(kt=kt0, chi=chi0, phi_max=phim0)
    lo = np.array([math.log(1e-4 * span), IWAN_CHI_BOUNDS[0]])
    hi = np.array([math.log(4.0 * span), IWAN_CHI_BOUNDS[1]])

    def cols(xp: Array, thetas: Array) -> list[Array]:
        ds, ws = [], []
        for lp, ch in thetas:
            d, w = iwan_cells(math.exp(lp), ch)
            ds.append(np.append(d, math.exp(lp)))
            ws.append(w)
        P = plays(xp, np.concatenate(ds))
        e = IWAN_ELEMENTS
        return [np.column_stack([P[:, i * e:(i + 1) * e - 1] @ w, P[:, (i + 1) * e - 1]])
                for i, w in enumerate(ws)]

    if shape is not None:
        grid = np.array([[math.log(shape[0]), shape[1]]])
    else:
        grid = np.array([[math.log(phim0 * g), ch] for g in (0.3, 0.6, 1.0, 1.7, 3.0)
                         for ch in sorted({round(chi0, 3), -0.7, -0.4, 0.0})])
    step = _search_step(t, start["frequency"])
    # a warm start (the fit to every sample, for a held-out block) moves little
    simplex = np.array([0.15, 0.15]) if shape is None else np.array([0.03, 0.03])
    budget = 200 if shape is None else WARM_BUDGET
    # the Dirac stiffness S (design column 3) is held >= 0: beta >= 0
    theta = _varpro(cols, np.clip(grid, lo, hi), lo, hi, x, v, y, acc, sel, step, simplex,
                    budget, nonneg=(3,))

    def to_law(c: Array, th: Array) -> dict[str, float]:
        return iwan_from_stiffness(float(c[0]), float(c[1]), math.exp(float(th[0])),
                                   float(th[1]))

    mf = _finish("iwan", cols, theta, to_law, t, x, v, y, acc, sel, start, errors, (3,))
    iw = mf.surface.terms[1]
    assert isinstance(iw, Iwan)
    if not (iw.kt > 0 and iw.fs > 0 and iw.beta >= 0 and math.isfinite(iw.beta)):
        raise NumericalError(f"fit_memory: the iwan element came out with kt {iw.kt:.4g} N/m, "
                             f"fs {iw.fs:.4g} N, beta {iw.beta:.4g} (not an Iwan law): the "
                             "record shows no distributed slip")
    return MemoryFit(mf.surface, mf.law, mf.mass, mf.mass_std, mf.rms, mf.r2, mf.start,
                     (math.exp(theta[0]), float(theta[1])), mf.cond)


def _fit_bouc_wen(t: Array, x: Array, v: Array, y: Array, acc: Array | None,
                  sel: NDArray[np.bool_], start: dict[str, float], k0: float, f_est: Array,
                  shape: Any, errors: bool) -> MemoryFit:
    """Bouc-Wen beside a linear term: ``f = k x + c v + alpha w`` with ``w`` of
    :func:`bouc_wen_paths`.

    What is identifiable: ``f = z`` carries the force itself (there is no separate scale of
    z: the ``alpha_bw z`` of writings with ``f = k x + alpha_bw z`` is absorbed into z), and
    only the products ``beta gamma`` and ``beta delta`` enter the law, so the fit fixes the
    normalisation ``beta = 1`` and estimates ``alpha`` (the slope at rest, linear once the
    shape is fixed), ``gamma``, ``delta`` and ``nu`` (searched, as ``s1 = a1 X^nu``, ``s2 = a2
    X^nu`` with ``a1 = gamma alpha^(nu-1)``, ``a2 = delta alpha^(nu-1)`` and ``X`` the
    amplitude).  ``alpha`` is told from the linear ``k`` only by the saturation of ``z``
    (loops that reach ``z_max``); ``gamma`` and ``delta`` by the slopes after reversals
    against those of loading.  Starts: ``alpha`` from the slope after reversals less the one
    far from them, the yield displacement ``z_max / alpha`` from the loop area as a Jenkins
    element's.
    """
    amp = start["amplitude"] or 1.0
    span = float(np.ptp(x)) or 1.0
    fs0 = abs(start["dissipation"]) / (4.0 * amp) if amp > 0 else float("nan")
    xy0 = fs0 / k0 if math.isfinite(k0) and k0 > 0 and fs0 > 0 else 0.1 * amp
    xy0 = float(np.clip(xy0, 1e-3 * span, span))
    start.update(alpha=k0, yield_displacement=xy0)
    lo = np.array([-1e6, -1e6, math.log(BW_NU_BOUNDS[0])])
    hi = np.array([1e6, 1e6, math.log(BW_NU_BOUNDS[1])])

    def cols(xp: Array, thetas: Array) -> list[Array]:
        nu = np.exp(thetas[:, 2])
        sc = amp ** -nu
        w = bouc_wen_paths(xp, thetas[:, 0] * sc, thetas[:, 1] * sc, nu)
        return [w[:, i:i + 1] for i in range(thetas.shape[0])]

    if shape is not None:
        grid = np.array([list(shape)])
    else:
        rows_ = []
        for g in (0.5, 1.0, 2.0):
            for r in (0.0, 0.5, 1.0):
                for nu in (1.0, 2.0):
                    tot = (amp / (xy0 * g)) ** nu
                    rows_.append([0.5 * (1 + r) * tot, 0.5 * (1 - r) * tot, math.log(nu)])
        grid = np.array(rows_)
    step = _search_step(t, start["frequency"])
    theta = _varpro(cols, np.clip(grid, lo, hi), lo, hi, x, v, y, acc, sel, step,
                    budget=240 if shape is None else WARM_BUDGET)

    def to_law(c: Array, th: Array) -> dict[str, float]:
        al = float(c[0])
        nu = math.exp(float(th[2]))
        f = amp ** -nu * abs(al) ** (1.0 - nu)
        return {"alpha": al, "beta": 1.0, "gamma": float(th[0]) * f,
                "delta": float(th[1]) * f, "nu": nu}

    mf = _finish("bouc_wen", cols, theta, to_law, t, x, v, y, acc, sel, start, errors)
    bw = mf.surface.terms[1]
    assert isinstance(bw, BoucWen)
    if not bw.alpha > 0:
        raise NumericalError(f"fit_memory: the bouc_wen element came out with alpha "
                             f"{bw.alpha:.4g} N/m (not positive): the record shows no such "
                             "memory")
    return MemoryFit(mf.surface, mf.law, mf.mass, mf.mass_std, mf.rms, mf.r2, mf.start,
                     tuple(float(q) for q in theta), mf.cond)


def memory_force(surface: Surface, t: ArrayLike, x: ArrayLike, v: ArrayLike, *,
                 smooth: bool = False) -> Array:
    """Force [N] of a surface with memory laws along the measured path (memoryless terms at
    the state, memory laws along the path from rest, :func:`path_force`).

    ``smooth``: low-pass the states first as :func:`fit_memory` does
    (:func:`joints.effects.library.smooth_states`).  A Bouc-Wen state integrated along a
    noisy x ratchets (each noise wiggle is a small loop with unequal loading and unloading
    slopes): predict a fitted law along the path it was fitted on.
    """
    xs, vs = np.asarray(x, float), np.asarray(v, float)
    if smooth:
        from joints.effects.library import smooth_states

        xs, vs, _ = smooth_states(t, xs, vs)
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


#: parameters of each law fitted beside the linear term (the simplicity order of the choice)
LAW_PARAMS = {"jenkins": 2, "maxwell": 2, "iwan": 4, "bouc_wen": 4}
#: a law with more parameters wins over a simpler one only when it cuts the simpler one's
#: held-out rms by this share.  Measured: on Iwan rig joints (5 seeds) the Iwan law cuts the
#: Jenkins law's held-out rms by ~80 %; on Jenkins rig joints an Iwan law can be nearly a
#: Jenkins element and came within 0.1 % of it (one seed 0.08 % below it: without the
#: margin it would have won)
RICHER_MARGIN = 0.1
#: the memory laws scored for each kind the diagnostic names
KIND_CANDIDATES = {"relaxation": ("jenkins", "maxwell"),
                   "hysteresis": ("jenkins", "maxwell", "iwan", "bouc_wen"),
                   "undetermined": ("jenkins", "maxwell", "iwan", "bouc_wen")}


def candidate_laws(kind: str | None) -> tuple[str, ...]:
    """The memory laws ``--terms auto`` scores when the diagnostic names ``kind`` (all
    four for hysteresis or an undetermined kind, jenkins and maxwell for relaxation; None,
    no diagnostic: jenkins and maxwell, the laws of one shape parameter)."""
    if kind is None:
        return ("jenkins", "maxwell")
    return KIND_CANDIDATES.get(kind, KIND_CANDIDATES["undetermined"])


def compare_memory(t: ArrayLike, x: ArrayLike, v: ArrayLike, force: ArrayLike,
                   memoryless_rms: float, *, a: ArrayLike | None = None,
                   mass: float | None = None, laws: Sequence[str] | None = None,
                   kind: str | None = None, n_folds: int = 4,
                   min_improvement: float = 0.01) -> MemoryChoice:
    """Score ``linear + law`` for each memory law on held-out contiguous time blocks (fitted
    on all blocks but one, scored on the one left out; the blocks of
    :func:`joints.identify.heldout.block_spans`) against the memoryless model's held-out
    rms ``memoryless_rms`` [N].

    The laws are ``laws``, or :func:`candidate_laws` of the diagnostic's ``kind``.  The
    choice goes by simplicity (:data:`LAW_PARAMS`): among laws of equal size the lower
    held-out rms, and a law with more parameters only when it cuts the chosen one's by
    :data:`RICHER_MARGIN`; the chosen law wins when it cuts the memoryless rms by
    ``min_improvement``.  The states run along the whole record (a block's state carries its
    history in), only the fitted rows change; a law with several shape parameters starts
    each block's search from its fit to every sample.  Returns the winner ("memoryless" or
    the law) and its fit on every sample.
    """
    from joints.identify.heldout import block_spans

    t, x, v, y = _check("compare_memory", t, x, v, force)
    n = x.size
    laws = tuple(candidate_laws(kind) if laws is None else laws)
    bad = [lw for lw in laws if lw not in FITTED_LAWS]
    if bad:
        raise InputError(f"compare_memory: laws must be among {', '.join(FITTED_LAWS)}, got "
                         f"{', '.join(bad)}")
    spans = block_spans(t, n_folds)
    # predicted along the states the fits see (fit_memory smooths them alike)
    from joints.effects.library import smooth_states

    xs, vs, _ = smooth_states(t, x, v)
    scores: dict[str, float] = {"memoryless": float(memoryless_rms)}
    fits: dict[str, MemoryFit] = {}
    for law in laws:
        try:
            full = fit_memory(t, x, v, y, law, a=a, mass=mass)
        except (NumericalError, InputError):
            scores[law] = math.inf
            continue
        warm = full.shape if isinstance(full.shape, tuple) else None
        rss = 0.0
        cnt = 0
        ok = True
        for sp in spans:
            test = np.zeros(n, bool)
            test[sp] = True
            try:
                mf = fit_memory(t, x, v, y, law, a=a, mass=mass, rows=~test, shape=warm,
                                errors=False)
            except (NumericalError, InputError):
                ok = False
                break
            pred = memory_force(mf.surface, t, xs, vs)
            if mf.mass is not None:
                assert a is not None
                pred = pred + mf.mass * np.asarray(a, float)
            e = (y - pred)[test]
            rss += float(e @ e)
            cnt += int(test.sum())
        scores[law] = math.sqrt(rss / cnt) if ok and cnt else math.inf
        if ok:
            fits[law] = full
    order = sorted(laws, key=lambda lw: LAW_PARAMS[lw])
    best = order[0]
    for lw in order[1:]:
        richer = LAW_PARAMS[lw] > LAW_PARAMS[best]
        if scores[lw] < (1.0 - RICHER_MARGIN if richer else 1.0) * scores[best]:
            best = lw
    def rms(lw: str) -> str:
        return f"{scores[lw]:.4g} N" if math.isfinite(scores[lw]) else "no fit"

    others = "".join(f", linear + {lw} {rms(lw)}" for lw in laws if lw != best)
    if scores[best] < (1.0 - min_improvement) * scores["memoryless"] and best in fits:
        winner = best
        expl = (f"memory: linear + {best} (held-out rms {scores[best]:.4g} N) beats the "
                f"memoryless model ({scores['memoryless']:.4g} N){others}; a law with more "
                f"parameters must cut a simpler one's by {RICHER_MARGIN:.0%}")
    else:
        winner = "memoryless"
        expl = (f"memory: no memory law cuts the memoryless model's held-out rms "
                f"({scores['memoryless']:.4g} N) by {min_improvement:.0%}"
                + "".join(f"; linear + {lw} {rms(lw)}" for lw in laws))
    return MemoryChoice(scores, winner, fits.get(winner), expl)


# -- the pipeline's use -------------------------------------------------------------------------
#: memory laws :func:`fit_memory` fits beside a linear term
FITTED_LAWS = ("jenkins", "maxwell", "iwan", "bouc_wen")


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
                      f"shape {_shape_text(mf.shape)} searched, the rest linear least squares)",
                      std_method="iid", method="path")


def _shape_text(shape: Any) -> str:
    if isinstance(shape, tuple):
        return "(" + ", ".join(f"{q:.4g}" for q in shape) + ")"
    return f"{shape:.4g}"


def describe_fit(mf: MemoryFit) -> str:
    """One line: the fitted terms and the map's starting values."""
    terms = ", ".join(f"{t.type}(" + ", ".join(f"{p}={getattr(t, p):.5g}" for p in t.PARAMS) + ")"
                      for t in mf.surface.terms)
    st = mf.start
    start = (f"from the map: slope after reversals {st['k_reversal']:.4g} N/m, far from them "
             f"{st['k_far']:.4g} N/m, loop area {st['dissipation']:.3g} J per cycle"
             + (f", loop area ~ amplitude^{st['loop_exponent']:.3g}"
                if math.isfinite(st.get("loop_exponent", math.nan)) else ""))
    return f"{terms}; rms {mf.rms:.4g} N; {start}"
