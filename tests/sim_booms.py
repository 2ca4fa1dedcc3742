"""Booms shared by the time-integration tests (test_simulate, test_compiled, test_energy_balance,
test_cli_simulate): smooth and non-smooth chains with every term type and a table."""

from __future__ import annotations

import numpy as np

from joints.laws.surface import Surface
from joints.laws.table import Table
from joints.laws.terms import Constant, Coulomb, Cubic, Deadband, Linear, QuadraticDamping
from structure.boom import Boom, Link


def linear_chain(n: int = 3, base: str = "fixed", g: float = 0.0) -> Boom:
    """Linear springs and dampers (exact answers by the matrix exponential)."""
    masses = tuple(1.0 + 0.5 * i for i in range(n))
    links = tuple(Link(Surface((Linear(k=4.0e4 / (1 + i), c=3.0 + i),)), kind="linear")
                  for i in range(n))
    return Boom(masses, links, base=base, base_mass=20.0 if base == "free" else None, g=g)


def smooth_table(extrapolation: str = "linear") -> Table:
    """A table of a smooth law sampled on a fine grid: k d + k3 d^3 + c w."""
    xc = np.linspace(-0.02, 0.02, 41)
    vc = np.linspace(-2.0, 2.0, 41)
    f = 2.0e4 * xc[:, None] + 5.0e7 * xc[:, None] ** 3 + 4.0 * vc[None, :]
    return Table.from_cells(xc, vc, f, extrapolation=extrapolation)


def smooth_boom(base: str = "fixed", g: float = 0.0) -> Boom:
    """Smooth nonlinear laws only: linear, cubic, quadratic damping, constant, a table."""
    links = (
        Link(Surface((Linear(k=3.0e4, c=4.0), Cubic(k3=2.0e8)))),
        Link(Surface((Linear(k=1.5e4, c=2.0),)), kind="linear"),
        Link(smooth_table()),
        Link(Surface((Linear(k=2.0e4, c=1.0), QuadraticDamping(c2=30.0), Constant(f0=0.5)))),
    )
    return Boom((2.0, 1.5, 1.0, 0.8), links, base=base,
                base_mass=50.0 if base == "free" else None, g=g)


def nonsmooth_boom(base: str = "fixed", g: float = 0.0, table_extrapolation: str = "clamp") -> Boom:
    """Every term type, Coulomb steps and deadband contacts included, and a table."""
    links = (
        Link(Surface((Linear(k=3.0e4, c=4.0), Coulomb(fc=8.0)))),
        Link(Surface((Linear(k=1.0e4, c=1.0), Deadband(gap=1.0e-3, k=5.0e4, c=10.0)))),
        Link(smooth_table(table_extrapolation)),
        Link(Surface((Linear(k=2.0e4, c=2.0), Cubic(k3=1.0e8), Coulomb(fc=3.0, v_slip=0.05),
                      QuadraticDamping(c2=20.0), Constant(f0=0.2)))),
    )
    return Boom((2.0, 1.5, 1.0, 0.8), links, base=base,
                base_mass=50.0 if base == "free" else None, g=g)
