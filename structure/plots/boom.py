"""Figures of the boom: 1 g versus orbit link properties and modes, mode shapes, static
deflection, time responses.

Every function takes a result and an optional matplotlib axes, draws on it and returns the
artists; none calls pyplot or decides a file name (``cases/`` and the CLI do).  Figures are
built on :class:`matplotlib.figure.Figure`.  Per-joint figures in the paper's style (the
force-state surface with the tangent planes of both states, Fig. 13, and its v = 0
projection) come from :mod:`joints.plots.linearization` with
:meth:`structure.earthorbit.EarthOrbit.joint_states`.

Examples
--------
>>> from joints.laws.surface import Surface
>>> from joints.laws.terms import Linear, Cubic
>>> from structure.boom import Boom, Link
>>> from structure.earthorbit import earth_orbit
>>> boom = Boom((2.0, 1.0), (Link(Surface((Linear(k=8e3, c=2.0), Cubic(k3=4.5e9)))),
...                          Link(Surface((Linear(k=5e3, c=1.0),)), kind="linear")), g=9.81)
>>> fig = Figure()
>>> arts = plot_mode_comparison(earth_orbit(boom), fig.subplots(1, 2))
>>> fig.axes[0].get_ylabel(), len(fig.axes[0].patches)
('natural frequency [Hz]', 4)
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure

from structure.earthorbit import EarthOrbit
from structure.modes import ModalResult

MM = 1e3  # m -> mm on the axes
COLOURS = {"earth": "tab:red", "orbit": "tab:blue"}
LABELS = {"earth": "1 g (Earth IC)", "orbit": "orbit (Space IC)"}


def _axes(ax: Axes | None, size: tuple[float, float] = (6.4, 4.2)) -> Axes:
    if ax is not None:
        return ax
    return Figure(figsize=size, layout="constrained").add_subplot()


def _pair(axes: Sequence[Axes] | None, size: tuple[float, float]) -> Sequence[Axes]:
    if axes is not None:
        if len(axes) != 2:
            raise ValueError(f"axes: give two axes, got {len(axes)}")
        return axes
    fig = Figure(figsize=size, layout="constrained")
    return fig.subplots(1, 2)


def _bars(ax: Axes, earth: np.ndarray, orbit: np.ndarray, names: list[str]) -> list[Any]:
    x = np.arange(len(names))
    w = 0.38
    arts = [ax.bar(x - w / 2, earth, w, color=COLOURS["earth"], label=LABELS["earth"]),
            ax.bar(x + w / 2, orbit, w, color=COLOURS["orbit"], label=LABELS["orbit"])]
    ax.set_xticks(x, names)
    ax.grid(True, axis="y", linewidth=0.3, alpha=0.5)
    return arts


def plot_mode_comparison(eo: EarthOrbit, axes: Sequence[Axes] | None = None) -> list[Any]:
    """Natural frequencies and damping ratios of the flexible modes, 1 g beside orbit.

    Parameters
    ----------
    eo : EarthOrbit
    axes : two axes, optional   (frequencies, damping ratios)
    """
    ax_f, ax_z = _pair(axes, (9.0, 3.8))
    pairs = [(a, b) for a, b, _ in eo.mode_pairs() if a.kind != "rigid" or b.kind != "rigid"]
    names = [f"mode {r}" for r in range(1, len(pairs) + 1)]
    fe = np.array([a.frequency for a, _ in pairs])
    fo = np.array([b.frequency for _, b in pairs])
    arts = _bars(ax_f, fe, fo, names)
    for x, (e, o) in enumerate(zip(fe, fo, strict=True)):
        if e > 0:
            arts.append(ax_f.annotate(f"{100 * (o - e) / e:+.1f} %", (x, max(e, o)), ha="center",
                                      va="bottom", fontsize=8, xytext=(0, 2),
                                      textcoords="offset points"))
    ax_f.set_ylabel("natural frequency [Hz]")
    ax_f.set_title("natural frequencies")
    ax_f.legend(fontsize=8)

    def zeta(m: Any) -> float:
        return m.damping_ratio if np.isfinite(m.damping_ratio) else np.nan

    ze = np.array([zeta(a) for a, _ in pairs]) * 100
    zo = np.array([zeta(b) for _, b in pairs]) * 100
    arts += _bars(ax_z, ze, zo, names)
    ax_z.set_ylabel("damping ratio [% of critical]")
    ax_z.set_title("damping ratios")
    how = "tangent" if eo.amplitude is None else f"secant, link amplitude {eo.amplitude * MM:g} mm"
    ax_f.figure.suptitle(f"boom modes in 1 g and in orbit ({how})", fontsize=10)
    return arts


def plot_link_properties(eo: EarthOrbit, axes: Sequence[Axes] | None = None) -> list[Any]:
    """Each link's stiffness and damping about its 1 g and its orbit state (log scale)."""
    ax_k, ax_c = _pair(axes, (9.0, 3.8))
    names = [f"link {j}" for j in range(1, len(eo.earth_links) + 1)]
    ke = np.array([lk.k for lk in eo.earth_links])
    ko = np.array([lk.k for lk in eo.orbit_links])
    ce = np.array([lk.c for lk in eo.earth_links])
    co = np.array([lk.c for lk in eo.orbit_links])
    arts = _bars(ax_k, ke, ko, names)
    ax_k.set_ylabel("stiffness k [N/m]")
    ax_k.set_title("link stiffness")
    arts += _bars(ax_c, ce, co, names)
    ax_c.set_ylabel("damping c [N s/m]")
    ax_c.set_title("link damping")
    for ax, vals in ((ax_k, np.concatenate([ke, ko])), (ax_c, np.concatenate([ce, co]))):
        # a log scale only when it hides nothing: a zero or negative value (an identified
        # damping within its error of 0) would vanish from it
        if np.all(vals > 0) and vals.max() / vals.min() > 30:
            ax.set_yscale("log")
    ax_k.legend(fontsize=8)
    for lab in (*ax_k.get_xticklabels(), *ax_c.get_xticklabels()):
        lab.set_rotation(30 if len(names) > 6 else 0)
    return arts


