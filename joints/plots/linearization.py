"""Figures of linearization in the style of the paper's Fig. 13: tangent planes at the Earth
and space states on the force-state surface, and the secant curves k_eq(A), c_eq(A).

Every ``plot_*`` function takes a result (and the law) and an optional axes, draws on it and
returns the artists; :func:`plot_earth_space` composes them into one figure for a study or
the CLI, which decide the file name.  Axes in mm and mm/s as in :mod:`joints.plots.maps`.

Examples
--------
>>> from joints.laws.surface import Surface
>>> from joints.laws.terms import Linear, Cubic
>>> s = Surface((Linear(k=8000.0, c=5.0), Cubic(k3=4.5e9)), valid=((-3e-3, 3e-3), (-0.4, 0.4)))
>>> fig = plot_earth_space(s, preload=19.62, frequency=20.0)
>>> len(fig.axes) >= 4
True
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure
from numpy.typing import ArrayLike

from joints.errors import InputError
from joints.laws.table import Table
from joints.linearize.linearization import Law, Linearization, Sweep, secant_sweep, valid_range
from joints.linearize.reference import EarthSpace, StateLinearization, earth_vs_space
from joints.plots.maps import axes3d, quad_surface

MM = 1e3  # m -> mm on the axes
X_LABEL = "displacement x [mm]"
V_LABEL = "velocity v [mm/s]"
F_LABEL = "joint force f(x, v) [N]"
COLOURS = {"earth": "tab:red", "space": "tab:blue"}
LABELS = {"earth": "Earth IC (1 g)", "space": "Space IC (orbit)"}


def _colour(name: str, i: int) -> str:
    return COLOURS.get(name, f"C{i + 2}")


def _label(name: str) -> str:
    return LABELS.get(name, name)


def _ranges(law: Law, x_range: Any, v_range: Any) -> tuple[tuple[float, float], tuple[float, float]]:
    rng = valid_range(law)
    xr = x_range if x_range is not None else (None if rng is None else rng[0])
    vr = v_range if v_range is not None else (None if rng is None else rng[1])
    if xr is None or vr is None:
        raise InputError("plot: the law states no valid range; give x_range and v_range")
    return (float(xr[0]), float(xr[1])), (float(vr[0]), float(vr[1]))


def _states(states: Mapping[str, Linearization | StateLinearization] | EarthSpace
            ) -> list[tuple[str, Linearization]]:
    if isinstance(states, EarthSpace):
        states = {"earth": states.earth, "space": states.space}
    out = []
    for name, s in states.items():
        out.append((name, s.tangent if isinstance(s, StateLinearization) else s))
    return out


def plot_tangent_planes(law: Law, states: Mapping[str, Linearization | StateLinearization] | EarthSpace,
                        ax: Axes | None = None, *, x_range: tuple[float, float] | None = None,
                        v_range: tuple[float, float] | None = None, n: int = 33, patch: float = 0.14,
                        elev: float = 24.0, azim: float = -125.0, title: str | None = None) -> list[Any]:
    """The force-state surface with the tangent plane at each reference state (paper Fig. 13).

    The plane at ``(x0, v0)`` is ``f0 + k (x - x0) + c (v - v0)`` over a patch of ``patch``
    times the range on each side.  Where a slope is undefined (a friction step at v = 0) the
    patch keeps only the defined direction (a line) and the legend says so.

    Parameters
    ----------
    law : Surface or Table   a table is drawn as its cell values at the cell centres
    states : mapping name -> tangent Linearization (or StateLinearization), or an EarthSpace
    ax : 3-D axes, optional
    x_range, v_range : (float, float), optional  [m], [m/s]   default: the law's valid range
    n : int   grid points per axis for a surface
    patch : float   half-size of each plane patch as a fraction of the ranges

    Returns
    -------
    list of artists
    """
    ax3 = axes3d(ax, size=(7.0, 5.6))
    xr, vr = _ranges(law, x_range, v_range)
    if isinstance(law, Table):
        X, V = np.meshgrid(law.x, law.v, indexing="ij")
        Z = np.where(law.valid, law.force_grid, np.nan)
    else:
        X, V = np.meshgrid(np.linspace(*xr, n), np.linspace(*vr, n), indexing="ij")
        Z = np.asarray(law.force(X, V), float)
    arts: list[Any] = [quad_surface(ax3, X * MM, V * MM, Z, cmap="Greys", alpha=0.45,
                                    edgecolor="0.45", linewidth=0.25, zorder=1)]
    hx, hv = patch * (xr[1] - xr[0]), patch * (vr[1] - vr[0])
    for i, (name, t) in enumerate(_states(states)):
        col = _colour(name, i)
        k = t.k if math.isfinite(t.k) else None
        c = t.c if math.isfinite(t.c) else None
        px = np.linspace(t.x0 - hx, t.x0 + hx, 2) if k is not None else np.array([t.x0, t.x0])
        pv = np.linspace(t.v0 - hv, t.v0 + hv, 2) if c is not None else np.array([t.v0, t.v0])
        PX, PV = np.meshgrid(px, pv, indexing="ij")
        PZ = t.f0 + (k or 0.0) * (PX - t.x0) + (c or 0.0) * (PV - t.v0)
        ks = f"{t.k:.4g} N/m" if k is not None else "undefined"
        cs = f"{t.c:.4g} N s/m" if c is not None else "undefined (step)"
        lab = f"{_label(name)}: k = {ks}, c = {cs}"
        if k is not None and c is not None:
            arts.append(ax3.plot_surface(PX * MM, PV * MM, PZ, color=col, alpha=0.75, shade=False, zorder=3))
        else:
            arts += ax3.plot(PX.ravel() * MM, PV.ravel() * MM, PZ.ravel(), color=col, linewidth=3.0, zorder=3)
        arts += ax3.plot([t.x0 * MM], [t.v0 * MM], [t.f0], "o", color=col, markersize=6,
                        markeredgecolor="k", zorder=4, label=lab)
    ax3.set_xlabel(X_LABEL, labelpad=6)
    ax3.set_ylabel(V_LABEL, labelpad=6)
    ax3.set_zlabel(F_LABEL, labelpad=6)
    ax3.view_init(elev=elev, azim=azim)
    ax3.set_box_aspect(None, zoom=0.86)  # keeps the z label inside a narrow panel
    ax3.tick_params(labelsize=8)
    ax3.legend(loc="upper left", fontsize=8)
    if title:
        ax3.set_title(title)
    return arts


def plot_static_states(law: Law, result: EarthSpace, ax: Axes | None = None, *,
                       x_range: tuple[float, float] | None = None,
                       v_range: tuple[float, float] | None = None, title: str | None = None) -> list[Any]:
    """The v = 0 plane: force vs displacement near rest, the loads, bands and tangent lines.

    Drawn: ``f(x, 0)`` (black), ``f(x, +-v_s)`` just above and below rest (``v_s`` = 2 % of
    the velocity range; they split where the law has friction), the 1 g load and the zero
    load (dotted), the stick band of each state (shaded) and the tangent line ``k (x - x0)``.
    """
    if ax is None:
        ax = Figure(figsize=(6.4, 4.8), layout="constrained").add_subplot()
    xr, vr = _ranges(law, x_range, v_range)
    xs = np.linspace(*xr, 401)
    vs = 0.02 * max(abs(vr[0]), abs(vr[1]))
    arts: list[Any] = []
    arts += ax.plot(xs * MM, law.force(xs, vs), color="0.55", linewidth=0.9, linestyle="--",
                    label=f"f(x, +-{vs * MM:.3g} mm/s)")
    arts += ax.plot(xs * MM, law.force(xs, -vs), color="0.55", linewidth=0.9, linestyle="--")
    arts += ax.plot(xs * MM, law.force(xs, 0.0), color="k", linewidth=1.4, label="f(x, 0)")
    span = xr[1] - xr[0]
    for i, s in enumerate((result.earth, result.space)):
        col = _colour(s.name, i)
        st, t = s.state, s.tangent
        arts.append(ax.axhline(st.load, color=col, linestyle=":", linewidth=1.0))
        if st.band[1] > st.band[0]:
            arts.append(ax.axvspan(st.band[0] * MM, st.band[1] * MM, color=col, alpha=0.12,
                                   label=f"{_label(s.name)} stick band" if st.set_valued
                                   else f"{_label(s.name)} ideal-friction band"))
        if math.isfinite(t.k):
            lx = np.array([st.x0 - 0.12 * span, st.x0 + 0.12 * span])
            arts += ax.plot(lx * MM, t.f0 + t.k * (lx - st.x0), color=col, linewidth=2.4)
        arts += ax.plot([st.x0 * MM], [t.f0], "o", color=col, markeredgecolor="k",
                        label=f"{_label(s.name)}: x0 = {st.x0 * MM:.4g} mm, load {st.load:.4g} N")
    ax.set_xlabel(X_LABEL)
    ax.set_ylabel(F_LABEL)
    ax.grid(True, linewidth=0.3, alpha=0.5)
    ax.legend(fontsize=7, loc="upper left")
    if title:
        ax.set_title(title)
    return arts


def plot_secant_curves(sweeps: Mapping[str, Sweep], axes: Sequence[Axes] | None = None, *,
                       tangents: Mapping[str, Linearization] | None = None) -> list[Any]:
    """The secant curves k_eq(A) and c_eq(A) of each sweep, on two axes.

    Parameters
    ----------
    sweeps : mapping name -> Sweep   e.g. {"earth": .., "space": ..}
    axes : (axes for k_eq, axes for c_eq), optional
    tangents : mapping name -> tangent Linearization, optional   drawn as dashed levels (the
        small-amplitude limit of the secant for a smooth law)

    Returns
    -------
    list of artists
    """
    if axes is None:
        fig = Figure(figsize=(9.0, 3.8), layout="constrained")
        axes = fig.subplots(1, 2)
    ax_k, ax_c = axes
    arts: list[Any] = []
    marked = False
    styles: tuple[dict[str, Any], ...] = (
        {"linestyle": "-", "marker": "o", "markersize": 4.5, "linewidth": 2.2},
        {"linestyle": "--", "marker": "s", "markersize": 2.5, "linewidth": 1.2})
    for i, (name, sw) in enumerate(sweeps.items()):
        col = _colour(name, i)
        A = sw.amplitude * MM
        for ax, y, s in ((ax_k, sw.k, sw.k_std), (ax_c, sw.c, sw.c_std)):
            # the second curve is drawn thinner on top, so equal curves both stay visible
            arts += ax.plot(A, y, color=col, label=f"{_label(name)} (x0 = {sw.x0 * MM:.3g} mm)",
                            **styles[min(i, 1)])
            if np.any(np.isfinite(s) & (s > 0)):
                arts.append(ax.fill_between(A, y - 2 * s, y + 2 * s, color=col, alpha=0.15, linewidth=0))
            if not np.all(sw.in_range):
                out = ~sw.in_range
                arts += ax.plot(A[out], y[out], "x", color="k", markersize=5, zorder=5,
                                label="orbit leaves the valid range" if ax is ax_k and not marked else None)
                marked = True
        if tangents and name in tangents:
            t = tangents[name]
            for ax, val in ((ax_k, t.k), (ax_c, t.c)):
                if math.isfinite(val):
                    arts.append(ax.axhline(val, color=col, linestyle="--", linewidth=0.9))
    freq = next(iter(sweeps.values())).frequency if sweeps else float("nan")
    ax_k.set_ylabel("secant stiffness k_eq [N/m]")
    ax_c.set_ylabel("secant damping c_eq [N s/m]")
    # Resolution floor of the axes: stiffness to 1e-3 of itself, damping to a loss factor of
    # 1e-3 (c = 1e-3 k / w); a flat or zero curve would otherwise be blown up to rounding noise.
    k_all = np.concatenate([sw.k for sw in sweeps.values()]) if sweeps else np.zeros(1)
    k_scale = float(np.nanmax(np.abs(k_all))) if np.any(np.isfinite(k_all)) else 1.0
    w = 2.0 * math.pi * freq if math.isfinite(freq) else 1.0
    for ax, key, floor in ((ax_k, "k", 1e-3 * k_scale), (ax_c, "c", 1e-3 * k_scale / w)):
        vals = np.concatenate([getattr(sw, key) for sw in sweeps.values()]) if sweeps else np.zeros(1)
        vals = vals[np.isfinite(vals)]
        if vals.size and floor > 0:
            lo, hi = float(np.min(vals)), float(np.max(vals))
            if hi - lo < 2 * floor:
                mid = 0.5 * (lo + hi)
                ax.set_ylim(mid - 2 * floor, mid + 2 * floor)
        ax.ticklabel_format(axis="y", useOffset=False)
        ax.set_xlabel("amplitude A [mm]")
        ax.grid(True, linewidth=0.3, alpha=0.5)
        ax.set_title(f"first harmonic at {freq:.4g} Hz (dashed: tangent)", fontsize=9)
    ax_k.legend(fontsize=7)
    return arts


def default_amplitudes(law: Law, centres: Sequence[float], frequency: float, n: int = 25,
                       x_range: tuple[float, float] | None = None,
                       v_range: tuple[float, float] | None = None) -> np.ndarray:
    """Amplitudes [m] for sweeps about ``centres``, up to the largest orbit in the valid range.

    ``A_max = min(max over centres of the distance to the nearer x-range end, v limit / w)``;
    returns ``n`` values from ``A_max / n`` to ``A_max``.  Orbits about a centre nearer the
    range end than ``A_max`` leave the range; their secants say so (``in_range``).
    """
    xr, vr = _ranges(law, x_range, v_range)
    # the roomiest state sets the scale; orbits of the others that leave the range are
    # computed all the same and marked as such on the plot
    a_max = max(min(c - xr[0], xr[1] - c) for c in centres)
    a_max = min(a_max, min(-vr[0], vr[1]) / (2.0 * math.pi * frequency))
    if not a_max > 0.0:
        raise InputError(f"no orbit about x0 = {list(centres)} m at {frequency:g} Hz stays in the valid "
                         f"range x in [{xr[0]:g}, {xr[1]:g}] m, v in [{vr[0]:g}, {vr[1]:g}] m/s; "
                         f"give amplitudes")
    return np.linspace(a_max / n, a_max, n)


def plot_earth_space(law: Law, preload: float, offload: float = 0.0, *, frequency: float,
                     amplitudes: ArrayLike | None = None, result: EarthSpace | None = None,
                     fig: Figure | None = None, title: str | None = None,
                     x_range: tuple[float, float] | None = None,
                     v_range: tuple[float, float] | None = None) -> Figure:
    """The paper's Fig. 13 for one joint: Earth (1 g) versus space linearization, one figure.

    Four panels: the force-state surface with the tangent planes at both states; the v = 0
    plane with the loads, stick bands and tangent lines; k_eq(A) and c_eq(A) about both states
    at ``frequency``.

    Parameters
    ----------
    law : Surface or Table
    preload : float  [N]   weight the joint carries in 1 g
    offload : float   fraction 0..1 of it carried by an off-loading suspension
    frequency : float  [Hz]   of the secant sweeps
    amplitudes : array (n,), optional  [m]   default :func:`default_amplitudes` (orbits in range)
    result : EarthSpace, optional   reuse a computed comparison
    fig : Figure, optional
    title : str, optional
    x_range, v_range : optional   plotting / sweep range when the law states none

    Returns
    -------
    Figure
    """
    es = result if result is not None else earth_vs_space(law, preload, offload)
    if amplitudes is None:
        amplitudes = default_amplitudes(law, [es.earth.state.x0, es.space.state.x0], frequency,
                                        x_range=x_range, v_range=v_range)
    sweeps = {"earth": secant_sweep(law, es.earth.state.x0, amplitudes, frequency),
              "space": secant_sweep(law, es.space.state.x0, amplitudes, frequency)}
    if fig is None:
        fig = Figure(figsize=(12.0, 9.0), layout="constrained")
    gs = fig.add_gridspec(2, 2, height_ratios=(1.25, 1.0))
    ax3 = fig.add_subplot(gs[0, 0], projection="3d")
    ax_p = fig.add_subplot(gs[0, 1])
    ax_k = fig.add_subplot(gs[1, 0])
    ax_c = fig.add_subplot(gs[1, 1])
    plot_tangent_planes(law, es, ax3, x_range=x_range, v_range=v_range,
                        title="force-state surface and tangent planes")
    plot_static_states(law, es, ax_p, x_range=x_range, v_range=v_range, title="rest (v = 0) plane")
    plot_secant_curves(sweeps, (ax_k, ax_c),
                       tangents={"earth": es.earth.tangent, "space": es.space.tangent})
    off = f", offload {offload:g}" if offload else ""
    fig.suptitle(title or f"Earth versus space linearization (preload {preload:g} N{off})")
    return fig
