"""Forced response curves and nonlinear modes of the study's boom, in 1 g and in orbit.

Harmonic balance (``structure.harmonic``) of the boom built from the identified joints,
driven on the tip by ``F sin(w t)`` at several force levels over one band around the first
flexible mode of both states: the curves by pseudo-arclength continuation with their
stability (Floquet multipliers; unstable branches dashed), the first mode's backbone (EPMC,
``structure.harmonic.nlmodes``) over the same amplitudes, and steady-state time
integration by the compiled core (``structure.harmonic.validate``) at stable points of
every curve, started from the harmonic-balance solution and run until the period repeats,
marked on the figure and compared in the summary (the difference relative to the curve's
peak).  The identified friction is a microslip ramp (``v_slip`` about 50 mm/s), so both
methods see the same law with no further regularisation.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import matplotlib
import numpy as np
from matplotlib.figure import Figure

from cases.study import Progress, say
from joints.plots.maps import save_png
from structure.boom import Boom
from structure.harmonic import continuation as cont
from structure.harmonic import nlmodes, plots, solve, validate

STATES = ("earth", "orbit")
COLORS = {"earth": "C0", "orbit": "C3"}
#: colour maps of the force levels (darker: larger force)
SHADES = {"earth": "Blues", "orbit": "Reds"}
LABELS = {"earth": "1 g", "orbit": "orbit"}


def settings(quick: bool) -> dict[str, Any]:
    """Harmonics, points, force levels [N] and checks per curve of the study."""
    if quick:
        return {"harmonics": 3, "points": 50, "forces": [0.5, 2.0], "checks": 2,
                "backbone_points": 6}
    return {"harmonics": 7, "points": 150, "forces": [0.25, 0.75, 2.0], "checks": 5,
            "backbone_points": 16}


def _checks(boom: Boom, state: str, br: cont.Branch, n: int, tip: int) -> list[dict[str, Any]]:
    """Steady-state time integration at ``n`` stable points spread over the curve, the peak
    among them."""
    amp = br.amplitude()[:, tip - 1]
    peak = float(np.max(amp))
    turns = np.array([tp["index"] for tp in br.turning], int)
    ok = [i for i in range(br.n_points)
          if br.stable[i] and (turns.size == 0 or int(np.min(np.abs(turns - i))) >= 3)]
    if not ok:
        return []
    top = max(ok, key=lambda i: amp[i])
    # the peak, and points spread over the curve's stable part (its ends left out)
    qs = np.linspace(0.15, 0.85, max(n - 1, 1)) if n > 2 else np.array([0.3])
    picks = sorted({ok[int(round(q * (len(ok) - 1)))] for q in qs} | {top})
    out = []
    for i in picks:
        f = float(br.frequency[i])
        x0, v0 = validate.start_from(br.Q[i], 2 * math.pi * f)
        p = validate.steady_state(boom, state, tip, float(br.force[i]), f, x0=x0, v0=v0,
                                  tol=1e-6, max_periods=1500)
        a_ti = float(p.amplitude()[tip - 1])
        out.append({"index": int(i), "frequency": f, "force": float(br.force[i]),
                    "hb_amplitude": float(amp[i]), "time_amplitude": a_ti,
                    "difference_of_peak": abs(a_ti - float(amp[i])) / peak,
                    "converged": bool(p.converged), "periods": int(p.periods), "dt": float(p.dt)})
    return out


def forced_response(boom: Boom, quick: bool, progress: Progress = None) -> dict[str, Any]:
    """Curves, backbones and checks in both states (module notes); the figures' data too."""
    st = settings(quick)
    tip = boom.n_nodes
    pbs = {s: solve.problem(boom, s, tip, st["harmonics"]) for s in STATES}
    f1 = {s: nlmodes.tangent_mode(pbs[s], 1)[0] for s in STATES}
    band = (0.6 * min(f1.values()), 1.6 * max(f1.values()))
    curves: dict[str, list[cont.Branch]] = {}
    checks: dict[str, list[list[dict[str, Any]]]] = {}
    backbones: dict[str, nlmodes.Backbone] = {}
    for s in STATES:
        curves[s], checks[s] = [], []
        for F in st["forces"]:
            say(progress, f"harmonic balance: {LABELS[s]}, {F:g} N")
            br = cont.frequency_response(pbs[s], F, *band, points=st["points"])
            curves[s].append(br)
            say(progress, f"time-integration checks: {LABELS[s]}, {F:g} N")
            checks[s].append(_checks(boom, s, br, st["checks"], tip))
        # the backbone over the amplitudes of the curves (first harmonic at its reference node)
        h1 = np.concatenate([b.h1().max(axis=1) for b in curves[s]])
        amps = np.geomspace(max(float(np.min(h1)), 1e-7) * 0.5, float(np.max(h1)) * 1.2,
                            st["backbone_points"])
        say(progress, f"nonlinear mode 1: {LABELS[s]}")
        backbones[s] = nlmodes.backbone(pbs[s], 1, amps)
    return {"settings": st, "band": band, "tangent_f1": f1, "curves": curves, "checks": checks,
            "backbones": backbones, "tip": tip}


