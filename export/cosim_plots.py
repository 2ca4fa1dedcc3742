"""Figures of co-simulation results: overlays against a reference and the error against the step.

Plot functions take results and an optional ``ax`` and return the artists; the caller
(``cases/``, the CLI) decides where figures go.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure
from numpy.typing import ArrayLike


def _axes(ax: Axes | None) -> Axes:
    if ax is None:
        ax = Figure(figsize=(7.0, 4.0), layout="constrained").add_subplot()
    return ax


def plot_overlay(reference: tuple[ArrayLike, ArrayLike], runs: Mapping[str, tuple[ArrayLike,
                 ArrayLike]], ax: Axes | None = None, *, ylabel: str = "tip displacement [mm]",
                 scale: float = 1e3, reference_label: str = "reference") -> list[Any]:
    """Histories ``(t [s], y)`` of several runs over a reference, ``y`` scaled by ``scale``."""
    ax = _axes(ax)
    t, y = (np.asarray(a, float) for a in reference)
    artists = ax.plot(t, scale * y, color="black", lw=2.2, alpha=0.35, label=reference_label)
    for name, (tr, yr) in runs.items():
        artists += ax.plot(np.asarray(tr), scale * np.asarray(yr), lw=1.0, label=name)
    ax.set_xlabel("time [s]")
    ax.set_ylabel(ylabel)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    return artists


def plot_difference(runs: Mapping[str, tuple[ArrayLike, ArrayLike]], ax: Axes | None = None, *,
                    ylabel: str = "|difference| [m]", floor: float = 1e-18) -> list[Any]:
    """Absolute differences ``(t [s], |e|)`` on a log scale (zeros shown at ``floor``)."""
    ax = _axes(ax)
    artists = []
    for name, (t, e) in runs.items():
        e = np.abs(np.asarray(e, float))
        top = float(np.max(e)) if e.size else 0.0
        label = f"{name} (max {top:.2g})" if top > 0 else f"{name} (identical: 0, drawn at {floor:g})"
        artists += ax.semilogy(np.asarray(t), np.maximum(e, floor), lw=1.0, label=label)
    ax.set_xlabel("time [s]")
    ax.set_ylabel(ylabel)
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=8)
    return artists


def plot_step_convergence(steps: Sequence[float], errors: Sequence[float], ax: Axes | None = None,
                          *, order: float | None = None, internal_step: float | None = None,
                          label: str = "co-simulation") -> list[Any]:
    """Error against the communication step on log-log axes, with a first-order guide."""
    ax = _axes(ax)
    h = np.asarray(steps, float)
    e = np.asarray(errors, float)
    artists = ax.loglog(h * 1e3, e, "o-", label=label + (f" (order {order:.2f})" if order else ""))
    guide = e[-1] * h / h[-1]
    artists += ax.loglog(h * 1e3, guide, "k--", lw=0.8, label="first order")
    if internal_step is not None:
        artists.append(ax.axvline(internal_step * 1e3, color="gray", lw=0.8, ls=":",
                                  label="FMU internal step"))
    ax.set_xlabel("communication step H [ms]")
    ax.set_ylabel("max |x - x_monolithic| / max |x_monolithic|")
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=8)
    return artists
