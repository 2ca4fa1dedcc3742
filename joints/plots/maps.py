"""Figures of force-state maps in the paper's style: 3-D surfaces of cell means, their
projection on the v = 0 plane (force vs displacement), and residual maps.

Every function takes a result and an optional matplotlib axes, draws on it and returns the
artists; none calls pyplot or decides a file name.  Axes are labelled in mm and mm/s (the
paper's scale for a test article moving a few millimetres); forces in N.

Examples
--------
>>> import numpy as np
>>> from joints.identify.fsmap import force_state_map
>>> t = np.linspace(0.0, 2.0, 4001)
>>> x = 1e-3 * np.sin(np.pi * t / 2) * np.sin(2 * np.pi * 5 * t)
>>> v = np.gradient(x, t)
>>> arts = plot_surface(force_state_map(x, v, 8000 * x, grid=10))
>>> arts[0].axes.get_xlabel()
'displacement x [mm]'
"""

from __future__ import annotations

import os
from typing import Any

import numpy as np
from matplotlib.axes import Axes
from matplotlib.colors import Normalize, TwoSlopeNorm
from matplotlib.figure import Figure, SubFigure
from mpl_toolkits.mplot3d import Axes3D
from numpy.typing import ArrayLike

from joints.errors import InputError
from joints.identify.fsmap import ForceStateMap
from joints.io.files import atomic_open
from joints.io.jointfile import JointLaw

MM = 1e3  # m -> mm, m/s -> mm/s on the axes
MAX_TRACE = 3000  # samples of the raw trace drawn behind a projection
X_LABEL = "displacement x [mm]"
V_LABEL = "velocity v [mm/s]"
F_LABEL = "net force F - M a [N]"


def _axes(ax: Axes | None, three_d: bool, size: tuple[float, float] = (6.4, 4.8)) -> Axes:
    if ax is not None:
        return ax
    fig = Figure(figsize=size, layout="constrained")
    return fig.add_subplot(projection="3d") if three_d else fig.add_subplot()


def axes3d(ax: Axes | None, size: tuple[float, float] = (6.4, 4.8)) -> Any:
    """``ax`` checked to be 3-D (``projection="3d"``), or new 3-D axes of a new figure when None.

    Typed ``Any``: ``mpl_toolkits.mplot3d`` ships no type information.
    """
    a = _axes(ax, True, size)
    if not isinstance(a, Axes3D):
        raise InputError(f"ax must be 3-D axes (projection='3d'), got {type(a).__name__}")
    return a


def _centres(fsmap: ForceStateMap) -> tuple[np.ndarray, np.ndarray]:
    return np.meshgrid(fsmap.x, fsmap.v, indexing="ij")


def quad_surface(ax: Any, X: ArrayLike, Y: ArrayLike, Z: ArrayLike, *, cmap: str | None = None,
                 norm: Normalize | None = None, color: Any = None, **kwargs: Any) -> Any:
    """A 3-D surface of the grid cells with at least three finite corners (holes elsewhere).

    Used instead of ``plot_surface`` on a masked array: matplotlib builds ragged polygons for
    masked grids and projects their unused (uninitialised) vertices too, which can overflow
    and warn at draw time, at random.  Here every face is a quad (or a triangle, as a quad
    with a repeated corner) of finite numbers.

    Parameters
    ----------
    ax : 3-D axes
    X, Y, Z : arrays (nx, ny)   grid coordinates and heights (NaN: no data)
    cmap, norm : colour map and normalisation of the face colours by the mean height
    color : a single face colour instead of ``cmap``
    **kwargs : passed to :class:`mpl_toolkits.mplot3d.art3d.Poly3DCollection`

    Returns
    -------
    Poly3DCollection
    """
    from matplotlib import colormaps
    from mpl_toolkits.mplot3d.art3d import Poly3DCollection

    X, Y, Z = (np.asarray(a, float) for a in (X, Y, Z))
    corners = [(slice(None, -1), slice(None, -1)), (slice(1, None), slice(None, -1)),
               (slice(1, None), slice(1, None)), (slice(None, -1), slice(1, None))]
    quads = np.stack([np.stack([A[c] for c in corners], axis=-1) for A in (X, Y, Z)], axis=-1)
    quads = quads.reshape(-1, 4, 3)
    ok = np.isfinite(quads).all(axis=2)                      # (n_quads, 4) corners with data
    quads = quads[ok.sum(axis=1) >= 3].copy()                # full quads and triangles
    ok = ok[ok.sum(axis=1) >= 3]
    # a triangle as a quad whose missing corner repeats the next one (as plot_surface does
    # with a masked corner, the edge of the measured region is cut diagonally)
    rows, miss = np.nonzero(~ok)
    quads[rows, miss] = quads[rows, (miss + 1) % 4]
    if color is None:
        zc = quads[:, :, 2].mean(axis=1)
        nrm = norm or Normalize(*(np.percentile(zc, [1, 99]) if zc.size else (0.0, 1.0)))
        color = colormaps[cmap or "viridis"](nrm(zc))
    poly = Poly3DCollection(quads, facecolors=color, **kwargs)
    ax.add_collection3d(poly)
    finite = np.isfinite(Z)
    if finite.any():
        ax.auto_scale_xyz(X[finite], Y[finite], Z[finite], had_data=ax.has_data())
    return poly


