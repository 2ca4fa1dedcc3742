"""1 g versus orbit of a jointed spacecraft boom: joints identified on the virtual rig, modes, response.

The paper's Fig. 1 boom and its Fig. 13 argument, carried through: three joints are
identified by force-state mapping from virtual-rig records set up like the paper's tests
(a cubic spring, Coulomb friction, friction plus impact bumpers, each on the 2 kg / 11 Hz
flexure article), written as joint files, and assembled with linear connecting elements
into a five-node boom on a spacecraft.  The study then

1. solves the 1 g static state (the boom hanging along gravity from its spacecraft) and
   the orbit state, with the friction joints' stick bands;
2. linearizes every link about both states -- tangent, and secant at a stated amplitude --
   and compares link k, c and the boom's modes side by side (frequencies, damping, MAC);
3. sweeps the off-loading fraction of a 1 g suspension from 0 to 1 (how much off-loading
   a ground test needs before it sees the orbit frequencies);
4. integrates the full nonlinear boom from both states under the same disturbance (a
   half-sine impulse on the tip) and compares the responses and their spectra with the
   modal predictions;
5. traces forced response curves of the tip at several force levels and the first mode's
   backbone by harmonic balance in both states, with their stability, checked by
   steady-state time integration (``cases.boom.harmonic``).

**Base: free** (a rigid spacecraft of ``BASE_MASS``).  In orbit the spacecraft is free,
which is what is to be predicted.  In the 1 g test it is taken as held by a soft fixture
(statically it carries the whole weight; dynamically it is far below the boom's modes), so
both states keep the same boundary condition and the differences come from the joints'
states alone -- the paper's point.
"""

from __future__ import annotations

import math
import time
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.figure import Figure

from cases.boom.harmonic import figures as hb_figures
from cases.boom.harmonic import forced_response
from cases.boom.harmonic import report as hb_report
from cases.boom.harmonic import to_summary as hb_summary
from cases.study import Progress, say
from joints.identify.pipeline import identify
from joints.io.files import write_json, write_text
from joints.io.jointfile import save_joint
from joints.io.record import Record
from joints.measure.calibration import Calibration, nominal_calibration
from joints.measure.instruments import Instruments, paper_instruments
from joints.plots.linearization import plot_static_states, plot_tangent_planes
from joints.plots.maps import plot_projection, plot_surface, save_png
from joints.rig import Bumpers, CubicSpring, Friction, Rig, run_rig
from joints.rig.drives import RampedSine
from structure.boomfile import load_boom
from structure.earthorbit import EarthOrbit, earth_orbit
from structure.modes import boom_modes
from structure.plots.boom import (
    node_motion,
    plot_link_properties,
    plot_mode_comparison,
    plot_mode_shapes,
    plot_responses,
    plot_static_deflection,
)
from structure.simulate.integrate import simulate
from structure.simulate.loads import Impulse

#: the spacecraft [kg] and the boom's node masses [kg], base outward
BASE_MASS = 200.0
NODE_MASSES = (1.0, 1.0, 1.0, 1.0, 2.0)
#: linear connecting elements (boom tube segments): k [N/m], c [N s/m]
TUBE_K, TUBE_C = 5.0e4, 2.0
G = 9.81
#: the rig: the paper's 2 kg article on flexures at 11 Hz, plus the element under test
RIG_MASS = 2.0
RIG_FS = 2000.0
RIG_SEED = 11
#: the joints: rig elements (paper-like values), the terms fitted, and the drive [N] at 20 Hz
#: chosen so that each record spans the joint's 1 g state in the boom
JOINTS: dict[str, dict[str, Any]] = {
    "cubic": {"elements": (CubicSpring(k3=4.5e9),), "terms": ["linear", "cubic"],
              "drive": 45.0, "title": "cubic spring (steel wire)"},
    "friction": {"elements": (Friction(fc=5.0, v_slip=0.05),), "terms": ["linear", "coulomb"],
                 "drive": 110.0, "title": "Coulomb friction (microslip ramp 50 mm/s)"},
    "friction_bumpers": {"elements": (Friction(fc=4.0, v_slip=0.05),
                                      Bumpers(gap=1.0e-3, k=5.0e4, c=20.0)),
                         "terms": ["linear", "coulomb", "deadband"], "drive": 100.0,
                         "title": "friction plus impact bumpers"},
}
#: link layout, base outward: an identified joint (by name) or a tube segment
LAYOUT = ("cubic", "tube", "friction", "tube", "friction_bumpers")
#: the secant amplitude of the links' relative motion [m]
AMPLITUDE = 0.5e-3
#: the disturbance: a half-sine impulse on the tip node
IMPULSE = {"area": 0.05, "t0": 0.01, "width": 0.002}



