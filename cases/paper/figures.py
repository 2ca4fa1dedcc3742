"""Figures of the paper study that are not force-state maps: the air dashpot's equivalent
stiffness and damping against frequency, and the net-force error analysis."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from matplotlib.figure import Figure

from joints.rig import AirDashpot


def damper_figure(dashpot: AirDashpot, points: Sequence[dict[str, float]],
                  maxwell: dict[str, Any] | None = None) -> Figure:
    """k_eff(f) and c_eff(f) of the Maxwell dashpot (closed form) with the identified points.

    ``points``: dicts with ``f`` [Hz], ``k`` and ``k_std`` [N/m], ``c`` and ``c_std`` [N s/m].
    ``maxwell``: the one Maxwell law identified from the points
    (:func:`cases.paper.dashpot.fit_maxwell`), drawn over the whole band.
    """
    fig = Figure(figsize=(9.0, 3.8), layout="constrained")
    ax_k, ax_c = fig.subplots(1, 2)
    f = np.linspace(0.5, 60.0, 300)
    k, c = np.array([dashpot.equivalent(fi) for fi in f]).T
    ax_k.plot(f, k, "-", color="C0", label="rig truth (Maxwell element)")
    ax_c.plot(f, c, "-", color="C0", label="rig truth (Maxwell element)")
    if maxwell is not None:
        law = maxwell["term"]   # its own describing function (linear: any amplitude)
        km, cm = np.array([law.secant(1.0, 2.0 * np.pi * fi)[:2] for fi in f]).T
        lab = f"one Maxwell law: k {maxwell['k']:.4g} N/m, c {maxwell['c']:.3g} N s/m"
        ax_k.plot(f, km, "--", color="C2", label=lab)
        ax_c.plot(f, cm, "--", color="C2", label=lab)
    fp = [p["f"] for p in points]
    ax_k.errorbar(fp, [p["k"] for p in points], yerr=[2 * p["k_std"] for p in points], fmt="o",
                  color="C3", capsize=3, label="force-state map fit (± 2 std)")
    ax_c.errorbar(fp, [p["c"] for p in points], yerr=[2 * p["c_std"] for p in points], fmt="o",
                  color="C3", capsize=3, label="force-state map fit (± 2 std)")
    ax_k.set_xlabel("drive frequency [Hz]")
    ax_k.set_ylabel("damper stiffness k_eff [N/m]")
    ax_c.set_xlabel("drive frequency [Hz]")
    ax_c.set_ylabel("damping c_eff [N s/m]")
    ax_c.set_ylim(0.0, 1.15 * dashpot.c)
    for ax, where in ((ax_k, "upper left"), (ax_c, "lower left")):
        ax.grid(True, linewidth=0.3, alpha=0.6)
        ax.legend(fontsize=7, loc=where)
    fig.suptitle("Air dashpot: stiffness rises, damping falls with frequency (cf. Table 2)",
                 fontsize=10)
    return fig


def error_figure(result: dict[str, Any]) -> Figure:
    """Relative net-force error against the ratio of drive to natural frequency."""
    fig = Figure(figsize=(6.4, 4.2), layout="constrained")
    ax = fig.add_subplot()
    r = np.asarray(result["ratios"])
    errs = np.asarray(result["errors"]) * 100
    for row in errs:
        ax.plot(r, row, "o", color="C0", alpha=0.35, markersize=3)
    ax.plot(r, np.asarray(result["median"]) * 100, "-o", color="C0", markersize=4,
            label=f"virtual rig, median of {result['runs']} instrument set(s)")
    if result["runs"] > 2:
        ax.fill_between(r, np.asarray(result["p10"]) * 100, np.asarray(result["p90"]) * 100,
                        color="C0", alpha=0.15, label="10-90 % of runs")
    rr = np.geomspace(r.min(), r.max(), 200)
    from cases.paper.errors import closed_form

    cf = closed_form(rr, result["noise_rel"]["force"], result["noise_rel"]["a"],
                     result["zeta"]) * 100
    ax.plot(rr, cf, "--", color="k", linewidth=1.0,
            label="closed form: force and accelerometer noise")
    ib = np.asarray(result["errors_inband"]) * 100
    for row in ib:
        ax.plot(r, row, "s", color="C1", alpha=0.35, markersize=3)
    ax.plot(r, np.asarray(result["median_inband"]) * 100, "-s", color="C1", markersize=4,
            label="the part below 3 x the drive frequency")
    ax.axvline(1.0, color="0.5", linewidth=0.8, linestyle=":")
    ax.set_xscale("log")
    ax.set_yscale("log")
    from matplotlib.ticker import FuncFormatter, NullFormatter

    plain = FuncFormatter(lambda val, _pos: f"{val:g}")
    ticks = [t for t in (0.25, 0.5, 1.0, 2.0, 4.0) if r.min() <= t <= r.max()] or list(r)
    ax.set_xticks(ticks)
    ax.xaxis.set_major_formatter(plain)
    ax.xaxis.set_minor_formatter(NullFormatter())
    ax.yaxis.set_major_formatter(plain)
    ax.text(1.03, 0.97, "resonance", transform=ax.get_xaxis_transform(), color="0.4",
            fontsize=8, va="top")
    ax.set_xlabel("drive frequency / natural frequency [-]")
    ax.set_ylabel("rms net-force error / rms net force [%]")
    ax.grid(True, which="both", linewidth=0.3, alpha=0.5)
    ax.legend(fontsize=8, loc="upper left")
    ax.set_title("Net-force error F - M a versus frequency ratio (paper's error analysis)",
                 fontsize=10)
    return fig
