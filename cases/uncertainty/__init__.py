"""1 g versus orbit with uncertainty bands: modes, off-loading, response, from the joints' covariance.

The joints of :mod:`cases.boom` are identified on the virtual rig, each with the full
covariance of its fitted parameters (``joints.identify.fit``: Gauss-Newton, widened by
batch means over time blocks where the residuals are correlated).  That covariance is
carried to the boom:

1. the modal frequencies and damping ratios in 1 g and in orbit, and the relative shift
   of each frequency between the two, by the delta method and by Monte Carlo (draws
   correlated within each joint) -- is the shift larger than its uncertainty?
2. an off-loading sweep of the 1 g frequencies (``forcestate sweep``, Dask) with the
   Monte Carlo band at every off-loading fraction;
3. the tip's response to an impulse in both states, with its 5-95 % band over time.
"""

from __future__ import annotations

import functools
import math
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.figure import Figure

from cases.boom import IMPULSE, NODE_MASSES, boom_toml, identify_joints
from joints.io.files import write_json, write_text
from joints.plots.maps import save_png
from structure.boom import Boom
from structure.boomfile import load_boom
from structure.simulate.integrate import simulate
from structure.simulate.loads import Impulse
from structure.sweep.results import staged, write_results
from structure.sweep.run import mapper, run_sweep
from structure.sweep.spec import load_sweep
from structure.uncertainty import boom_parameters, delta_method, monte_carlo
from structure.uncertainty.outputs import earth_orbit_outputs, response_outputs

Progress = Callable[[str], None] | None
N_MODES = 3
SEED = 2024
OFFLOADS_QUICK = (0.0, 0.5, 0.9, 1.0)
OFFLOADS = (0.0, 0.25, 0.5, 0.75, 0.9, 0.95, 1.0)


def _say(progress: Progress, msg: str) -> None:
    if progress:
        progress(msg)


def modes_and_shifts(boom: Boom, n_modes: int = N_MODES) -> dict[str, float]:
    """The earth-orbit outputs plus ``shift.mode[r]`` = f_orbit / f_earth - 1 per mode."""
    out = earth_orbit_outputs(boom, n_modes)
    for r in range(1, n_modes + 1):
        e, o = out.get(f"earth.mode[{r}].frequency"), out.get(f"orbit.mode[{r}].frequency")
        if e and o is not None:
            out[f"shift.mode[{r}]"] = o / e - 1.0
    return out


def tip_response(boom: Boom, state: str, t_end: float) -> dict[str, Any]:
    """Tip response (relative to the base) to the study's impulse, with the series."""
    tip = len(NODE_MASSES)
    r = simulate(boom, Impulse(node=tip, **IMPULSE), t_end, state=state, output_interval=1e-3,
                 energy=False)
    out = response_outputs(r, series=True)
    return {"t": out["t"], "tip(t)": out[f"x[{tip}](t)"], "tip.peak": out[f"x[{tip}].peak"]}


def _sweep_file(offloads: tuple[float, ...], samples: int) -> str:
    vals = ", ".join(repr(o) for o in offloads)
    return "\n".join([
        "# forcestate case uncertainty: off-loading of the 1 g suspension, joints drawn",
        "[sweep]", 'boom = "boom.toml"', 'state = "earth"', f"seed = {SEED}", "",
        "[sweep.analysis]", 'name = "modes"', f"n_modes = {N_MODES}", "",
        "[[sweep.parameter]]", 'name = "gravity.offload"', f"values = [{vals}]", "",
        "[sweep.monte_carlo]", f"samples = {samples}", ""])