def to_summary(res: dict[str, Any]) -> dict[str, Any]:
    """The JSON facts of :func:`forced_response`."""
    st = res["settings"]
    tip = res["tip"]
    out: dict[str, Any] = {"harmonics": st["harmonics"], "forces": st["forces"],
                           "band": list(res["band"]), "node": tip, "states": {}}
    worst = 0.0
    for s in STATES:
        cs = []
        for br, ck in zip(res["curves"][s], res["checks"][s], strict=True):
            sm = br.summary()
            worst = max([worst] + [c["difference_of_peak"] for c in ck])
            cs.append({"force": float(br.force[0]), "points": sm["points"],
                       "success": sm["success"], "stable_points": sm["stable_points"],
                       "stability_assessed_points": sm["stability_assessed_points"],
                       "turning_points": [{"frequency": float(t["frequency"])} for t in br.turning],
                       "peak": {"frequency": sm["peak"]["frequency"],
                                "amplitude": sm["peak"]["amplitude"]},
                       "checks": ck})
        bb = res["backbones"][s]
        out["states"][s] = {
            "tangent_f1": res["tangent_f1"][s], "curves": cs,
            "backbone": {"mode": 1, "reference_node": bb.reference, "success": bb.success,
                         "amplitude": bb.amplitude.tolist(), "frequency": bb.frequency.tolist(),
                         "damping_ratio": bb.damping_ratio.tolist(),
                         "tip_amplitude": bb.node_amplitude()[:, tip - 1].tolist()}}
    out["worst_check_of_peak"] = worst
    out["all_checks_converged"] = all(c["converged"] for s in STATES for ck in res["checks"][s]
                                      for c in ck)
    return out


def figures(res: dict[str, Any], out: Path, dpi: int) -> list[str]:
    """``frf_earth_orbit.png`` (curves, backbones, checks) and ``backbone_earth_orbit.png``."""
    tip = res["tip"]
    fig = Figure(figsize=(8.0, 5.2))
    ax = fig.subplots()
    forces = res["settings"]["forces"]
    for s in STATES:
        cmap = matplotlib.colormaps[SHADES[s]]
        for k, br in enumerate(res["curves"][s]):
            shade = matplotlib.colors.to_hex(cmap(0.45 + 0.5 * k / max(len(forces) - 1, 1)))
            plots.plot_response(br, tip, ax, color=shade, label=f"{LABELS[s]}, {forces[k]:g} N")
            ck = res["checks"][s][k]
            plots.plot_checks([c["frequency"] for c in ck], [c["time_amplitude"] for c in ck], ax,
                              color="k", label="time integration" if (s, k) == ("orbit", 0) else None)
        plots.plot_backbone(res["backbones"][s], tip, ax, color=COLORS[s],
                            label=f"{LABELS[s]} backbone (mode 1)")
    top = max(float(np.max(b.amplitude()[:, tip - 1])) for s in STATES for b in res["curves"][s])
    ax.set_ylim(0, 1.15e3 * top)
    ax.set_xlim(*res["band"])
    ax.set_title(f"Tip response to F sin(wt) on the tip, harmonic balance "
                 f"(H = {res['settings']['harmonics']}): 1 g vs orbit")
    ax.legend(fontsize=7, ncol=2, loc="upper right")
    names = ["frf_earth_orbit.png"]
    save_png(fig, out / names[0], dpi=dpi)

    fig = Figure(figsize=(9.0, 3.8))
    a1, a2 = fig.subplots(1, 2)
    for s in STATES:
        bb = res["backbones"][s]
        a1.semilogx(bb.amplitude * 1e3, bb.frequency, "-", color=COLORS[s], label=LABELS[s])
        plots.plot_damping(bb, a2, color=COLORS[s], label=LABELS[s])
    a1.set_xlabel(f"modal amplitude at node {res['backbones']['orbit'].reference} [mm]")
    a1.set_ylabel("natural frequency [Hz]")
    a1.grid(True, linewidth=0.3, alpha=0.5)
    a1.legend(fontsize=8)
    a2.legend(fontsize=8)
    a1.set_title("mode 1 backbone")
    a2.set_title("mode 1 damping")
    fig.tight_layout()
    names.append("backbone_earth_orbit.png")
    save_png(fig, out / names[1], dpi=dpi)
    return names


