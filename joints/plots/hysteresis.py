"""The paper's Fig. 13 for a joint with memory: hysteresis loops at several amplitudes about
the orbit and 1 g states, and the describing function k_eq(A), c_eq(A) in both.

Examples
--------
>>> from joints.laws.memory import Jenkins
>>> from joints.laws.surface import Surface
>>> from joints.laws.terms import Linear
>>> from joints.linearize.hysteresis import earth_space_loops
>>> law = Surface((Linear(k=2000.0), Jenkins(k=3000.0, fs=3.0)))
>>> h = earth_space_loops(law, 19.6, [5e-4, 2e-3], 5.0, steps=100)
>>> len(hysteresis_figure(h).axes)
4
"""

from __future__ import annotations

import matplotlib
import numpy as np
from matplotlib.figure import Figure

from joints.linearize.hysteresis import EarthSpaceLoops
from joints.plots.linearization import COLOURS, LABELS, MM


def hysteresis_figure(h: EarthSpaceLoops, title: str | None = None) -> Figure:
    """Loops in orbit and in 1 g (top), k_eq and c_eq against amplitude (bottom).

    Parameters
    ----------
    h : EarthSpaceLoops   from :func:`joints.linearize.hysteresis.earth_space_loops`
    title : str, optional

    Returns
    -------
    Figure   four axes; loops drawn about each state's ``(x0, f(x0))`` so the two panels
        share their scales
    """
    fig = Figure(figsize=(9.5, 7.0), layout="constrained")
    (ax_s, ax_e), (ax_k, ax_c) = fig.subplots(2, 2)
    cmap = matplotlib.colormaps["viridis"]
    for ax, name in ((ax_s, "space"), (ax_e, "earth")):
        st = h.reference[name]
        loops = h.states[name]
        for i, lp in enumerate(loops):
            col = cmap(0.9 * i / max(1, len(loops) - 1))
            ax.plot((lp.x - st.x0) * MM, lp.force - st.load, color=col, linewidth=1.1,
                    label=f"A = {lp.amplitude * MM:.3g} mm")
        ax.set_xlabel(f"x - x0 [mm]   (x0 = {st.x0 * MM:.4g} mm)")
        ax.set_ylabel(f"f - f(x0) [N]   (f(x0) = {st.load:.4g} N)")
        ax.set_title(f"{LABELS[name]}: periodic loops at {h.frequency:g} Hz", fontsize=9)
        ax.grid(True, linewidth=0.3, alpha=0.5)
    ax_s.legend(fontsize=7, loc="upper left")
    for name in ("space", "earth"):
        loops = h.states[name]
        a = np.array([lp.amplitude for lp in loops]) * MM
        style = {"space": {"marker": "o", "linewidth": 2.2, "markersize": 4.5},
                 "earth": {"marker": "s", "linewidth": 1.2, "markersize": 3.0,
                           "linestyle": "--"}}[name]
        lab = f"{LABELS[name]} (x0 = {h.reference[name].x0 * MM:.3g} mm)"
        ax_k.plot(a, [lp.k_eq for lp in loops], color=COLOURS[name], label=lab, **style)
        ax_c.plot(a, [lp.c_eq for lp in loops], color=COLOURS[name], label=lab, **style)
    for ax, lab in ((ax_k, "describing-function stiffness k_eq [N/m]"),
                    (ax_c, "describing-function damping c_eq [N s/m]")):
        ax.set_xlabel("amplitude A [mm]")
        ax.set_ylabel(lab)
        ax.grid(True, linewidth=0.3, alpha=0.5)
        ax.ticklabel_format(axis="y", useOffset=False)
    ax_k.legend(fontsize=7)
    fig.suptitle(title or "Hysteretic joint about the 1 g and orbit states (cf. paper Fig. 13); "
                          "1 g load ramped on from rest", fontsize=10)
    return fig