# -- figures ------------------------------------------------------------------------------------
def _figure_modes(delta: Any, mc: Any, out: Path, dpi: int) -> str:
    fig = Figure(figsize=(11.0, 4.4), layout="constrained")
    ax_f, ax_s = fig.subplots(1, 2)
    x = np.arange(1, N_MODES + 1)
    for dx, state, col in ((-0.15, "earth", "tab:red"), (0.15, "orbit", "tab:blue")):
        names = [f"{state}.mode[{r}].frequency" for r in x]
        lab = "1 g" if state == "earth" else "orbit"
        for ddx, prop, mk, how in ((0.0, delta, "o", "delta method"),
                                   (0.07, mc, "s", "Monte Carlo")):
            nom = np.array([float(delta.nominal[n]) for n in names])
            lo = np.array([prop.interval(n)[0] for n in names])
            hi = np.array([prop.interval(n)[1] for n in names])
            mid = np.array([float(prop.quantiles[0.5][n]) for n in names])
            rel = 100 * (mid - nom) / nom
            ax_f.errorbar(x + dx + ddx, rel, yerr=[100 * (mid - lo) / nom, 100 * (hi - mid) / nom],
                          fmt=mk, color=col, mfc=col if mk == "o" else "none", capsize=4,
                          label=f"{lab}: {how}")
    ax_f.axhline(0.0, color="0.5", linewidth=0.8)
    ax_f.set_xticks(x, [f"mode {r}\n1 g {float(delta.nominal[f'earth.mode[{r}].frequency']):.4g} Hz"
                        f"\norbit {float(delta.nominal[f'orbit.mode[{r}].frequency']):.4g} Hz"
                        for r in x], fontsize=8)
    ax_f.set_ylabel("5-95 % band [% of the nominal frequency]")
    ax_f.set_title("natural frequencies in 1 g and in orbit: their bands")
    ax_f.legend(fontsize=7)
    ax_f.grid(True, linewidth=0.3, alpha=0.5)
    for dx, prop, mk, lab in ((-0.08, delta, "o", "delta method"), (0.08, mc, "s", "Monte Carlo")):
        names = [f"shift.mode[{r}]" for r in x]
        nom = 100 * np.array([float(prop.nominal[n]) for n in names])
        lo = 100 * np.array([prop.interval(n)[0] for n in names])
        hi = 100 * np.array([prop.interval(n)[1] for n in names])
        ax_s.errorbar(x + dx, nom, yerr=[nom - lo, hi - nom], fmt=mk, color="k",
                      mfc="none" if mk == "s" else "k", capsize=4, label=f"{lab}, 5-95 %")
    ax_s.axhline(0.0, color="0.5", linewidth=0.8)
    ax_s.set_xticks(x, [f"mode {r}" for r in x])
    ax_s.set_ylabel("shift orbit / 1 g - 1 [%]")
    ax_s.set_title("shift from 1 g to orbit, with its band")
    ax_s.legend(fontsize=7)
    ax_s.grid(True, linewidth=0.3, alpha=0.5)
    save_png(fig, out / "modes_bands.png", dpi=dpi)
    return "modes_bands.png"


def _figure_zoom(delta: Any, mc: Any, out: Path, dpi: int) -> str:
    """Histograms of the Monte Carlo draws of each frequency, with the delta method's normal."""
    fig = Figure(figsize=(12.0, 5.6), layout="constrained")
    axs = fig.subplots(2, N_MODES)
    assert mc.samples is not None
    for i, state in enumerate(("earth", "orbit")):
        for r in range(1, N_MODES + 1):
            ax = axs[i, r - 1]
            n = f"{state}.mode[{r}].frequency"
            v = mc.samples[n]
            ax.hist(v, bins=30, density=True, color="tab:red" if state == "earth" else "tab:blue",
                    alpha=0.5, label=f"Monte Carlo ({v.size} draws)")
            mu, sd = float(delta.nominal[n]), float(delta.std[n])
            if sd > 0:
                g = np.linspace(mu - 4 * sd, mu + 4 * sd, 200)
                ax.plot(g, np.exp(-0.5 * ((g - mu) / sd) ** 2) / (sd * math.sqrt(2 * math.pi)),
                        "k-", linewidth=1.0, label="delta method")
            for q in delta.interval(n):
                ax.axvline(q, color="k", linestyle=":", linewidth=0.8)
            ax.set_title(f"{'1 g' if state == 'earth' else 'orbit'} mode {r}", fontsize=9)
            ax.set_xlabel("frequency [Hz]", fontsize=8)
            ax.tick_params(labelsize=7)
            if i == 0 and r == 1:
                ax.legend(fontsize=7)
    fig.suptitle("spread of the natural frequencies from the joints' covariance "
                 "(dotted: delta method 5 and 95 %)", fontsize=10)
    save_png(fig, out / "modes_draws.png", dpi=dpi)
    return "modes_draws.png"


