"""Figures of harmonic balance: response curves with stable and unstable branches, backbones."""

from __future__ import annotations

from typing import Any

import numpy as np
from matplotlib.axes import Axes

from structure.harmonic.continuation import Branch
from structure.harmonic.nlmodes import Backbone


def _runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """Index ranges [a, b] of consecutive equal values, overlapping by one point."""
    out, start = [], 0
    for i in range(1, mask.size + 1):
        if i == mask.size or mask[i] != mask[start]:
            out.append((start, min(i, mask.size - 1)))
            start = i
    return out


def plot_response(branch: Branch, node: int, ax: Axes, *, color: str = "C0", label: str | None = None,
                  x: str = "frequency", scale: float = 1e3) -> list[Any]:
    """Half peak-to-peak amplitude of a node over the curve: stable solid, unstable dashed.

    Parameters
    ----------
    branch : Branch
    node : int   1-based
    ax : matplotlib Axes
    color, label : line style
    x : str   "frequency" [Hz] or "force" [N] on the abscissa
    scale : float   amplitude factor (1e3: mm)

    Returns
    -------
    list of artists
    """
    xs = branch.frequency if x == "frequency" else branch.force
    amp = branch.amplitude()[:, node - 1] * scale
    arts: list[Any] = []
    first_u = True
    for a, b in _runs(branch.stable):
        st = bool(branch.stable[a])
        lab = label if (st and a == 0) else (f"{label} (unstable)" if (not st and first_u and label)
                                            else None)
        if not st:
            first_u = False
        arts += ax.plot(xs[a:b + 1], amp[a:b + 1], "-" if st else "--", color=color,
                        linewidth=1.4 if st else 1.0, label=lab)
    for tp in branch.turning:
        i = tp["index"]
        arts += ax.plot([xs[i]], [amp[i]], "o", color=color, markersize=3.5, mfc="white")
    ax.set_xlabel("excitation frequency [Hz]" if x == "frequency" else "force amplitude [N]")
    ax.set_ylabel(f"amplitude of node {node} [{'mm' if scale == 1e3 else 'm'}]")
    ax.grid(True, linewidth=0.3, alpha=0.5)
    return arts


def plot_backbone(bb: Backbone, node: int, ax: Axes, *, color: str = "k", label: str | None = None,
                  scale: float = 1e3) -> list[Any]:
    """Backbone (natural frequency over the node's amplitude) over a response plot."""
    amp = bb.node_amplitude()[:, node - 1] * scale
    return ax.plot(bb.frequency, amp, ":", color=color, linewidth=1.3, label=label)


def plot_checks(freqs: Any, amps: Any, ax: Axes, *, color: str = "k", label: str | None = None,
                scale: float = 1e3) -> list[Any]:
    """Time-integration checks as markers."""
    return ax.plot(np.asarray(freqs), np.asarray(amps) * scale, "x", color=color, markersize=5,
                   label=label)


def plot_damping(bb: Backbone, ax: Axes, *, color: str = "k", label: str | None = None,
                 scale: float = 1e3) -> list[Any]:
    """Damping ratio over the reference node's amplitude."""
    arts = ax.semilogx(bb.amplitude * scale, bb.damping_ratio, "-", color=color, label=label)
    ax.set_xlabel(f"modal amplitude at node {bb.reference} [{'mm' if scale == 1e3 else 'm'}]")
    ax.set_ylabel("damping ratio")
    ax.grid(True, linewidth=0.3, alpha=0.5)
    return arts
