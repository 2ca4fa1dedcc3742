"""Figures of the discrepancy workflow: residual maps, the ranked candidates, the gap shrinking.

Every function takes a result and an optional axes, draws and returns the artists; none
calls pyplot or chooses a file name.  Residual maps are drawn in the paper's style with
:mod:`joints.plots.maps` (3-D surface of cell means over the (x, v) grid, its projection on the
v = 0 plane, and a colour map), relabelled as residuals.

Examples
--------
>>> import numpy as np
>>> from structure.discover.compare import gap
>>> t = np.linspace(0.0, 1.0, 201)
>>> x = np.sin(2 * np.pi * 3 * t)[:, None]
>>> arts = plot_gap_windows(gap(t, 1.2 * x, x, x, x, 5), gap(t, 1.01 * x, x, x, x, 5))
>>> arts[0].patches[0].axes.get_ylabel()
'gap (normalised RMS error)'
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure

from joints.effects.library import Ranking
from joints.identify.residual import ResidualMap
from joints.plots.maps import MM, axes3d, plot_projection, plot_residual_map, plot_surface
from structure.discover.compare import Comparison, Gap

RESIDUAL_LABEL = "residual f_net - f_model [N]"
RESIDUAL_SHORT = "residual [N]"


def _axes(ax: Axes | None, three_d: bool = False, size: tuple[float, float] = (7.0, 4.2)) -> Axes:
    if ax is not None:
        return ax
    fig = Figure(figsize=size, layout="constrained")
    return fig.add_subplot(projection="3d") if three_d else fig.add_subplot()


def plot_residual_surface(rmap: ResidualMap, ax: Axes | None = None, *,
                          title: str | None = None, **kwargs: Any) -> list[Any]:
    """3-D residual force-state map: mean residual of every cell over (x, v) (paper style)."""
    ax3 = axes3d(ax, size=(7.0, 4.2))
    arts = plot_surface(rmap.map, ax3, title=title, **kwargs)
    ax3.set_zlabel(RESIDUAL_SHORT, labelpad=4)
    return arts


def plot_residual_projection(rmap: ResidualMap, ax: Axes | None = None, *,
                             title: str | None = None) -> list[Any]:
    """The residual map projected on the v = 0 plane: residual vs displacement, one line of
    cell means per velocity column (a step across v = 0 splits the red and blue lines)."""
    ax = _axes(ax)
    arts = plot_projection(rmap.map, ax, title=title)
    ax.set_ylabel(RESIDUAL_LABEL)
    return arts


def plot_residual_colormap(rmap: ResidualMap, ax: Axes | None = None, *,
                           title: str | None = None) -> list[Any]:
    """Mean residual per cell as a colour map over (x, v)."""
    return plot_residual_map(rmap.map, _axes(ax), title=title)


def residual_figure(rmap: ResidualMap, title: str | None = None,
                    units: tuple[str, str, str] | None = None, v_factor: float = 1.0) -> Figure:
    """A figure of one residual map: 3-D surface, v = 0 projection and colour map side by side.

    Parameters
    ----------
    rmap : ResidualMap
    title : str, optional   suptitle
    units : (x label, v label, force label), optional   relabel the axes (e.g. for a
        record in volts; the axes are drawn in thousandths of the record's unit)
    v_factor : float   the velocity ticks are divided by it (e.g. 1000 to show V/s where the
        axes are drawn in mV/s)
    """
    from matplotlib.ticker import FuncFormatter

    fig = Figure(figsize=(16.0, 4.8), layout="constrained")
    a3 = fig.add_subplot(1, 3, 1, projection="3d")
    a1 = fig.add_subplot(1, 3, 2)
    a2 = fig.add_subplot(1, 3, 3)
    plot_residual_surface(rmap, a3, title="residual force-state map")
    a3.set_box_aspect(None, zoom=0.82)   # room for the z label beside the box
    proj = plot_residual_projection(rmap, a1, title="projection on v = 0")
    _, cbar = plot_residual_colormap(rmap, a2, title="mean residual per cell")
    if units is not None:
        xl, vl, fl = units
        for ax in (a3, a1, a2):
            ax.set_xlabel(xl)
        a3.set_ylabel(vl)
        a2.set_ylabel(vl)
        a3.set_zlabel(fl, labelpad=4)
        a1.set_ylabel(fl)
        cbar.set_label(f"mean {fl}")
        vbar = next((a for a in proj if hasattr(a, "set_label") and hasattr(a, "ax")
                     and a.__class__.__name__ == "Colorbar"), None)
        if vbar is not None:
            vbar.set_label(vl)
    if v_factor != 1.0:
        fmt = FuncFormatter(lambda val, _pos: f"{val / v_factor:g}")
        a3.yaxis.set_major_formatter(fmt)
        a2.yaxis.set_major_formatter(fmt)
        if units is not None and vbar is not None:
            vbar.ax.yaxis.set_major_formatter(fmt)
    if title:
        fig.suptitle(title)
    return fig


def plot_ranking(ranking: Ranking, ax: Axes | None = None, *, title: str | None = None
                 ) -> list[Any]:
    """The ranked candidates: share of held-out residual variance each explains.

    Green: earns its place; grey: does not; hatched: not physical.  The score (held-out BIC
    change, negative is better) is written beside each bar.
    """
    ax = _axes(ax, size=(7.0, 0.45 * len(ranking.candidates) + 1.4))
    cands = list(ranking.candidates)[::-1]
    gains = [100.0 * max(c.gain, 0.0) for c in cands]
    colours = ["tab:green" if c.earns_place else "0.7" for c in cands]
    bars = ax.barh(range(len(cands)), gains, color=colours,
                   hatch=[None if c.valid else "//" for c in cands], edgecolor="0.3")
    ax.set_yticks(range(len(cands)), [c.effect.type for c in cands])
    for i, c in enumerate(cands):
        ax.text(gains[i] + 1.0, i, f"score {c.score:.3g}", va="center", fontsize=8)
    ax.set_xlim(0.0, 125.0)
    ax.set_xlabel("held-out residual variance explained [%]")
    ax.grid(True, axis="x", linewidth=0.3, alpha=0.5)
    if title:
        ax.set_title(title)
    return [bars]


def plot_overlay(measured: Comparison, old: Comparison, new: Comparison | None = None,
                 ax: Axes | None = None, *, node: int = 1, window: tuple[float, float] | None
                 = None, scale: float = MM, unit: str = "mm", title: str | None = None,
                 ylabel: str | None = None) -> list[Any]:
    """Displacement of one node: measured, old model and new model, over a time window.

    Parameters
    ----------
    measured : Comparison   whose ``x_meas`` is drawn (usually ``old``)
    old, new : Comparison   the models simulated against the same record
    node : int   1-based node
    window : (t0, t1), optional  [s]   time span drawn (default: all)
    scale, unit : float, str   displacement axis scale and unit (default mm)
    ylabel : str, optional   instead of "displacement x[node] [unit]"
    """
    ax = _axes(ax, size=(9.0, 3.6))
    t = measured.t
    sel = slice(None) if window is None else (t >= window[0]) & (t <= window[1])
    j = node - 1
    arts = ax.plot(t[sel], measured.x_meas[sel, j] * scale, color="k", linewidth=1.4,
                   label="measured")
    arts += ax.plot(old.t[sel], old.x_sim[sel, j] * scale, color="tab:red", linewidth=0.9,
                    linestyle="--", label=f"old model (gap {old.gap.overall:.3g})")
    if new is not None:
        arts += ax.plot(new.t[sel], new.x_sim[sel, j] * scale, color="tab:blue", linewidth=0.9,
                        label=f"new model (gap {new.gap.overall:.3g})")
    ax.set_xlabel("time t [s]")
    ax.set_ylabel(ylabel or f"displacement x[{node}] [{unit}]")
    ax.legend(loc="upper right", fontsize=8)
    ax.grid(True, linewidth=0.3, alpha=0.5)
    if title:
        ax.set_title(title)
    return arts


def plot_gap_windows(before: Gap, after: Gap | None = None, ax: Axes | None = None, *,
                     title: str | None = None) -> list[Any]:
    """The gap per time window before and after: where in time the model fails."""
    ax = _axes(ax, size=(7.0, 3.4))
    e = before.window_edges
    mid, width = 0.5 * (e[:-1] + e[1:]), np.diff(e)
    arts = [ax.bar(mid, before.windows, width=0.9 * width, color="tab:red", alpha=0.6,
                   label=f"before (overall {before.overall:.3g})")]
    if after is not None:
        arts.append(ax.bar(mid, after.windows, width=0.5 * width, color="tab:blue",
                           label=f"after (overall {after.overall:.3g})"))
    ax.set_xlabel("time t [s]")
    ax.set_ylabel("gap (normalised RMS error)")
    ax.set_yscale("log")
    ax.legend(fontsize=8, loc="lower right", framealpha=0.9)
    ax.grid(True, axis="y", which="both", linewidth=0.3, alpha=0.5)
    if title:
        ax.set_title(title)
    return arts


def plot_gap_levels(labels: Sequence[str], before: Sequence[float], after: Sequence[float],
                    ax: Axes | None = None, *, limit: float | None = None,
                    title: str | None = None, ylabel: str = "NRMS error of the output"
                    ) -> list[Any]:
    """Gap of the old and new model per record (e.g. per excitation level), log scale."""
    ax = _axes(ax, size=(7.0, 3.6))
    i = np.arange(len(labels))
    arts: list[Any] = [ax.bar(i - 0.2, before, width=0.4, color="tab:red", alpha=0.7, label="old model"),
                       ax.bar(i + 0.2, after, width=0.4, color="tab:blue", label="new model")]
    if limit is not None:
        arts.append(ax.axhline(limit, color="k", linestyle=":", linewidth=1.0,
                               label=f"{limit:.0%}"))
    ax.set_xticks(i, list(labels))
    ax.set_yscale("log")
    ax.set_ylabel(ylabel)
    ax.legend(fontsize=8)
    ax.grid(True, axis="y", which="both", linewidth=0.3, alpha=0.5)
    if title:
        ax.set_title(title)
    return arts


def overlay_figure(old: Comparison, new: Comparison | None = None, *, node: int = 1,
                   scale: float = MM, unit: str = "mm", title: str | None = None,
                   ylabel: str | None = None) -> Figure:
    """Measured, old and new model: the whole record above, and below a zoom on the time
    where the old model is furthest from the measurement (a few percent of the record)."""
    fig = Figure(figsize=(10.0, 6.4), layout="constrained")
    top, bottom = fig.subplots(2, 1)
    plot_overlay(old, old, new, top, node=node, scale=scale, unit=unit,
                 title=title or f"node {node}: measured and simulated", ylabel=ylabel)
    t = old.t
    err = np.abs(old.x_sim[:, node - 1] - old.x_meas[:, node - 1])
    i = int(np.argmax(err))
    half = 0.02 * (t[-1] - t[0])
    lo, hi = max(t[0], t[i] - half), min(t[-1], t[i] + half)
    plot_overlay(old, old, new, bottom, node=node, window=(lo, hi), scale=scale, unit=unit,
                 title=f"zoom on {lo:.3g} .. {hi:.3g} s, where the old model is furthest off",
                 ylabel=ylabel)
    top.axvspan(lo, hi, color="gold", alpha=0.3)
    return fig