def _figure_offload(sweep: dict[str, Any], orbit: Any, out: Path, dpi: int) -> str:
    fig = Figure(figsize=(7.5, 4.6), layout="constrained")
    ax = fig.add_subplot()
    off = 100 * np.array(sweep["offload"])
    for r in range(1, N_MODES + 1):
        q = np.array(sweep["quantiles"][f"mode[{r}].frequency"])
        col = f"C{r - 1}"
        ax.fill_between(off, q[:, 0], q[:, 2], color=col, alpha=0.3, linewidth=0)
        ax.plot(off, q[:, 1], "o-", color=col, markersize=3, label=f"mode {r}: median, 5-95 %")
        lo, hi = orbit.interval(f"orbit.mode[{r}].frequency")
        ax.axhspan(lo, hi, color=col, alpha=0.15)
        ax.axhline(float(orbit.nominal[f"orbit.mode[{r}].frequency"]), color=col,
                   linestyle=":", linewidth=1.0)
    ax.set_yscale("log")
    ax.set_xlabel("off-loading of the 1 g suspension [% of the weight]")
    ax.set_ylabel("natural frequency [Hz] (tangent)")
    ax.set_title(f"1 g modes against off-loading, {sweep['samples']} draws per point "
                 "(dotted, shaded: orbit)", fontsize=9)
    ax.grid(True, which="both", linewidth=0.3, alpha=0.5)
    ax.legend(fontsize=7)
    save_png(fig, out / "offload_bands.png", dpi=dpi)
    return "offload_bands.png"


def _figure_response(resp: dict[str, Any], out: Path, dpi: int) -> str:
    fig = Figure(figsize=(10.0, 6.4), layout="constrained")
    ax, ax_d = fig.subplots(2, 1, sharex=True)
    for state, col in (("earth", "tab:red"), ("orbit", "tab:blue")):
        p = resp[state]
        t = np.asarray(p.nominal["t"])
        nom = np.asarray(p.nominal["tip(t)"])
        lo, hi = np.asarray(p.quantiles[0.05]["tip(t)"]), np.asarray(p.quantiles[0.95]["tip(t)"])
        lab = "1 g" if state == "earth" else "orbit"
        ax.fill_between(t, 1e3 * lo, 1e3 * hi, color=col, alpha=0.3, linewidth=0,
                        label=f"{lab}: 5-95 % of {p.n_samples} draws")
        ax.plot(t, 1e3 * nom, color=col, linewidth=0.8, label=f"{lab}: identified joints")
        ax_d.fill_between(t, 1e6 * (lo - nom), 1e6 * (hi - nom), color=col, alpha=0.3,
                          linewidth=0, label=f"{lab}: 5-95 % band minus the nominal response")
    ax.set_ylabel("tip motion relative to the base [mm]")
    ax.set_title(f"tip after an impulse of {IMPULSE['area']:g} N s on the tip, with its band")
    ax_d.set_xlabel("time [s]")
    ax_d.set_ylabel("band about the nominal [um]")
    ax_d.set_title("the band itself (it grows as the draws' frequencies drift out of phase)",
                   fontsize=9)
    for a in (ax, ax_d):
        a.grid(True, linewidth=0.3, alpha=0.5)
        a.legend(fontsize=7)
    save_png(fig, out / "response_bands.png", dpi=dpi)
    return "response_bands.png"


# -- the study ------------------------------------------------------------------------------------
def _offload_table(rows_spec: Any, outcomes: Any) -> dict[str, Any]:
    offs = list(rows_spec.axes[0].values)
    quant: dict[str, list[list[float]]] = {}
    for r in range(1, N_MODES + 1):
        name = f"mode[{r}].frequency"
        per = []
        for o in offs:
            v = [oc.outputs[name] for oc in outcomes if oc.outputs is not None
                 and dict(oc.task.values)["gravity.offload"] == o and name in oc.outputs]
            per.append([float(x) for x in np.quantile(v, [0.05, 0.5, 0.95])])
        quant[name] = per
    return {"offload": offs, "samples": rows_spec.samples, "quantiles": quant,
            "failed": sum(oc.outputs is None for oc in outcomes)}