def plot_surface(fsmap: ForceStateMap, ax: Axes | None = None, fitted: JointLaw | None = None,
                 *, title: str | None = None, cmap: str = "viridis",
                 elev: float = 28.0, azim: float = -125.0) -> list[Any]:
    """3-D force-state surface: the mean net force of every valid cell over (x, v).

    The paper's Figs. 6a-12a.  Cells with too few samples are left out (holes in the
    surface); ``fitted`` is drawn over it as a black wire frame at the same cell centres.

    Parameters
    ----------
    fsmap : ForceStateMap
    ax : 3-D axes, optional   (``projection="3d"``); a new figure when None
    fitted : joint law, optional   e.g. the fitted :class:`~joints.laws.surface.Surface`
    title : str, optional
    elev, azim : float  [deg]   view angles (default: x to the right, v into the page)

    Returns
    -------
    list of artists (the surface, the wire frame when drawn)
    """
    ax3 = axes3d(ax)
    X, V = _centres(fsmap)
    Z = np.where(fsmap.valid, fsmap.mean, np.nan)
    finite = Z[np.isfinite(Z)]
    norm = Normalize(*(np.percentile(finite, [1, 99]) if finite.size else (0.0, 1.0)))
    arts: list[Any] = [quad_surface(ax3, X * MM, V * MM, Z, cmap=cmap, norm=norm,
                                    edgecolor="0.25", linewidth=0.3, alpha=0.95)]
    if fitted is not None:
        F = np.where(fsmap.valid, fitted.force(X, V), np.nan)
        arts.append(ax3.plot_wireframe(X * MM, V * MM, np.ma.masked_invalid(F), color="k",
                                      linewidth=0.6, rstride=1, cstride=1))
    ax3.set_xlabel(X_LABEL, labelpad=6)
    ax3.set_ylabel(V_LABEL, labelpad=6)
    ax3.set_zlabel(F_LABEL, labelpad=6)
    ax3.view_init(elev=elev, azim=azim)
    ax3.set_box_aspect(None, zoom=0.88)  # room for the axis labels inside the figure
    ax3.tick_params(labelsize=8)
    if title:
        ax3.set_title(title, fontsize=10)
    return arts