# -- 1. joints from the virtual rig -----------------------------------------------------------
def declared_chain(record: Record, inst: Instruments) -> Calibration:
    """The rig's instrument chain as its lab declares it, for :func:`identify` to undo.

    The channels are synchronous with unit gains (``paper_instruments`` with no delay and
    no gain error), behind the instruments' anti-alias filter, which is declared so that
    identification removes it.  Kept, the filter rounds the contact corner and the
    stiffening spring's curve and biases their stiffnesses by a few tenths of their standard
    error, and the propagated intervals of the modes cover the truth less often than they
    say (:mod:`cases.uncertainty.coverage`).
    """
    chans = [c for c in ("force", "x", "v", "a") if getattr(record, c) is not None]
    return nominal_calibration(chans, antialias=inst.x.filter)


def identify_joints(out: Path, quick: bool, progress: Progress = None) -> dict[str, Any]:
    """Run the rig for each joint, identify it, write ``joints/<name>.json``; returns facts."""
    duration = 1.0 if quick else 4.0
    ramp = 1.0 if quick else 2.0
    grid = 12 if quick else 20
    facts: dict[str, Any] = {}
    for i, (name, spec) in enumerate(JOINTS.items()):
        say(progress, f"rig test and identification: {name}")
        rig = Rig(mass=RIG_MASS).attach(*spec["elements"])
        inst = paper_instruments(RIG_SEED + i, max_delay=0.0, gain_error=0.0)
        run = run_rig(rig, RampedSine(amplitude=spec["drive"], frequency=20.0, ramp_period=ramp),
                      inst, fs=RIG_FS, duration=duration, seed=RIG_SEED + 100 + i)
        ident = identify(run.record, mass=RIG_MASS, terms=spec["terms"], grid=grid,
                         calibration=declared_chain(run.record, inst), refine_delay=False)
        save_joint(ident.joint, out / "joints" / f"{name}.json")
        rec = run.record
        facts[name] = {"ident": ident, "truth": run.truth.surface, "title": spec["title"],
                       "x_range": (float(np.min(rec.require("x"))), float(np.max(rec.require("x")))),
                       "v_range": (float(np.min(rec.require("v"))), float(np.max(rec.require("v")))),
                       "n": int(rec.n), "duration": duration, "drive": spec["drive"]}
    return facts


def _params(surface: Any) -> dict[str, float]:
    return {f"{t.type}.{p}": getattr(t, p) for t in surface.terms for p in t.PARAMS}


def _stds(surface: Any) -> dict[str, float]:
    return {f"{t.type}.{p}": t.std.get(p, 0.0) for t in surface.terms for p in t.PARAMS}


# -- 2. the boom file ---------------------------------------------------------------------------
def boom_toml(law: str = "surface") -> str:
    """The boom file of the study (joint paths relative to it, in ``joints/``)."""
    lines = ["# forcestate case boom: the paper's Fig. 1 boom on a free spacecraft",
             "[boom]", 'base = "free"', f"base_mass = {BASE_MASS!r}", ""]
    for m, link in zip(NODE_MASSES, LAYOUT, strict=True):
        lines += ["[[boom.node]]", f"mass = {m!r}"]
        if link == "tube":
            lines += [f"k = {TUBE_K!r}", f"c = {TUBE_C!r}"]
        else:
            lines += [f'joint = "joints/{link}.json"', f'law = "{law}"']
        lines.append("")
    lines += ["[gravity]", f"g = {G!r}", "offload = 0.0", ""]
    return "\n".join(lines)


