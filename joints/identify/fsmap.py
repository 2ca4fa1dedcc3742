"""Force-state maps: the net force ``F - M a`` averaged over a grid of the state ``(x, v)``.

The paper (Eq. 3) reads the joint force off a test record as the net force

    f(x, v) = F - M a,

and presents it over the state plane: "divide the peak to peak displacement and velocity
ranges into 20 subranges, producing a 20 x 20 grid. All of the net force data taken within
each of the 400 grid blocks were averaged".  :func:`force_state_map` does exactly that, and
keeps per cell the sample count, the mean and the standard deviation of the net force.

A cell holds its lower edges; the largest sample belongs to the last cell.  Speed: the cell
of every sample is computed with arithmetic (no search; a sample within rounding of an inner
edge may land in either neighbour), and the sums per
cell with ``numpy.bincount``; the spread is summed about each cell's own mean (a second
pass), so it does not suffer the cancellation of ``sum(f^2) - n mean^2``.

Examples
--------
>>> import numpy as np
>>> t = np.linspace(0.0, 1.0, 2001)
>>> x, v = 1e-3 * np.sin(2 * np.pi * 5 * t), 2 * np.pi * 5e-3 * np.cos(2 * np.pi * 5 * t)
>>> m = force_state_map(x, v, 8000.0 * x, grid=10)
>>> m.shape, int(m.count.sum())
((10, 10), 2001)
>>> bool(abs(m.x[-1] - 0.9e-3) < 1e-9)
True
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from joints.checks import positive
from joints.errors import InputError
from joints.io.jointfile import JointLaw
from joints.io.record import Record
from joints.laws.table import Table

Array = NDArray[np.float64]

#: the paper's grid: 20 subranges of the peak-to-peak displacement and velocity
DEFAULT_GRID = 20
#: cells with fewer samples than this are masked: a mean of fewer than 5 noisy samples
#: is too uncertain to store (its standard error is more than 45 % of the sample spread)
DEFAULT_MIN_COUNT = 5


def net_force(force: ArrayLike, a: ArrayLike, mass: float) -> Array:
    """Net force transmitted by the joint, the paper's Eq. (3).

    ``f_net = F - M a``

    Parameters
    ----------
    force : array (n,)  [N]      applied force F
    a : array (n,)  [m/s^2]      acceleration of the test mass
    mass : float  [kg]           test mass M, > 0

    Examples
    --------
    >>> net_force([10.0, 4.0], [1.0, 2.0], 2.0).tolist()
    [8.0, 0.0]
    """
    m = _positive(mass, "mass")
    f = np.asarray(force, dtype=float)
    acc = np.asarray(a, dtype=float)
    if f.shape != acc.shape:
        raise InputError(f"net_force: 'force' has shape {f.shape} but 'a' has {acc.shape}")
    return f - m * acc


def _positive(val: Any, name: str) -> float:
    return positive(name, val)


def _grid(grid: Any) -> tuple[int, int]:
    g = (grid, grid) if np.ndim(grid) == 0 else tuple(grid)
    if len(g) != 2:
        raise InputError(f"grid must be an integer or a pair (nx, nv), got {grid!r}")
    out = []
    for n in g:
        if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 2:
            raise InputError(f"grid must be integers >= 2, got {grid!r}")
        out.append(int(n))
    return out[0], out[1]


@dataclass(frozen=True, eq=False)
class ForceStateMap:
    """Net force averaged over a rectangular grid of the state (x, v).

    Parameters
    ----------
    x_edges : ndarray (nx + 1,)  [m]     cell edges in displacement
    v_edges : ndarray (nv + 1,)  [m/s]   cell edges in velocity
    count : ndarray (nx, nv) int         samples in each cell
    mean : ndarray (nx, nv)  [N]         mean net force per cell (NaN where empty)
    std : ndarray (nx, nv)  [N]          sample standard deviation per cell (NaN below 2 samples)
    min_count : int                      cells with fewer samples are not valid
    mass : float or None  [kg]           test mass used for the net force, when known
    """

    x_edges: Array
    v_edges: Array
    count: NDArray[np.int64]
    mean: Array
    std: Array
    min_count: int = DEFAULT_MIN_COUNT
    mass: float | None = None

    def __post_init__(self) -> None:
        xe = np.asarray(self.x_edges, float)
        ve = np.asarray(self.v_edges, float)
        for name, e in (("x_edges", xe), ("v_edges", ve)):
            if e.ndim != 1 or e.size < 3 or not np.all(np.isfinite(e)) or np.any(np.diff(e) <= 0):
                raise InputError(f"force-state map: {name} must be >= 3 finite increasing values")
        shape = (xe.size - 1, ve.size - 1)
        arrays = {"count": np.asarray(self.count, np.int64), "mean": np.asarray(self.mean, float),
                  "std": np.asarray(self.std, float)}
        for name, a in arrays.items():
            if a.shape != shape:
                raise InputError(f"force-state map: {name} must have shape {shape}, got {a.shape}")
        if isinstance(self.min_count, bool) or not isinstance(self.min_count, (int, np.integer)) \
                or self.min_count < 1:
            raise InputError(f"min_count must be an integer >= 1, got {self.min_count!r}")
        for name, a in (("x_edges", xe), ("v_edges", ve), *arrays.items()):
            a.setflags(write=False)
            object.__setattr__(self, name, a)
        object.__setattr__(self, "min_count", int(self.min_count))

    # -- geometry ----------------------------------------------------------------------
    @property
    def shape(self) -> tuple[int, int]:
        """(nx, nv): cells in displacement and velocity."""
        return (self.x_edges.size - 1, self.v_edges.size - 1)

    @property
    def x(self) -> Array:
        """Cell centres in displacement [m]."""
        return 0.5 * (self.x_edges[:-1] + self.x_edges[1:])

    @property
    def v(self) -> Array:
        """Cell centres in velocity [m/s]."""
        return 0.5 * (self.v_edges[:-1] + self.v_edges[1:])

    @property
    def valid(self) -> NDArray[np.bool_]:
        """Cells with at least ``min_count`` samples."""
        return self.count >= self.min_count

    @property
    def mask(self) -> NDArray[np.bool_]:
        """Cells with too few samples (the complement of ``valid``)."""
        return ~self.valid

    @property
    def n(self) -> int:
        """Samples mapped."""
        return int(self.count.sum())

    @property
    def x_range(self) -> tuple[float, float]:
        """(min, max) of the displacement grid [m]."""
        return (float(self.x_edges[0]), float(self.x_edges[-1]))

    @property
    def v_range(self) -> tuple[float, float]:
        """(min, max) of the velocity grid [m/s]."""
        return (float(self.v_edges[0]), float(self.v_edges[-1]))

    def replace(self, **changes: Any) -> ForceStateMap:
        """A copy with fields changed (``dataclasses.replace``)."""
        return dataclasses.replace(self, **changes)

    def cell_index(self, x: ArrayLike, v: ArrayLike) -> NDArray[np.intp]:
        """Flat cell index ``ix * nv + iv`` of each state; -1 outside the grid."""
        return _cell_index(np.asarray(x, float), np.asarray(v, float),
                           self.x_edges, self.v_edges, clip=False)

    # -- conversion --------------------------------------------------------------------
    def to_table(self, fill: str = "nearest", extrapolation: str = "clamp") -> Table:
        """The map as a lookup-table joint law (:class:`joints.laws.table.Table`).

        Parameters
        ----------
        fill : {"nearest", "linear"}
            How cells with too few samples get a value (from the valid cells).
        extrapolation : {"clamp", "linear", "error"}
            The table's policy outside the measured range.
        """
        if not self.valid.any():
            raise InputError(f"force-state map: no cell has >= {self.min_count} samples, "
                             "so there is nothing to build a table from")
        return Table.from_cells(self.x, self.v, np.where(self.valid, self.mean, np.nan),
                                count=self.count.astype(float), std=self.std, valid=self.valid,
                                x_range=self.x_range, v_range=self.v_range,
                                fill=fill, extrapolation=extrapolation)


def _cell_index(x: Array, v: Array, x_edges: Array, v_edges: Array,
                clip: bool) -> NDArray[np.intp]:
    """Flat cell indices of uniform-grid states by arithmetic (no search).

    With ``clip`` the states are known to lie inside the grid and the upper edge belongs to
    the last cell; without it, states outside get -1.
    """
    nx, nv = x_edges.size - 1, v_edges.size - 1
    x0, x1, v0, v1 = x_edges[0], x_edges[-1], v_edges[0], v_edges[-1]
    if clip:
        # in place, in floating point (cell numbers are exact integers there), one cast at
        # the end: two temporaries of n doubles at a time, not four arrays; the states lie
        # on the grid (fx >= 0), so the floor is the truncation of the integer cast
        fx = np.subtract(x, x0)
        fx *= nx / (x1 - x0)
        np.floor(fx, out=fx)
        np.minimum(fx, nx - 1, out=fx)
        fx *= nv
        fv = np.subtract(v, v0)
        fv *= nv / (v1 - v0)
        np.floor(fv, out=fv)
        np.minimum(fv, nv - 1, out=fv)
        fx += fv
        del fv
        return fx.astype(np.intp)
    fx = (x - x0) * (nx / (x1 - x0))
    fv = (v - v0) * (nv / (v1 - v0))
    inside = (x >= x0) & (x <= x1) & (v >= v0) & (v <= v1)
    ix = np.minimum(np.where(inside, fx, 0.0).astype(np.intp), nx - 1)
    iv = np.minimum(np.where(inside, fv, 0.0).astype(np.intp), nv - 1)
    return np.where(inside, ix * nv + iv, -1)


def _edges(a: Array, n: int, rng: Any, name: str) -> Array:
    if rng is None:
        lo, hi = float(a.min()), float(a.max())
        if not (np.isfinite(lo) and np.isfinite(hi)):
            raise InputError(f"{name} contains NaN or inf")
    else:
        try:
            lo, hi = (float(r) for r in rng)
        except (TypeError, ValueError):
            raise InputError(f"{name}_range must be (lo, hi), got {rng!r}") from None
    if not (np.isfinite(lo) and np.isfinite(hi)) or hi <= lo:
        raise InputError(f"{name} has no range to map over: (min, max) = ({lo!r}, {hi!r})")
    # uniform edges: the last one is exactly ``hi`` so the maximum sample lies on the grid
    e = lo + (hi - lo) * np.arange(n + 1) / n
    e[-1] = hi
    return e


def force_state_map(x: ArrayLike, v: ArrayLike, f_net: ArrayLike, grid: int | tuple[int, int]
                    = DEFAULT_GRID, *, min_count: int = DEFAULT_MIN_COUNT,
                    x_range: tuple[float, float] | None = None,
                    v_range: tuple[float, float] | None = None,
                    mass: float | None = None) -> ForceStateMap:
    """Average the net force over a uniform grid of the state (the paper's force-state map).

    For each cell ``(i, j)`` with samples ``S_ij``:
    ``mean_ij = sum(f) / n_ij``, ``std_ij = sqrt(sum((f - mean_ij)^2) / (n_ij - 1))``.

    Parameters
    ----------
    x : array (n,)  [m]        displacement
    v : array (n,)  [m/s]      velocity
    f_net : array (n,)  [N]    net force ``F - M a`` (:func:`net_force`)
    grid : int or (int, int)   cells in x and v (default 20 x 20 as in the paper)
    min_count : int            cells with fewer samples are masked (default 5)
    x_range, v_range : (lo, hi), optional  [m], [m/s]
        Grid limits; default the peak-to-peak range of the data.  Samples outside given
        limits are left out.
    mass : float, optional  [kg]   the mass the net force was formed with (kept as a note)

    Returns
    -------
    ForceStateMap
    """
    xa, va, fa = (np.asarray(a, dtype=float) for a in (x, v, f_net))
    if xa.ndim != 1 or xa.shape != va.shape or xa.shape != fa.shape:
        raise InputError(f"force_state_map: x, v and f_net must be 1-D of equal length, got "
                         f"shapes {xa.shape}, {va.shape}, {fa.shape}")
    if xa.size < 2:
        raise InputError(f"force_state_map: need at least 2 samples, got {xa.size}")
    nx, nv = _grid(grid)
    xe = _edges(xa, nx, x_range, "x")
    ve = _edges(va, nv, v_range, "v")
    if (x_range is None and v_range is None) or _inside(xa, va, xe, ve, x_range, v_range):
        # every state on the grid (the grid of the data's own ranges, as a residual map of
        # the same samples reuses): the arithmetic index needs no test per sample
        idx = _cell_index(xa, va, xe, ve, clip=True)
    else:
        if not (np.all(np.isfinite(xa)) and np.all(np.isfinite(va))):
            raise InputError("force_state_map: x or v contains NaN or inf")
        idx = _cell_index(xa, va, xe, ve, clip=False)
        keep = idx >= 0
        idx, fa = idx[keep], fa[keep]
    return _accumulate(idx, fa, xe, ve, min_count, mass)


def _inside(x: Array, v: Array, xe: Array, ve: Array, x_range: Any, v_range: Any) -> bool:
    """True when every (finite) state lies on the grid of edges ``xe``, ``ve``."""
    lo_x, hi_x = (float(x.min()), float(x.max())) if x_range is not None else (xe[0], xe[-1])
    lo_v, hi_v = (float(v.min()), float(v.max())) if v_range is not None else (ve[0], ve[-1])
    return bool(xe[0] <= lo_x and hi_x <= xe[-1] and ve[0] <= lo_v and hi_v <= ve[-1])


def _accumulate(idx: NDArray[np.intp], f: Array, xe: Array, ve: Array, min_count: int,
                mass: float | None) -> ForceStateMap:
    shape = (xe.size - 1, ve.size - 1)
    ncell = shape[0] * shape[1]
    count = np.bincount(idx, minlength=ncell)
    total = np.bincount(idx, weights=f, minlength=ncell)
    if not np.all(np.isfinite(total)):
        raise InputError("force_state_map: f_net contains NaN or inf")
    with np.errstate(invalid="ignore", divide="ignore"):
        mean = np.where(count > 0, total / np.maximum(count, 1), np.nan)
    # second pass about each cell's own mean: no cancellation of large squares
    d = f - mean[idx]
    d *= d
    ss = np.bincount(idx, weights=d, minlength=ncell)
    std = np.where(count > 1, np.sqrt(ss / np.maximum(count - 1, 1)), np.nan)
    return ForceStateMap(xe, ve, count.reshape(shape), mean.reshape(shape), std.reshape(shape),
                         min_count=min_count, mass=mass)


def map_record(record: Record, mass: float, grid: int | tuple[int, int] = DEFAULT_GRID, *,
               min_count: int = DEFAULT_MIN_COUNT) -> ForceStateMap:
    """Force-state map of a complete record (x, v and a present) for test mass ``mass``.

    Parameters
    ----------
    record : Record   with ``x`` [m], ``v`` [m/s], ``a`` [m/s^2] and ``force`` [N]
    mass : float  [kg]
    grid, min_count : see :func:`force_state_map`
    """
    missing = [c for c in ("x", "v", "a") if getattr(record, c) is None]
    if missing:
        raise InputError(f"{record.source}: column(s) {missing} needed for the force-state map "
                         "(derive them first with joints.measure.channels.complete)")
    f = net_force(record.force, record.require("a"), mass)
    return force_state_map(record.require("x"), record.require("v"), f, grid, min_count=min_count,
                           mass=float(mass))


def residual_map(fsmap: ForceStateMap, x: ArrayLike, v: ArrayLike, f_net: ArrayLike,
                 law: JointLaw) -> ForceStateMap:
    """Map of the residual ``f_net - law.force(x, v)`` on the grid of ``fsmap``.

    The residual is averaged from the samples, not from the cell means, so that the curvature
    of the law inside a cell does not show up as a residual.

    Parameters
    ----------
    fsmap : ForceStateMap   its edges and ``min_count`` are reused
    x, v, f_net : array (n,)  [m], [m/s], [N]
    law : a joint law (Surface, Table) with ``force(x, v)``
    """
    xa, va = np.asarray(x, float), np.asarray(v, float)
    r = np.asarray(f_net, float) - law.force(xa, va)
    return force_state_map(xa, va, r, fsmap.shape, min_count=fsmap.min_count,
                           x_range=fsmap.x_range, v_range=fsmap.v_range, mass=fsmap.mass)