def plot_mode_shapes(result: ModalResult, ax: Axes | None = None, *, n_modes: int = 4,
                     title: str | None = None) -> list[Any]:
    """Real mode shapes along the boom (degree of freedom vs shape, largest component +1).

    Rigid-body and mechanism modes are left out; up to ``n_modes`` flexible modes are drawn.
    """
    ax = _axes(ax)
    idx = [i for i in result.flexible()][:n_modes]
    dofs = list(result.dofs)
    pos = np.arange(len(dofs))
    arts: list[Any] = []
    for r, i in enumerate(idx):
        m = result.modes[i]
        arts += ax.plot(pos, m.shape, "o-", color=f"C{r}",
                        label=f"{m.frequency:.4g} Hz, zeta {100 * m.damping_ratio:.3g} %")
    arts.append(ax.axhline(0.0, color="0.6", linewidth=0.6))
    ax.set_xticks(pos, ["base" if d == "x[0]" else d.replace("x[", "node ").rstrip("]") for d in dofs])
    ax.set_xlabel("degree of freedom (base outward)")
    ax.set_ylabel("mode shape [-]")
    ax.set_title(title or f"mode shapes, {LABELS.get(result.state, result.state)}")
    ax.grid(True, linewidth=0.3, alpha=0.5)
    ax.legend(fontsize=8)
    return arts


def plot_static_deflection(eo: EarthOrbit, ax: Axes | None = None) -> list[Any]:
    """Static link displacements in 1 g and in orbit, with their stick bands as bars."""
    ax = _axes(ax)
    arts: list[Any] = []
    n = len(eo.earth_links)
    x = np.arange(1, n + 1)
    for off, name, links in ((-0.12, "earth", eo.earth_links), (0.12, "orbit", eo.orbit_links)):
        d = np.array([lk.x0 for lk in links]) * MM
        lo = np.array([lk.band[0] for lk in links]) * MM
        hi = np.array([lk.band[1] for lk in links]) * MM
        err = np.vstack([np.maximum(d - lo, 0.0), np.maximum(hi - d, 0.0)])
        arts.append(ax.errorbar(x + off, d, yerr=err, fmt="o", capsize=4, color=COLOURS[name],
                                label=f"{LABELS[name]} (bars: stick band)"))
    ax.set_xticks(x, [f"link {j}" for j in x])
    ax.set_ylabel("static link displacement d [mm]")
    ax.set_title(f"static state of the links (g_eff = {eo.boom.g_eff:g} m/s^2 in 1 g)")
    ax.grid(True, linewidth=0.3, alpha=0.5)
    ax.legend(fontsize=8)
    return arts


def node_motion(response: Any, node: int, relative: bool = True, about_base: bool = True) -> Any:
    """Displacement history [m] of a node: ``x_i(t)``, less a free base's ``x_0(t)`` when
    ``about_base`` (removing the rigid-body drift an impulse gives a free boom), less its
    value at ``t = 0`` when ``relative`` (the motion about the run's own static state)."""
    x = np.asarray(response.x)[:, node - 1].copy()
    base = getattr(response, "base_x", None)
    if about_base and base is not None:
        x = x - np.asarray(base)
    if relative:
        x = x - x[0]
    return x


def plot_responses(responses: Mapping[str, Any], node: int, ax: Axes | None = None, *,
                   relative: bool = True, about_base: bool = True,
                   title: str | None = None) -> list[Any]:
    """Time response of one node for several runs (e.g. ``{"earth": .., "orbit": ..}``).

    Parameters
    ----------
    responses : mapping name -> Response (``structure.simulate.integrate``: ``t`` [s], ``x`` (n, N) [m],
        ``base_x`` (n,) or None)
    node : int   node 1..N
    relative : bool   draw the motion about each run's start (its own static state)
    about_base : bool   draw the motion relative to a free base (see :func:`node_motion`)
    """
    ax = _axes(ax, (7.5, 3.8))
    arts: list[Any] = []
    based = False
    for i, (name, r) in enumerate(responses.items()):
        based = based or (about_base and getattr(r, "base_x", None) is not None)
        x = node_motion(r, node, relative, about_base)
        arts += ax.plot(np.asarray(r.t), x * MM, color=COLOURS.get(name, f"C{i + 2}"),
                        linewidth=1.0, label=LABELS.get(name, name))
    what = f"x[{node}]" + (" - x[0]" if based else "")
    ax.set_xlabel("time t [s]")
    ax.set_ylabel(f"{what}" + (" about t = 0" if relative else "") + " [mm]")
    ax.set_title(title or f"response of node {node}")
    ax.grid(True, linewidth=0.3, alpha=0.5)
    ax.legend(fontsize=8)
    return arts
