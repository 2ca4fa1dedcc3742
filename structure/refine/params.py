"""A joint law's parameters (and the test mass) as one scaled vector with bounds, and back.

Refinement works on a vector ``theta`` of plain numbers.  This module builds it from a law
generically -- every parameter of every term, as the term names them (``term.PARAMS``),
non-negative ones bounded below by zero (``term.NONNEGATIVE``), changed through
``term.replace`` -- so a term type added to the registry later is refined without a line
here.  A lookup table is refined through a coarse correction grid laid over its cells
(bilinear onto the cell centres), smoothed by a Laplacian penalty.

Each parameter has a scale (its magnitude, else its standard error): the optimiser works in
``theta / scale``, so parameters of very different units step alike.

Examples
--------
>>> from joints.laws.surface import Surface
>>> from joints.laws.terms import Linear, Cubic
>>> p = surface_parameters(Surface((Linear(k=9000.0, c=5.0), Cubic(k3=4e8))), 2.0, True)
>>> p.names
('linear.k', 'linear.c', 'cubic.k3', 'test_mass')
>>> law, m = p.build(p.values * 1.01)
>>> round(law.terms[1].k3 / 4e8, 6), round(m, 6)
(1.01, 2.02)
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from joints.checks import positive
from joints.errors import InputError
from joints.laws.base import term_labels
from joints.laws.surface import Surface
from joints.laws.table import Table

Array = NDArray[np.float64]
MASS = "test_mass"
#: lower bound of the test mass, as a fraction of its starting value (it must stay > 0)
MASS_FLOOR = 1e-3
#: default correction grid over a table (nodes in x and v)
TABLE_GRID = (6, 6)
#: default weight of the table's Laplacian penalty (module docstring of structure.refine.fit)
TABLE_SMOOTH = 0.1


@dataclass(frozen=True, eq=False)
class Parameters:
    """The free parameters of a law (and mass) and how to rebuild the law from them.

    Parameters
    ----------
    names : tuple of str   ``"<term>.<param>"`` (``"<term>#2.<param>"`` for a second term of
        a type), ``"cell[i,j]"`` for a table correction node, ``"test_mass"``
    units : tuple of str
    values : ndarray (p,)   starting values [SI units]
    scale : ndarray (p,)    typical magnitude of each (> 0)
    lower, upper : ndarray (p,)   bounds
    held : tuple of str    parameters kept fixed, each with the reason
    law : Surface or Table   the starting law
    mass : float  [kg]     the starting (or given) test mass
    """

    names: tuple[str, ...]
    units: tuple[str, ...]
    values: Array
    scale: Array
    lower: Array
    upper: Array
    held: tuple[str, ...]
    law: Surface | Table
    mass: float
    _slots: tuple[tuple[int, str], ...] = field(default=(), repr=False)
    _basis: Array | None = field(default=None, repr=False)
    _laplacian: Array | None = field(default=None, repr=False)
    smooth: float = 0.0

    @property
    def size(self) -> int:
        """Number of free parameters."""
        return len(self.names)

    @property
    def estimates_mass(self) -> bool:
        """True when the test mass is among the free parameters."""
        return MASS in self.names

    def build(self, theta: Array) -> tuple[Surface | Table, float]:
        """The law and test mass [kg] at ``theta``."""
        th = np.asarray(theta, float)
        mass = float(th[self.names.index(MASS)]) if self.estimates_mass else self.mass
        if isinstance(self.law, Table):
            assert self._basis is not None
            nc = self._basis.shape[1]
            corr = (self._basis @ th[:nc]).reshape(self.law.force_grid.shape)
            return self.law.replace(force_grid=self.law.force_grid + corr), mass
        terms = list(self.law.terms)
        changes: dict[int, dict[str, float]] = {}
        for (i, p), val in zip(self._slots, th, strict=False):
            changes.setdefault(i, {})[p] = float(val)
        for i, ch in changes.items():
            terms[i] = terms[i].replace(**ch)
        return Surface(tuple(terms), self.law.valid), mass

    def penalty(self, theta: Array) -> Array:
        """Smoothness rows ``sqrt(smooth) * L c / scale`` of a table correction (else empty)."""
        if self._laplacian is None:
            return np.zeros(0)
        nc = self._laplacian.shape[1]
        return np.sqrt(self.smooth) * (self._laplacian @ (np.asarray(theta)[:nc] / self.scale[:nc]))


def _labels(surface: Surface) -> list[str]:
    return term_labels(surface.terms)


def _check_mass(mass: Any) -> float:
    return positive("mass", mass, "kg")


def surface_parameters(surface: Surface, mass: float, estimate_mass: bool,
                       hold: tuple[str, ...] | list[str] = ()) -> Parameters:
    """Every parameter of every term of ``surface`` (and the mass) as a free parameter.

    A parameter is held (kept as it is) when named in ``hold`` or when both its value and
    its standard error are zero (nothing gives it a scale: a microslip width of 0 is a
    sharp step, not a small number to vary).

    Parameters
    ----------
    surface : Surface
    mass : float  [kg]   test mass (starting value when estimated)
    estimate_mass : bool   refine the mass too
    hold : names (``"linear.c"``, ``"test_mass"``) to keep fixed
    """
    if not isinstance(surface, Surface):
        raise InputError(f"surface_parameters: expected a Surface, got {type(surface).__name__}")
    mass = _check_mass(mass)
    labels = _labels(surface)
    known = {f"{lab}.{p}" for lab, t in zip(labels, surface.terms, strict=True) for p in t.PARAMS}
    known.add(MASS)
    bad = [h for h in hold if h not in known]
    if bad:
        raise InputError(f"hold: unknown parameter(s) {bad} (known: {', '.join(sorted(known))})")
    names, units, vals, scale, lo, hi, slots, held = [], [], [], [], [], [], [], []
    for i, (lab, t) in enumerate(zip(labels, surface.terms, strict=True)):
        for p in t.PARAMS:
            name = f"{lab}.{p}"
            val = float(getattr(t, p))
            sd = float(t.std.get(p, 0.0))
            if name in hold:
                held.append(f"{name} (asked)")
                continue
            s = abs(val) if val != 0.0 else sd
            if not s > 0:
                held.append(f"{name} (zero, without a scale)")
                continue
            names.append(name)
            units.append(t.UNITS.get(p, ""))
            vals.append(val)
            scale.append(s)
            lo.append(0.0 if p in t.NONNEGATIVE else -np.inf)
            hi.append(np.inf)
            slots.append((i, p))
    if estimate_mass and MASS not in hold:
        names.append(MASS)
        units.append("kg")
        vals.append(mass)
        scale.append(mass)
        lo.append(MASS_FLOOR * mass)
        hi.append(np.inf)
    elif estimate_mass:
        held.append(f"{MASS} (asked)")
    if not names:
        raise InputError("refine: no free parameter (every one is held or zero)")
    return Parameters(tuple(names), tuple(units), np.array(vals), np.array(scale), np.array(lo),
                      np.array(hi), tuple(held), surface, mass, tuple(slots))


def _hat(c: Array, nodes: Array) -> Array:
    """Piecewise-linear interpolation weights (len(c), len(nodes)) of ``c`` on ``nodes``."""
    w = np.zeros((c.size, nodes.size))
    i = np.clip(np.searchsorted(nodes, c) - 1, 0, nodes.size - 2)
    s = np.clip((c - nodes[i]) / (nodes[i + 1] - nodes[i]), 0.0, 1.0)
    w[np.arange(c.size), i] = 1.0 - s
    w[np.arange(c.size), i + 1] += s
    return w


def _laplacian_1d(n: int) -> Array:
    if n < 3:
        return np.zeros((0, n))
    d = np.zeros((n - 2, n))
    for r in range(n - 2):
        d[r, r:r + 3] = (1.0, -2.0, 1.0)
    return d


def table_parameters(table: Table, mass: float, estimate_mass: bool,
                     grid: tuple[int, int] = TABLE_GRID, smooth: float = TABLE_SMOOTH) -> Parameters:
    """A correction of ``table`` on a ``grid`` of nodes over its cells, and the mass.

    The correction at the table's cell centres is the bilinear interpolant of the node
    values; the nodes span the cell centres evenly.  The penalty rows are the second
    differences of the node values along x and along v (the discrete Laplacian's two
    parts), relative to the table's RMS force, times ``sqrt(smooth)``.

    Parameters
    ----------
    table : Table
    mass : float  [kg]
    estimate_mass : bool
    grid : (int, int)   correction nodes in x and v (>= 2 each, at most the table's cells)
    smooth : float   weight of the penalty (>= 0)
    """
    if not isinstance(table, Table):
        raise InputError(f"table_parameters: expected a Table, got {type(table).__name__}")
    mass = _check_mass(mass)
    gx, gv = (int(g) for g in grid)
    nx, nv = table.force_grid.shape
    if not (2 <= gx <= nx and 2 <= gv <= nv):
        raise InputError(f"table correction grid must be 2..{nx} x 2..{nv} nodes, got {grid!r}")
    if not (np.isfinite(smooth) and smooth >= 0):
        raise InputError(f"smooth must be >= 0, got {smooth!r}")
    wx = _hat(table.x, np.linspace(table.x[0], table.x[-1], gx))
    wv = _hat(table.v, np.linspace(table.v[0], table.v[-1], gv))
    basis = np.asarray(np.kron(wx, wv), dtype=float)  # (nx*nv, gx*gv), row-major cells and nodes
    lap = np.vstack([np.kron(_laplacian_1d(gx), np.eye(gv)), np.kron(np.eye(gx), _laplacian_1d(gv))])
    f_scale = float(np.sqrt(np.mean(table.force_grid ** 2))) or 1.0
    names = [f"cell[{i},{j}]" for i in range(gx) for j in range(gv)]
    nc = len(names)
    vals, scale = [0.0] * nc, [f_scale] * nc
    lo, hi = [-np.inf] * nc, [np.inf] * nc
    units = ["N"] * nc
    if estimate_mass:
        names.append(MASS)
        units.append("kg")
        vals.append(mass)
        scale.append(mass)
        lo.append(MASS_FLOOR * mass)
        hi.append(np.inf)
    return Parameters(tuple(names), tuple(units), np.array(vals), np.array(scale), np.array(lo),
                      np.array(hi), (), table, mass, (), basis, lap, float(smooth))


def parameters(law: Surface | Table, mass: float, estimate_mass: bool, *,
               hold: tuple[str, ...] | list[str] = (), table_grid: tuple[int, int] = TABLE_GRID,
               smooth: float = TABLE_SMOOTH) -> Parameters:
    """:func:`surface_parameters` or :func:`table_parameters`, by the law's kind."""
    if isinstance(law, Table):
        if hold:
            raise InputError("hold: a table's correction has no named parameters to hold")
        return table_parameters(law, mass, estimate_mass, table_grid, smooth)
    return surface_parameters(law, mass, estimate_mass, hold)