def report(h: dict[str, Any]) -> list[str]:
    """The study's markdown section."""
    L = ["## 7. Forced response and nonlinear modes (harmonic balance)", "",
         f"The boom driven on its tip (node {h['node']}) by F sin(wt), F = "
         + ", ".join(f"{f:g}" for f in h["forces"]) + " N, over "
         f"{h['band'][0]:.3g}..{h['band'][1]:.3g} Hz, by harmonic balance with "
         f"{h['harmonics']} harmonics and pseudo-arclength continuation (`structure.harmonic`), "
         "in 1 g and in orbit. Unstable branches (Floquet multipliers) are dashed, turning "
         "points are circles, the first mode's backbone (extended periodic motion concept) "
         "is dotted, and x marks steady-state time integration by the compiled core, started "
         "from the harmonic-balance solution and run until the period repeats.", "",
         "| state | F [N] | peak [Hz] | peak tip amplitude [mm] | turning points [Hz] | "
         "stable / points | checks | worst check [of peak] |", "|---|---|---|---|---|---|---|---|"]
    for s in STATES:
        for c in h["states"][s]["curves"]:
            tps = ", ".join(f"{t['frequency']:.4g}" for t in c["turning_points"]) or "none"
            w = max((k["difference_of_peak"] for k in c["checks"]), default=float("nan"))
            L.append(f"| {LABELS[s]} | {c['force']:g} | {c['peak']['frequency']:.4g} | "
                     f"{1e3 * c['peak']['amplitude']:.4g} | {tps} | {c['stable_points']} / "
                     f"{c['points']} | {len(c['checks'])} | {w:.2g} |")
    L += [""]
    for s in STATES:
        cs = h["states"][s]["curves"]
        bb = h["states"][s]["backbone"]
        L.append(f"- {LABELS[s]}: from {cs[0]['force']:g} to {cs[-1]['force']:g} N the peak moves "
                 f"from {cs[0]['peak']['frequency']:.4g} to {cs[-1]['peak']['frequency']:.4g} Hz "
                 f"and its amplitude grows {cs[-1]['peak']['amplitude'] / cs[0]['peak']['amplitude']:.3g}"
                 f" times for {cs[-1]['force'] / cs[0]['force']:.3g} times the force; along the "
                 f"backbone the mode goes from {bb['frequency'][0]:.4g} Hz, damping "
                 f"{100 * bb['damping_ratio'][0]:.3g} %, to {bb['frequency'][-1]:.4g} Hz, "
                 f"{100 * bb['damping_ratio'][-1]:.3g} %, at {1e3 * bb['amplitude'][-1]:.3g} mm.")
    L += ["", "![frf](frf_earth_orbit.png)", ""]
    L += ["Mode 1 over amplitude (first harmonic at the reference node):", "",
          "| state | tangent f1 [Hz] | amplitude [mm] | frequency [Hz] | damping ratio |",
          "|---|---|---|---|---|"]
    for s in STATES:
        bb = h["states"][s]["backbone"]
        for k in sorted({0, len(bb["amplitude"]) // 2, len(bb["amplitude"]) - 1}):
            L.append(f"| {LABELS[s]} | {h['states'][s]['tangent_f1']:.4g} | "
                     f"{1e3 * bb['amplitude'][k]:.3g} | {bb['frequency'][k]:.4g} | "
                     f"{bb['damping_ratio'][k]:.3g} |")
    L += ["", "![backbone](backbone_earth_orbit.png)", "",
          f"Worst time-integration check: {h['worst_check_of_peak']:.2g} of the curve's peak"
          + ("" if h["all_checks_converged"] else " (some checks did not reach a repeating "
             "period within their limit)") + ".", ""]
    return L