def run(out: Path, quick: bool = False, progress: Progress = None) -> dict[str, Any]:
    """Run the study into ``out``: joints, boom, sweep, figures, summary.json, report.md."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    identify_joints(out, quick, progress)
    write_text(out / "boom.toml", boom_toml("surface"))
    boom = load_boom(out / "boom.toml")
    params = boom_parameters(boom)
    run_map = mapper()

    _say(progress, "delta method: 1 g and orbit modes")
    fn = functools.partial(modes_and_shifts, n_modes=N_MODES)
    delta = delta_method(fn, boom, params)
    n_mc = 100 if quick else 1000
    _say(progress, f"Monte Carlo: {n_mc} draws of the joints")
    mc = monte_carlo(fn, boom, n_mc, SEED, params=params, mapper=run_map, keep=True)

    _say(progress, "off-loading sweep with draws (Dask)")
    offloads = OFFLOADS_QUICK if quick else OFFLOADS
    samples = 20 if quick else 200
    write_text(out / "offload_sweep.toml", _sweep_file(offloads, samples))
    spec = load_sweep(out / "offload_sweep.toml")
    outcomes = run_sweep(spec)
    with staged(out / "offload_sweep") as tmp:
        write_results(spec, outcomes, tmp, figures=False)
    sweep = _offload_table(spec, outcomes)

    _say(progress, "time response with draws")
    t_end = 0.5 if quick else 1.5
    n_resp = 10 if quick else 100
    resp = {state: monte_carlo(functools.partial(tip_response, state=state, t_end=t_end), boom,
                               n_resp, SEED + 1, params=params, mapper=run_map)
            for state in ("earth", "orbit")}

    _say(progress, "figures")
    dpi = 60 if quick else 130
    figs = [_figure_modes(delta, mc, out, dpi), _figure_zoom(delta, mc, out, dpi),
            _figure_offload(sweep, delta, out, dpi), _figure_response(resp, out, dpi)]

    def scal(p: Any) -> dict[str, Any]:
        return p.to_dict()

    summary: dict[str, Any] = {
        "study": "uncertainty", "quick": quick, "seed": SEED,
        "parameters": {"names": list(params.names), "values": params.values.tolist(),
                       "std": params.std.tolist()},
        "modes": {"delta": scal(delta), "monte_carlo": scal(mc)},
        "offload_sweep": sweep | {"files": "offload_sweep/", "sweep_file": "offload_sweep.toml"},
        "response": {s: {"peak": {k: v for k, v in p.to_dict()["outputs"]["tip.peak"].items()},
                         "n_samples": p.n_samples, "n_failed": len(p.failures)}
                     for s, p in resp.items()},
        "figures": figs, "elapsed": time.perf_counter() - t0,
    }
    write_json(out / "summary.json", summary)
    write_text(out / "report.md", _report(summary, delta, mc, resp))
    return summary


def _report(s: dict[str, Any], delta: Any, mc: Any, resp: dict[str, Any]) -> str:
    L = ["# Uncertainty bands on 1 g versus orbit", ""]
    if s["quick"]:
        L += ["*Quick setting: short rig records, fewer draws; numbers are coarse.*", ""]
    L += ["The boom and joints of the `boom` study (identified on the virtual rig). Each joint "
          "file carries the full covariance of its fitted parameters; the joints were "
          "identified from separate records, so they are independent of one another. "
          f"{len(s['parameters']['names'])} parameters are propagated:", "",
          "| parameter | value | std |", "|---|---|---|"]
    for n, v, sd in zip(s["parameters"]["names"], s["parameters"]["values"], s["parameters"]["std"],
                        strict=True):
        L.append(f"| {n} | {v:.6g} | {sd:.2g} |")
    L += ["", "## 1. Modes in 1 g and in orbit", "",
          f"Delta method (central differences of the analysis, a step of 0.1 std) and Monte "
          f"Carlo ({mc.n_samples} draws, seed {s['seed']}, {len(mc.failures)} failed); "
          "intervals 5-95 %.", "",
          "| output | nominal | delta std | delta 5-95 % | MC mean | MC std | MC 5-95 % |",
          "|---|---|---|---|---|---|---|"]
    for state in ("earth", "orbit", "shift"):
        for r in range(1, N_MODES + 1):
            n = f"{state}.mode[{r}].frequency" if state != "shift" else f"shift.mode[{r}]"
            if n not in delta.nominal:
                continue
            a, b = delta.interval(n)
            c, d = mc.interval(n)
            scale, unit = (100.0, " %") if state == "shift" else (1.0, " Hz")
            L.append(f"| {n} | {scale * float(delta.nominal[n]):.5g}{unit} | "
                     f"{scale * float(delta.std[n]):.2g} | {scale * a:.5g} .. {scale * b:.5g} | "
                     f"{scale * float(mc.mean[n]):.5g} | {scale * float(mc.std[n]):.2g} | "
                     f"{scale * c:.5g} .. {scale * d:.5g} |")
    L += ["", "A shift whose interval excludes 0 is real at this level; every mode's is here "
          "by far: the joints' identification uncertainty moves the frequencies by a fraction "
          "of a per cent, the change of state by tens of per cent. The shift's band is narrower "
          "than the two frequencies' bands added: both states see the same draws of the joints, "
          "and the delta method keeps that correlation.", "",
          "![modes](modes_bands.png)", "", "![draws](modes_draws.png)", "",
          "## 2. Off-loading, with its band", "",
          f"`offload_sweep.toml` run by the sweep engine (Dask, local scheduler), "
          f"{s['offload_sweep']['samples']} draws per off-loading fraction (the same draws at "
          f"each); tables in `offload_sweep/`. {s['offload_sweep']['failed']} evaluations failed.",
          "", "| off-loading | " + " | ".join(f"mode {r} median (5-95 %) [Hz]"
                                            for r in range(1, N_MODES + 1)) + " |",
          "|---|" + "---|" * N_MODES]
    sw = s["offload_sweep"]
    for i, o in enumerate(sw["offload"]):
        cells = []
        for r in range(1, N_MODES + 1):
            q = sw["quantiles"][f"mode[{r}].frequency"][i]
            cells.append(f"{q[1]:.4g} ({q[0]:.4g} .. {q[2]:.4g})")
        L.append(f"| {100 * o:g} % | " + " | ".join(cells) + " |")
    L += ["", "Where a joint's static state sits near a kink of its law, the band widens "
          "abruptly: at part off-loading the bumper joint (link 5) rests near its gap, and "
          "whether a draw's gap and contact stiffness put it in contact or not moves modes 2 "
          "and 3 by several hertz -- a distribution no linear propagation represents, which is "
          "why the sweep draws.", "", "![offload](offload_bands.png)", "",
          "## 3. Time response, with its band", "",
          f"The impulse of the `boom` study on the tip, from the 1 g equilibrium and in orbit, "
          f"for {resp['earth'].n_samples} draws each (Monte Carlo: the response is nonlinear "
          "in the parameters).", "", "| state | peak tip motion nominal [mm] | 5-95 % [mm] |",
          "|---|---|---|"]
    for state, p in resp.items():
        lo, hi = p.interval("tip.peak")
        L.append(f"| {state} | {1e3 * float(p.nominal['tip.peak']):.4g} | "
                 f"{1e3 * lo:.4g} .. {1e3 * hi:.4g} |")
    L += ["", "![response](response_bands.png)", "",
          "## Limits", "",
          "The bands carry the random error of the identification only. The rig's "
          "anti-alias filter is declared and removed before the fits; a bias that remains (the "
          "noise on x and v at a friction step or a contact corner: "
          "`benchmarks/coverage_uncertainty.py` measures it over seeds) is not in them.", ""]
    return "\n".join(L) + "\n"
