"""A force-state map stored as a lookup table: bilinear interpolation over cell centres.

Masked cells (too few samples) are filled by a stated rule when the table is built,
and states outside the measured range follow an explicit policy:

* ``"clamp"``  -- the force at the nearest point of the measured range,
* ``"linear"`` -- the bilinear interpolant continued linearly,
* ``"error"``  -- :class:`~joints.errors.OutOfRangeError` naming the state.

Examples
--------
>>> import numpy as np
>>> xc, vc = np.array([-1.0, 1.0]), np.array([-1.0, 1.0])
>>> t = Table.from_cells(xc, vc, np.array([[-2.0, -2.0], [2.0, 2.0]]))
>>> float(t.force(0.5, 0.0))
1.0
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from joints.errors import InputError, OutOfRangeError

Array = NDArray[np.float64]
FILL_RULES = ("nearest", "linear")
EXTRAPOLATION = ("clamp", "linear", "error")


def _fill(xc: Array, vc: Array, values: Array, valid: NDArray[np.bool_], rule: str) -> Array:
    """Fill invalid cells from the valid ones by ``rule``; valid cells are unchanged."""
    if valid.all():
        return values.copy()
    if not valid.any():
        raise InputError("table: no valid cell to fill the others from")
    # distances in cell units, so that x and v count alike whatever their scales
    ix, iv = np.meshgrid(np.arange(xc.size), np.arange(vc.size), indexing="ij")
    pts = np.column_stack([ix[valid], iv[valid]]).astype(float)
    q = np.column_stack([ix[~valid], iv[~valid]]).astype(float)
    out = values.copy()
    from scipy.interpolate import LinearNDInterpolator, NearestNDInterpolator

    near = NearestNDInterpolator(pts, values[valid])(q)
    if rule == "linear" and len(pts) >= 3:
        try:
            lin = LinearNDInterpolator(pts, values[valid])(q)
        except Exception:  # degenerate (collinear) valid cells: nearest is all we can say
            lin = np.full(len(q), np.nan)
        near = np.where(np.isfinite(lin), lin, near)
    out[~valid] = near
    return out


@dataclass(frozen=True, eq=False)
class Table:
    """Lookup-table joint law.

    Parameters
    ----------
    x : ndarray (nx,)  [m]     cell centres in displacement, strictly increasing, nx >= 2
    v : ndarray (nv,)  [m/s]   cell centres in velocity, strictly increasing, nv >= 2
    force : ndarray (nx, nv)  [N]   force per cell used for lookup (invalid cells filled)
    count : ndarray (nx, nv)   samples averaged in each cell
    std : ndarray (nx, nv)  [N]   standard deviation of the net force in each cell (NaN: unknown)
    valid : ndarray (nx, nv) bool  cells measured with enough samples
    x_range, v_range : (lo, hi)  [m], [m/s]  the measured range (grid edges)
    fill : str   rule that filled the invalid cells: "nearest" or "linear"
    extrapolation : str   "clamp", "linear" or "error" outside the measured range
    """

    x: Array
    v: Array
    force_grid: Array
    count: Array
    std: Array
    valid: NDArray[np.bool_]
    x_range: tuple[float, float]
    v_range: tuple[float, float]
    fill: str = "nearest"
    extrapolation: str = "clamp"

    def __post_init__(self) -> None:
        x = np.asarray(self.x, float)
        v = np.asarray(self.v, float)
        f = np.asarray(self.force_grid, float)
        for name, c in (("x", x), ("v", v)):
            if c.ndim != 1 or c.size < 2 or not np.all(np.isfinite(c)) or np.any(np.diff(c) <= 0):
                raise InputError(f"table: {name} centres must be >= 2 finite, strictly increasing values")
        shape = (x.size, v.size)
        if f.shape != shape or not np.all(np.isfinite(f)):
            raise InputError(f"table: force must be finite with shape {shape}, got shape {f.shape}")
        count = np.asarray(self.count, float)
        std = np.asarray(self.std, float)
        valid = np.asarray(self.valid, bool)
        for name, a in (("count", count), ("std", std), ("valid", valid)):
            if a.shape != shape:
                raise InputError(f"table: {name} must have shape {shape}, got {a.shape}")
        if self.fill not in FILL_RULES:
            raise InputError(f"table: fill must be one of {FILL_RULES}, got {self.fill!r}")
        if self.extrapolation not in EXTRAPOLATION:
            raise InputError(
                f"table: extrapolation must be one of {EXTRAPOLATION}, got {self.extrapolation!r}")
        xr = (float(self.x_range[0]), float(self.x_range[1]))
        vr = (float(self.v_range[0]), float(self.v_range[1]))
        if not (xr[0] <= x[0] and x[-1] <= xr[1] and vr[0] <= v[0] and v[-1] <= vr[1]):
            raise InputError(f"table: range {xr}, {vr} must contain the cell centres")
        for name, val in (("x", x), ("v", v), ("force_grid", f), ("count", count), ("std", std),
                          ("valid", valid), ("x_range", xr), ("v_range", vr)):
            if isinstance(val, np.ndarray):
                val.setflags(write=False)
            object.__setattr__(self, name, val)

    # -- construction ---------------------------------------------------------------------
    @classmethod
    def from_cells(cls, x: ArrayLike, v: ArrayLike, mean: ArrayLike, count: ArrayLike | None = None,
                   std: ArrayLike | None = None, valid: ArrayLike | None = None,
                   x_range: tuple[float, float] | None = None,
                   v_range: tuple[float, float] | None = None,
                   fill: str = "nearest", extrapolation: str = "clamp") -> Table:
        """Build a table from cell centres and cell means, filling invalid cells by ``fill``.

        Parameters
        ----------
        x, v : array (nx,), (nv,)  [m], [m/s]   cell centres
        mean : array (nx, nv)  [N]   mean net force per cell (NaN where nothing was measured)
        count, std : array (nx, nv), optional   samples and standard deviation per cell
        valid : array (nx, nv) bool, optional   default: finite ``mean``
        x_range, v_range : (lo, hi), optional   default: half a cell beyond the outer centres
        """
        x = np.asarray(x, float)
        v = np.asarray(v, float)
        mean = np.asarray(mean, float)
        valid_arr = np.isfinite(mean) if valid is None else np.asarray(valid, bool) & np.isfinite(mean)
        if fill not in FILL_RULES:
            raise InputError(f"table: fill must be one of {FILL_RULES}, got {fill!r}")
        filled = _fill(x, v, np.where(valid_arr, mean, 0.0), valid_arr, fill)
        if x_range is None:
            x_range = (x[0] - (x[1] - x[0]) / 2, x[-1] + (x[-1] - x[-2]) / 2)
        if v_range is None:
            v_range = (v[0] - (v[1] - v[0]) / 2, v[-1] + (v[-1] - v[-2]) / 2)
        cnt = np.where(valid_arr, 1.0, 0.0) if count is None else np.asarray(count, float)
        sd = np.full(mean.shape, np.nan) if std is None else np.asarray(std, float)
        return cls(x, v, filled, cnt, sd, valid_arr, x_range, v_range, fill, extrapolation)

    def replace(self, **changes: Any) -> Table:
        """A copy with fields changed (``dataclasses.replace``)."""
        return dataclasses.replace(self, **changes)

    # -- lookup ------------------------------------------------------------------------
    @property
    def valid_range(self) -> tuple[tuple[float, float], tuple[float, float]]:
        """((xmin, xmax), (vmin, vmax)) of the measured range."""
        return (self.x_range, self.v_range)

    def _prepare(self, x: ArrayLike, v: ArrayLike) -> tuple[Array, Array]:
        x, v = np.broadcast_arrays(np.asarray(x, float), np.asarray(v, float))
        if self.extrapolation == "linear":
            return x, v
        (x0, x1), (v0, v1) = self.x_range, self.v_range
        if self.extrapolation == "error":
            out = (x < x0) | (x > x1) | (v < v0) | (v > v1) | ~np.isfinite(x) | ~np.isfinite(v)
            if np.any(out):
                i = np.flatnonzero(out.ravel())[0]
                raise OutOfRangeError(
                    f"table: state x={x.ravel()[i]!r} m, v={v.ravel()[i]!r} m/s is outside the "
                    f"measured range x in [{x0:g}, {x1:g}] m, v in [{v0:g}, {v1:g}] m/s")
            return x, v
        return np.clip(x, x0, x1), np.clip(v, v0, v1)

    def force(self, x: ArrayLike, v: ArrayLike) -> Array:
        """Bilinear interpolation of the cell forces [N] at (x [m], v [m/s])."""
        x, v = self._prepare(x, v)
        return bilinear(self.x, self.v, self.force_grid, x, v)

    def dfdx(self, x: ArrayLike, v: ArrayLike) -> Array:
        """Slope of the bilinear interpolant in x [N/m] (zero where clamped)."""
        return self._slope(x, v, axis=0)

    def dfdv(self, x: ArrayLike, v: ArrayLike) -> Array:
        """Slope of the bilinear interpolant in v [N s/m] (zero where clamped)."""
        return self._slope(x, v, axis=1)

    def _slope(self, x: ArrayLike, v: ArrayLike, axis: int) -> Array:
        xq, vq = self._prepare(x, v)
        i, tx = locate(self.x, xq)
        j, tv = locate(self.v, vq)
        f = self.force_grid
        if axis == 0:
            d = ((1 - tv) * (f[i + 1, j] - f[i, j]) + tv * (f[i + 1, j + 1] - f[i, j + 1]))
            s = d / (self.x[i + 1] - self.x[i])
            clamped = np.broadcast_to(np.asarray(x, float), xq.shape) != xq
        else:
            d = ((1 - tx) * (f[i, j + 1] - f[i, j]) + tx * (f[i + 1, j + 1] - f[i + 1, j]))
            s = d / (self.v[j + 1] - self.v[j])
            clamped = np.broadcast_to(np.asarray(v, float), vq.shape) != vq
        return np.where(clamped, 0.0, s)

    def kinks(self, x: ArrayLike, v: ArrayLike) -> NDArray[np.bool_]:
        """Bilinear interpolation is differentiable almost everywhere: always False."""
        return np.zeros(np.broadcast(np.asarray(x, float), np.asarray(v, float)).shape, bool)

    # -- JSON --------------------------------------------------------------------------
    def to_dict(self) -> dict[str, Any]:
        """The ``"table"`` object of the joint file (floats written at full precision)."""
        std = [[None if not np.isfinite(s) else float(s) for s in row] for row in self.std]
        return {
            "x": self.x.tolist(), "v": self.v.tolist(),
            "x_range": list(self.x_range), "v_range": list(self.v_range),
            "force": self.force_grid.tolist(), "count": self.count.tolist(), "std": std,
            "valid": self.valid.tolist(), "fill": self.fill, "extrapolation": self.extrapolation,
            "units": {"x": "m", "v": "m/s", "force": "N", "std": "N"},
        }

    @classmethod
    def from_dict(cls, d: Mapping[str, Any], where: str = "table") -> Table:
        """Read the ``"table"`` object of the joint file."""
        if not isinstance(d, Mapping):
            raise InputError(f"{where}: expected an object")
        missing = [k for k in ("x", "v", "force") if k not in d]
        if missing:
            raise InputError(f"{where}: missing field(s) {missing}")
        try:
            x = np.asarray(d["x"], float)
            v = np.asarray(d["v"], float)
            f = np.asarray(d["force"], float)
            shape = f.shape
            count = np.asarray(d.get("count", np.ones(shape)), float)
            std_raw = d.get("std")
            std = (np.full(shape, np.nan) if std_raw is None else
                   np.array([[np.nan if s is None else s for s in row] for row in std_raw], float))
            valid = np.asarray(d.get("valid", np.ones(shape, bool)), bool)
        except (TypeError, ValueError) as exc:
            raise InputError(f"{where}: non-numeric entry ({exc})") from None
        if x.ndim != 1 or v.ndim != 1 or x.size < 2 or v.size < 2:
            raise InputError(f"{where}: 'x' and 'v' must be lists of >= 2 centres")
        xr = d.get("x_range", (x[0] - (x[1] - x[0]) / 2, x[-1] + (x[-1] - x[-2]) / 2))
        vr = d.get("v_range", (v[0] - (v[1] - v[0]) / 2, v[-1] + (v[-1] - v[-2]) / 2))
        for name, r in (("x_range", xr), ("v_range", vr)):
            if (not isinstance(r, (list, tuple)) or len(r) != 2
                    or not all(isinstance(a, (int, float)) and not isinstance(a, bool)
                               and np.isfinite(a) for a in r)):
                raise InputError(f"{where}: {name} must be [min, max], two finite numbers, "
                                 f"got {r!r}")
        try:
            return cls(x, v, f, count, std, valid, tuple(xr), tuple(vr),
                       d.get("fill", "nearest"), d.get("extrapolation", "clamp"))
        except InputError as exc:
            raise InputError(f"{where}: {exc}") from None


def locate(c: Array, q: ArrayLike) -> tuple[NDArray[np.intp], Array]:
    """Cell ``i`` in ``0..n-2`` of ``[c[i], c[i+1]]`` used for ``q`` and the fraction along it.

    Outside the centres the end cells continue linearly (fractions below 0 or above 1).
    """
    q = np.asarray(q, float)
    i = np.clip(np.searchsorted(c, q) - 1, 0, c.size - 2)
    return i, (q - c[i]) / (c[i + 1] - c[i])


def bilinear(xc: Array, vc: Array, grid: Array, x: ArrayLike, v: ArrayLike) -> Array:
    """Bilinear interpolation over cell centres: the lookup of every table in the product.

    Parameters
    ----------
    xc : array (nx,)  [m]      centres in displacement, increasing
    vc : array (nv,)  [m/s]    centres in velocity, increasing
    grid : array (nx, nv)  [N] forces at the centres
    x, v : array  [m], [m/s]   states (already clamped by the caller's extrapolation policy)

    Returns
    -------
    ndarray  [N]
        ``(1-tx)(1-tv) F[i,j] + tx (1-tv) F[i+1,j] + (1-tx) tv F[i,j+1] + tx tv F[i+1,j+1]``,
        the order of operations of the C core's ``table_force``.
    """
    i, tx = locate(xc, x)
    j, tv = locate(vc, v)
    f = grid
    return ((1 - tx) * (1 - tv) * f[i, j] + tx * (1 - tv) * f[i + 1, j]
            + (1 - tx) * tv * f[i, j + 1] + tx * tv * f[i + 1, j + 1])