# -- 4. time response ---------------------------------------------------------------------------
def _spectrum(t: np.ndarray, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """One-sided amplitude spectrum [m] of x - mean, Hann window."""
    y = (x - np.mean(x)) * np.hanning(x.size)
    amp = 2.0 * np.abs(np.fft.rfft(y)) / np.sum(np.hanning(x.size))
    return np.fft.rfftfreq(x.size, t[1] - t[0]), amp


def _peak_frequency(f: np.ndarray, a: np.ndarray, lo: float) -> float:
    sel = f >= lo
    return float(f[sel][np.argmax(a[sel])])


# -- figures ------------------------------------------------------------------------------------
def _figure_joint_maps(facts: dict[str, Any], out: Path, dpi: int) -> list[str]:
    names = []
    for name, fc in facts.items():
        ident = fc["ident"]
        fig = Figure(figsize=(12.0, 4.8), layout="constrained")
        ax3 = fig.add_subplot(1, 2, 1, projection="3d")
        ax2 = fig.add_subplot(1, 2, 2)
        plot_surface(ident.fsmap, ax3, fitted=ident.joint.surface,
                     title=f"{fc['title']}: force-state map (rig, 20 Hz)")
        plot_projection(ident.fsmap, ax2, fitted=ident.joint.surface,
                        title="projection on the v = 0 plane")
        save_png(fig, out / f"joint_{name}_map.png", dpi=dpi)
        names.append(f"joint_{name}_map.png")
    return names


def _figure_link_states(eo: EarthOrbit, out: Path, dpi: int) -> list[str]:
    names = []
    for j, link in enumerate(eo.boom.links, start=1):
        if link.kind != "joint":
            continue
        es = eo.joint_states(j)
        fig = Figure(figsize=(13.0, 5.0), layout="constrained")
        ax3 = fig.add_subplot(1, 2, 1, projection="3d")
        ax2 = fig.add_subplot(1, 2, 2)
        name = LAYOUT[j - 1]
        plot_tangent_planes(link.law, es, ax3, title=f"link {j} ({name}): Earth and Space IC")
        plot_static_states(link.law, es, ax2,
                           title=f"link {j}: v = 0 plane, 1 g load {es.earth.state.load:.4g} N")
        save_png(fig, out / f"link{j}_earth_orbit.png", dpi=dpi)
        names.append(f"link{j}_earth_orbit.png")
    return names


def _figure_offload(sweep: dict[str, Any], out: Path, dpi: int) -> str:
    fig = Figure(figsize=(7.0, 4.2), layout="constrained")
    ax = fig.add_subplot()
    off = np.array(sweep["offload"])
    f = np.array(sweep["frequencies"])
    for r in range(f.shape[1]):
        ax.plot(off * 100, f[:, r], "o-", color=f"C{r}", label=f"mode {r + 1}")
        ax.axhline(sweep["orbit"][r], color=f"C{r}", linestyle=":", linewidth=1.0)
    ax.set_xlabel("off-loading of the 1 g suspension [% of the weight]")
    ax.set_ylabel("natural frequency [Hz] (tangent)")
    ax.set_title("1 g modes against off-loading (dotted: orbit)")
    ax.grid(True, linewidth=0.3, alpha=0.5)
    ax.legend(fontsize=8)
    save_png(fig, out / "offload_sweep.png", dpi=dpi)
    return "offload_sweep.png"


def _figure_response(runs: dict[str, Any], eo: EarthOrbit, out: Path, dpi: int) -> list[str]:
    tip = len(NODE_MASSES)
    fig = Figure(figsize=(10.0, 6.4), layout="constrained")
    ax1, ax2 = fig.subplots(2, 1)
    plot_responses(runs, tip, ax1, title=f"tip (node {tip}) after an impulse of "
                                         f"{IMPULSE['area']:g} N s on the tip")
    for name, res in (("earth", eo.earth), ("orbit", eo.orbit)):
        r = runs[name]
        f, a = _spectrum(np.asarray(r.t), node_motion(r, tip))
        col = "tab:red" if name == "earth" else "tab:blue"
        ax2.semilogy(f, np.maximum(a * 1e3, 1e-9), color=col, linewidth=1.0,
                     label=f"{'1 g' if name == 'earth' else 'orbit'} response")
        for i in res.flexible():
            ax2.axvline(res.modes[i].frequency, color=col, linestyle=":", linewidth=1.0)
    fmax = 1.6 * max(m.frequency for m in (*eo.earth.modes, *eo.orbit.modes))
    ax2.set_xlim(0.0, fmax)
    ax2.set_xlabel("frequency [Hz]")
    ax2.set_ylabel("spectrum of x[tip] - x[0] [mm]")
    ax2.set_title("spectra of the tip response; dotted: tangent natural frequencies")
    ax2.grid(True, linewidth=0.3, alpha=0.5)
    ax2.legend(fontsize=8)
    save_png(fig, out / "response_earth_orbit.png", dpi=dpi)
    return ["response_earth_orbit.png"]


def _simple_figures(eo: EarthOrbit, eo_sec: EarthOrbit, out: Path, dpi: int) -> list[str]:
    names = []
    for tag, e in (("tangent", eo), ("secant", eo_sec)):
        fig = Figure(figsize=(10.0, 4.0), layout="constrained")
        plot_mode_comparison(e, fig.subplots(1, 2))
        save_png(fig, out / f"modes_{tag}.png", dpi=dpi)
        fig = Figure(figsize=(10.0, 4.0), layout="constrained")
        plot_link_properties(e, fig.subplots(1, 2))
        save_png(fig, out / f"links_{tag}.png", dpi=dpi)
        names += [f"modes_{tag}.png", f"links_{tag}.png"]
    fig = Figure(figsize=(7.0, 4.2), layout="constrained")
    plot_static_deflection(eo, fig.add_subplot())
    save_png(fig, out / "static_deflection.png", dpi=dpi)
    fig = Figure(figsize=(11.0, 4.2), layout="constrained")
    a1, a2 = fig.subplots(1, 2, sharey=True)
    plot_mode_shapes(eo.earth, a1)
    plot_mode_shapes(eo.orbit, a2)
    save_png(fig, out / "mode_shapes.png", dpi=dpi)
    return names + ["static_deflection.png", "mode_shapes.png"]


# -- report ---------------------------------------------------------------------------------------
def _fmt(v: Any, spec: str = ".5g") -> str:
    if v is None:
        return "-"
    if isinstance(v, float) and not math.isfinite(v):
        return "inf"
    return format(v, spec)


def _pct(v: float | None) -> str:
    return "-" if v is None else f"{100 * v:+.1f} %"


def _ident_table(facts: dict[str, Any]) -> list[str]:
    rows = ["| joint | parameter | true | identified | std | error |", "|---|---|---|---|---|---|"]
    for name, fc in facts.items():
        got, std = _params(fc["ident"].joint.surface), _stds(fc["ident"].joint.surface)
        true = _params(fc["truth"])
        for key, val in got.items():
            tv = true.get(key)
            err = "-" if not tv else f"{100 * (val - tv) / tv:+.2f} %"
            rows.append(f"| {name} | {key} | {_fmt(tv)} | {_fmt(val)} | {_fmt(std[key], '.2g')} | {err} |")
    return rows


def _link_table(eo: EarthOrbit) -> list[str]:
    rows = ["| link | law | 1 g load [N] | x0 1 g [mm] | stick band 1 g [mm] | x0 orbit [mm] | "
            "k 1 g [N/m] | k orbit [N/m] | dk | c 1 g [N s/m] | c orbit [N s/m] | dc |",
            "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for j, (e, o, d) in enumerate(zip(eo.earth_links, eo.orbit_links, eo.link_differences(),
                                      strict=True), start=1):
        band = f"{1e3 * e.band[0]:.4g} .. {1e3 * e.band[1]:.4g}" if e.band[1] > e.band[0] else "point"
        rows.append(f"| {j} | {LAYOUT[j - 1]} | {e.load:.4g} | {1e3 * e.x0:.4g} | {band} | "
                    f"{1e3 * o.x0:.3g} | {e.k:.5g} | {o.k:.5g} | {_pct(d['dk_rel'])} | {e.c:.4g} | "
                    f"{o.c:.4g} | {_pct(d['dc_rel'])} |")
    return rows