def plot_projection(fsmap: ForceStateMap, ax: Axes | None = None,
                    fitted: JointLaw | None = None, *, samples: tuple[ArrayLike, ArrayLike]
                    | None = None, title: str | None = None, cmap: str = "coolwarm",
                    colorbar: bool = True) -> list[Any]:
    """Force vs displacement: the force-state map projected on the v = 0 plane.

    The paper's Figs. 6b and 12b.  Each velocity column of cells is a line of cell means
    against x, coloured by its velocity (blue: moving in -x, red: +x), so friction shows as
    a split between the red and blue lines and contact stiffness as the slope at the ends.
    ``fitted`` adds the fitted law at the same cells (dashed black); ``samples = (x, f)``
    draws the raw net-force trace behind in grey (the loops of Fig. 12b).

    Parameters
    ----------
    fsmap : ForceStateMap
    ax : axes, optional
    fitted : joint law, optional
    samples : (x [m], f_net [N]), optional   a contiguous stretch of at most
        :data:`MAX_TRACE` around the largest displacement is drawn
    title : str, optional
    colorbar : bool   add a velocity colour bar

    Returns
    -------
    list of artists
    """
    ax = _axes(ax, False)
    arts: list[Any] = []
    if samples is not None:
        xs, fs = (np.asarray(s, float) for s in samples)
        # a contiguous stretch around the largest displacement: the loops of a few cycles
        # at full amplitude stay readable (every cycle of a long record would paint the
        # plane grey)
        n = min(xs.size, MAX_TRACE)
        i0 = int(np.clip(int(np.argmax(np.abs(xs))) - n // 2, 0, xs.size - n))
        arts += ax.plot(xs[i0:i0 + n] * MM, fs[i0:i0 + n], color="0.75", linewidth=0.4,
                        alpha=0.7, zorder=0, label="samples")
    vmax = max(abs(fsmap.v_range[0]), abs(fsmap.v_range[1])) * MM
    norm = TwoSlopeNorm(0.0, -vmax, vmax)
    import matplotlib as mpl

    cm = mpl.colormaps[cmap]
    X, V = _centres(fsmap)
    F = None if fitted is None else fitted.force(X, V)
    for j, vj in enumerate(fsmap.v):
        ok = fsmap.valid[:, j]
        if ok.sum() < 2:
            continue
        col = cm(norm(vj * MM))
        arts += ax.plot(fsmap.x[ok] * MM, fsmap.mean[ok, j], "-o", color=col, markersize=2.5,
                        linewidth=1.0)
        if F is not None:
            arts += ax.plot(fsmap.x[ok] * MM, F[ok, j], "--", color="k", linewidth=0.6,
                            alpha=0.55)
    if colorbar:
        sm = mpl.cm.ScalarMappable(norm=norm, cmap=cm)
        arts.append(ax.figure.colorbar(sm, ax=ax, label=V_LABEL, shrink=0.9))
    if F is not None:
        from matplotlib.lines import Line2D

        ax.legend(handles=[Line2D([], [], color="0.3", marker="o", markersize=3,
                                  label="cell means (colour: v)"),
                           Line2D([], [], color="k", linestyle="--", label="fitted")],
                  loc="upper left", fontsize=8)
    ax.set_xlabel(X_LABEL)
    ax.set_ylabel(F_LABEL)
    ax.grid(True, linewidth=0.3, alpha=0.5)
    if title:
        ax.set_title(title, fontsize=10)
    return arts


def plot_residual_map(resmap: ForceStateMap, ax: Axes | None = None, *,
                      title: str | None = None, cmap: str = "RdBu_r") -> list[Any]:
    """Mean residual per cell as a 2-D colour map over (x, v); grey where too few samples.

    Parameters
    ----------
    resmap : ForceStateMap   of the residual (:func:`joints.identify.fsmap.residual_map`)
    ax : axes, optional
    title : str, optional

    Returns
    -------
    list of artists (the mesh and its colour bar)
    """
    ax = _axes(ax, False)
    R = np.ma.masked_where(~resmap.valid, resmap.mean).T
    lim = float(np.max(np.abs(R))) if R.count() else 1.0
    lim = lim if lim > 0 else 1.0
    ax.set_facecolor("0.85")
    mesh = ax.pcolormesh(resmap.x_edges * MM, resmap.v_edges * MM, R, cmap=cmap,
                         vmin=-lim, vmax=lim, shading="flat")
    cb = ax.figure.colorbar(mesh, ax=ax, label="mean residual [N]")
    ax.set_xlabel(X_LABEL)
    ax.set_ylabel(V_LABEL)
    if title:
        ax.set_title(title, fontsize=10)
    return [mesh, cb]


def save_png(fig: Figure | SubFigure, path: str | os.PathLike[str], dpi: int = 130) -> None:
    """Write a figure (a subfigure: its whole figure) as PNG atomically (never half-written)."""
    root = fig.figure if isinstance(fig, SubFigure) else fig
    with atomic_open(path, "wb") as fh:
        root.savefig(fh, format="png", dpi=dpi)
