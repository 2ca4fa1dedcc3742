"""Figures of a time response: node motion, link forces, and the energy balance.

Each function takes a :class:`~structure.simulate.integrate.Response` and an optional matplotlib ``ax``
and returns the artists; only the CLI and ``cases/`` decide where figures go.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure

from joints.errors import InputError

if TYPE_CHECKING:
    from structure.simulate.integrate import Response

MM = 1e3


def _axes(ax: Axes | None, size: tuple[float, float] = (7.5, 4.0)) -> Axes:
    if ax is not None:
        return ax
    return Figure(figsize=size, layout="constrained").add_subplot()


def _node_labels(r: Response, nodes: list[int]) -> list[int]:
    return nodes if nodes else list(range(1, r.n_nodes + 1))


def plot_displacements(r: Response, ax: Axes | None = None, nodes: list[int] | None = None
                       ) -> list[Any]:
    """Node displacements ``x[i](t)`` [mm] against time [s]."""
    ax = _axes(ax)
    arts: list[Any] = []
    shown = _node_labels(r, nodes or [])
    for i in shown[:12]:
        arts += ax.plot(r.t, r.x[:, i - 1] * MM, linewidth=1.0, label=f"x[{i}]")
    ax.set_xlabel("time t [s]")
    ax.set_ylabel("displacement x [mm]")
    ax.set_title(f"node displacements ({r.state}, {r.method}, dt = {r.dt:.3g} s)")
    ax.grid(True, linewidth=0.3, alpha=0.5)
    ax.legend(fontsize=8, ncol=min(4, len(shown)))
    return arts


def plot_link_forces(r: Response, ax: Axes | None = None, links: list[int] | None = None
                     ) -> list[Any]:
    """Link forces ``link_force[j](t)`` [N] against time [s]."""
    ax = _axes(ax)
    arts: list[Any] = []
    shown = _node_labels(r, links or [])
    for j in shown[:12]:
        arts += ax.plot(r.t, r.link_force[:, j - 1], linewidth=1.0, label=f"link {j}")
    ax.set_xlabel("time t [s]")
    ax.set_ylabel("link force f [N]")
    ax.set_title("link forces")
    ax.grid(True, linewidth=0.3, alpha=0.5)
    ax.legend(fontsize=8, ncol=min(4, len(shown)))
    return arts


def plot_energy(r: Response, ax: Axes | None = None) -> list[Any]:
    """Energy balance [J]: work in against kinetic, stored, dissipated (and table) work.

    The residual ``W_in - dKE - W_joints`` is drawn too; it is the integration error.
    """
    ax = _axes(ax)
    e = r.energy
    if e is None:
        raise InputError("plot_energy: the response has no energy terms (energy=False)")
    ke = e.kinetic - e.kinetic[0]
    curves = [("work in (external + gravity)", e.work_in, "k", "-"),
              ("kinetic change", ke, "C0", "-"),
              ("stored (conservative terms)", e.stored.sum(1), "C1", "-"),
              ("dissipated", e.dissipated.sum(1), "C3", "-")]
    if np.any(e.unsplit != 0):
        curves.append(("tables (not split)", e.unsplit.sum(1), "C2", "-"))
    curves.append(("sum of the parts", ke + e.joint_work, "0.6", "--"))
    arts: list[Any] = []
    for label, y, colour, style in curves:
        arts += ax.plot(e.t, y, color=colour, linestyle=style, linewidth=1.0, label=label)
    ax.set_xlabel("time t [s]")
    ax.set_ylabel("energy [J]")
    ax.set_title(f"energy balance (largest residual {e.closure():.2e} of the energy scale)")
    ax.grid(True, linewidth=0.3, alpha=0.5)
    ax.legend(fontsize=8)
    return arts