def _mode_table(eo: EarthOrbit) -> list[str]:
    rows = ["| mode | f 1 g [Hz] | f orbit [Hz] | df | zeta 1 g [%] | zeta orbit [%] | MAC |",
            "|---|---|---|---|---|---|---|"]
    r = 0
    for d in eo.mode_differences():
        if d["kind"] == ["rigid", "rigid"]:
            continue
        r += 1
        ze, zo = d["earth_damping_ratio"], d["orbit_damping_ratio"]
        rows.append(f"| {r} | {d['earth_frequency']:.4g} | {d['orbit_frequency']:.4g} | "
                    f"{_pct(d['df_rel'])} | {_fmt(None if ze is None else 100 * ze, '.3g')} | "
                    f"{_fmt(None if zo is None else 100 * zo, '.3g')} | {d['mac']:.3f} |")
    return rows


def _flexible_freqs(res: Any) -> list[float]:
    return [res.modes[i].frequency for i in res.flexible()]


def run(out: Path, quick: bool = False, progress: Progress = None) -> dict[str, Any]:
    """Run the study into ``out``: joint files, boom files, figures, summary.json, report.md."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    t_start = time.perf_counter()
    facts = identify_joints(out, quick, progress)
    write_text(out / "boom.toml", boom_toml("surface"))
    write_text(out / "boom_table.toml", boom_toml("table"))
    boom = load_boom(out / "boom.toml")
    boom_tab = load_boom(out / "boom_table.toml")

    say(progress, "1 g and orbit states, tangent and secant modes")
    eo = earth_orbit(boom)
    eo_sec = earth_orbit(boom, amplitude=AMPLITUDE)
    eo_tab = earth_orbit(boom_tab)

    say(progress, "off-loading sweep")
    offloads = [0.0, 0.5, 0.9, 1.0] if quick else [0.0, 0.25, 0.5, 0.75, 0.9, 0.95, 1.0]
    n_show = 3
    sweep_f = [_flexible_freqs(boom_modes(boom.replace(offload=o), "earth"))[:n_show]
               for o in offloads]
    sweep = {"offload": offloads, "frequencies": sweep_f,
             "orbit": _flexible_freqs(eo.orbit)[:n_show]}

    say(progress, "time response to the same disturbance in 1 g and in orbit")
    t_end = 0.5 if quick else 3.0
    tip = len(NODE_MASSES)
    load = Impulse(node=tip, **IMPULSE)
    runs = {state: simulate(boom, load, t_end, state=state, output_interval=1e-3)
            for state in ("earth", "orbit")}
    resp: dict[str, Any] = {}
    for state, r in runs.items():
        x = node_motion(r, tip)
        f, a = _spectrum(np.asarray(r.t), x)
        res = eo.earth if state == "earth" else eo.orbit
        f1 = _flexible_freqs(res)[0]
        resp[state] = {"success": r.success, "message": r.message, "method": r.method,
                       "dt": r.dt, "peak_tip_displacement": float(np.max(np.abs(x))),
                       "spectral_peak": _peak_frequency(f, a, 0.5 * f1),
                       "predicted_modes": _flexible_freqs(res),
                       "frequency_resolution": float(f[1] - f[0])}
        if r.energy is not None:
            resp[state]["energy"] = r.energy.summary()

    hb = forced_response(boom, quick, progress)

    say(progress, "figures")
    dpi = 50 if quick else 130  # the quick setting checks the figures, not their looks
    figs = _figure_joint_maps(facts, out, dpi)
    figs += _simple_figures(eo, eo_sec, out, dpi)
    figs += _figure_link_states(eo, out, dpi)
    figs.append(_figure_offload(sweep, out, dpi))
    figs += _figure_response(runs, eo, out, dpi)
    figs += hb_figures(hb, out, dpi)

    summary: dict[str, Any] = {
        "study": "boom", "quick": quick,
        "boom": {"base": boom.base, "base_mass": BASE_MASS, "node_masses": list(NODE_MASSES),
                 "layout": list(LAYOUT), "tube": {"k": TUBE_K, "c": TUBE_C}, "g": G,
                 "files": ["boom.toml", "boom_table.toml"]},
        "joints": {name: {"title": fc["title"], "true": _params(fc["truth"]),
                          "identified": _params(fc["ident"].joint.surface),
                          "std": _stds(fc["ident"].joint.surface),
                          "record": {"samples": fc["n"], "duration": fc["duration"],
                                     "drive_amplitude": fc["drive"], "drive_frequency": 20.0,
                                     "x_range": list(fc["x_range"]), "v_range": list(fc["v_range"])},
                          "file": f"joints/{name}.json"}
                   for name, fc in facts.items()},
        "earth_orbit": {"tangent": eo.to_dict(), "secant": eo_sec.to_dict(),
                        "table_laws": {"modes": {"earth": _flexible_freqs(eo_tab.earth),
                                                 "orbit": _flexible_freqs(eo_tab.orbit)}}},
        "offload_sweep": sweep,
        "response": resp,
        "harmonic_balance": hb_summary(hb),
        "figures": figs,
        "elapsed": time.perf_counter() - t_start,
    }
    write_json(out / "summary.json", summary)
    write_text(out / "report.md", _report(summary, facts, eo, eo_sec, eo_tab))
    return summary


def _report(s: dict[str, Any], facts: dict[str, Any], eo: EarthOrbit, eo_sec: EarthOrbit,
            eo_tab: EarthOrbit) -> str:
    L = ["# 1 g versus orbit: a jointed spacecraft boom", ""]
    if s["quick"]:
        L += ["*Quick setting: short rig records and a short response; numbers are coarse.*", ""]
    L += ["The boom of the paper's Fig. 1: a spacecraft (free base, "
          f"{BASE_MASS:g} kg) and five lumped masses ({', '.join(f'{m:g}' for m in NODE_MASSES)} kg, "
          "base outward) joined by three identified joints and two linear tube segments "
          f"(k = {TUBE_K:g} N/m, c = {TUBE_C:g} N s/m): links " +
          ", ".join(f"{j} {n}" for j, n in enumerate(LAYOUT, start=1)) + ".",
          "", "In 1 g the boom hangs along gravity (g = 9.81 m/s^2, no off-loading) from the "
          "spacecraft, which a soft fixture holds (statically it carries the weight; "
          "dynamically it is far below the boom's modes, so both states keep the free base "
          "and differ only in the joints' states). Boom files: `boom.toml` (fitted surfaces), "
          "`boom_table.toml` (the lookup tables of the same joints).", "",
          "## 1. Joints identified on the virtual rig", "",
          "Each joint was tested on the paper's reference article (2 kg on flexures, 11 Hz) "
          "with the element attached, driven by a ramped sine at 20 Hz, measured with "
          "instruments adding 0.5 % noise and accelerometer drift (delays and gains taken as "
          "calibrated), and identified by force-state mapping (`joints.identify.pipeline`) with the "
          "terms named. The identified linear term includes the rig's flexures: it is part "
          "of the joint as mounted.", ""]
    L += _ident_table(facts)
    L += [""] + [f"![{n}](joint_{n}_map.png)" for n in facts] + [""]
    L += ["## 2. Static states in 1 g and in orbit", "",
          "Each link carries the weight outboard of it. Friction makes the static state a "
          "band (any displacement the friction can hold); the state linearized about is its "
          "centre (`rule = centre`: where a joint settles once shaken). Microslip friction "
          "creeps at rest, so its state is a point; the band an ideal Coulomb joint would "
          "have is shown.", "", "![static](static_deflection.png)", "",
          "## 3. Link properties and modes, tangent", ""]
    L += _link_table(eo) + [""] + _mode_table(eo) + [""]
    L += ["Differences are orbit - earth, relative to earth. MAC compares the real mode "
          "shapes of the paired modes.", "", "![modes](modes_tangent.png)", "",
          "![links](links_tangent.png)", "", "![shapes](mode_shapes.png)", ""]
    L += [f"![link{j}](link{j}_earth_orbit.png)" for j, lk in enumerate(eo.boom.links, start=1)
          if lk.kind == "joint"]
    L += ["", f"## 4. Secant at {AMPLITUDE * 1e3:g} mm of link motion", "",
          "The same comparison with every link replaced by its secant (describing function) "
          f"at {AMPLITUDE * 1e3:g} mm amplitude of its relative motion, at each mode's own "
          "frequency: friction now dissipates energy per cycle and the bumpers are met "
          "where the amplitude reaches them.", ""]
    L += _link_table(eo_sec) + [""] + _mode_table(eo_sec) + [""]
    L += ["![modes](modes_secant.png)", "", "![links](links_secant.png)", ""]
    tab = s["earth_orbit"]["table_laws"]["modes"]
    L += ["### Surfaces or tables", "",
          "The same boom with the joints' lookup tables (bilinear over the cell means) "
          "instead of the fitted surfaces, tangent modes [Hz]:", "",
          "| mode | surface 1 g | table 1 g | surface orbit | table orbit |", "|---|---|---|---|---|"]
    for r, (a, b, c, d) in enumerate(zip(_flexible_freqs(eo.earth), tab["earth"],
                                         _flexible_freqs(eo.orbit), tab["orbit"], strict=False), start=1):
        L.append(f"| {r} | {a:.4g} | {b:.4g} | {c:.4g} | {d:.4g} |")
    L += ["", "A table's slopes come from a local fit over its cells (`joints.linearize.linearization`), so "
          "they smooth the friction ramp and the contact corner over a cell.", ""]
    sw = s["offload_sweep"]
    L += ["## 5. Off-loading", "",
          "A suspension carrying a fraction of the weight moves the 1 g state towards the "
          "orbit state. Tangent natural frequencies [Hz]:", "",
          "| off-loading | " + " | ".join(f"mode {r + 1}" for r in range(len(sw["orbit"]))) + " |",
          "|---|" + "---|" * len(sw["orbit"])]
    for o, fs in zip(sw["offload"], sw["frequencies"], strict=True):
        L.append(f"| {100 * o:g} % | " + " | ".join(f"{f:.4g}" for f in fs) + " |")
    L.append("| orbit | " + " | ".join(f"{f:.4g}" for f in sw["orbit"]) + " |")
    L += ["", "![offload](offload_sweep.png)", "", "## 6. Time response to the same disturbance", "",
          f"A half-sine impulse of {IMPULSE['area']:g} N s ({IMPULSE['width'] * 1e3:g} ms) on the "
          "tip, from the 1 g equilibrium with gravity acting and from rest in orbit; the full "
          "nonlinear boom integrated by `structure.simulate.integrate`.", "",
          "Tip motion is taken relative to the spacecraft (the impulse also sets the whole boom "
          "drifting, a rigid-body motion of no interest here).", "",
          "| state | path | step [s] | peak tip motion [mm] | spectral peak [Hz] | "
          "tangent modes [Hz] | energy balance residual |", "|---|---|---|---|---|---|---|"]
    for state, r in s["response"].items():
        e = r.get("energy", {})
        resid = e.get("closure")
        L.append(f"| {state} | {r['method']} | {r['dt']:.3g} | {1e3 * r['peak_tip_displacement']:.4g} | "
                 f"{r['spectral_peak']:.4g} (+- {r['frequency_resolution'] / 2:.2g}) | "
                 + ", ".join(f"{f:.4g}" for f in r["predicted_modes"]) + f" | {_fmt(resid, '.2g')} |")
    L += ["", "![response](response_earth_orbit.png)", "",
          "The response is nonlinear (friction, contact), so its spectral peaks sit near, not on, "
          "the tangent frequencies: they are the small-amplitude limit.", ""]
    L += hb_report(s["harmonic_balance"])
    return "\n".join(L) + "\n"
