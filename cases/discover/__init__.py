"""What is the model missing? Effects hidden in virtual-rig and boom data, named, added, gap shrunk."""

from __future__ import annotations

import math
import time
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.figure import Figure

from cases.study import Progress, say
from joints.identify.memory import LAW_KIND
from joints.identify.pipeline import prepare
from joints.io.files import write_json, write_text
from joints.laws.memory import Jenkins
from joints.laws.surface import Surface
from joints.laws.terms import Coulomb, Cubic, Linear, QuadraticDamping
from joints.measure.calibration import calibrate
from joints.measure.instruments import paper_instruments
from joints.plots.maps import save_png
from joints.rig import (
    AirDashpot,
    Bumpers,
    CubicSpring,
    Flexure,
    Friction,
    Rig,
    calibration_run,
    paper_flexure,
    run_rig,
)
from joints.rig.drives import BandLimitedRandom, RampedSine
from structure.boom import Boom, Link
from structure.discover.compare import compare, rig_boom, virtual_test
from structure.discover.loop import Discovery, discover
from structure.plots import discover as dp
from structure.simulate.loads import Sampled

#: the paper's 2 kg / 11 Hz article, with a little flexure damping (undamped, any force
#: noise would ring for ever and no model could follow the record)
FLEXURE = Flexure(k=paper_flexure().k, c=3.0)
#: driven above resonance, like the paper's 20 Hz runs (no jumps between coexisting
#: responses of the hardening laws at this level)
DRIVE = RampedSine(amplitude=40.0, frequency=15.0, ramp_period=4.0)
#: the effects hidden in the rig data: (name, element, what the workflow should name)
RIG_SCENARIOS: tuple[tuple[str, Any, str | None], ...] = (
    ("friction", Friction(fc=4.0, v_slip=0.01), "coulomb"),
    ("cubic spring", CubicSpring(k3=4e8), "cubic"),
    ("bumpers", Bumpers(gap=1.5e-3, k=4e4, c=5.0), "deadband"),
    ("quadratic damping", QuadraticDamping(c2=40.0), "quadratic_damping"),
    ("air dashpot (memory)", AirDashpot(k_air=3000.0, c=20.0), "maxwell"),
    ("stick-slip joint (memory)", Jenkins(k=1.5e4, fs=4.0), "jenkins"),
    ("nothing hidden", None, None),
)
QUICK_RIG = ("friction", "nothing hidden")
#: the boom: three joints on a fixed base, friction hidden in joint 2, driven at the tip
BOOM_MASSES = (1.0, 0.8, 0.6)
BOOM_LINEAR = (Linear(k=2.0e4, c=3.0), Linear(k=1.5e4, c=2.0), Linear(k=1.0e4, c=2.0))
BOOM_HIDDEN = ((2, Coulomb(fc=3.0, v_slip=0.01)), (3, Cubic(k3=5e8)))
BOOM_DRIVE = RampedSine(amplitude=30.0, frequency=6.0, ramp_period=4.0)



def _boom(hidden: tuple[int, Any] | None) -> Boom:
    laws = [[t] for t in BOOM_LINEAR]
    if hidden is not None:
        laws[hidden[0] - 1].append(hidden[1])
    return Boom(BOOM_MASSES, tuple(Link(Surface(tuple(law))) for law in laws),
                source="three-joint boom")


def _rig_case(name: str, element: Any, expected: str | None, inst: Any, cal: Any, fs: float,
              duration: float, out: Path, progress: Progress, dpi: int) -> dict[str, Any]:
    rig = Rig(elements=(FLEXURE,) + ((element,) if element is not None else ()))
    # a memory effect shows only across frequencies: a broadband drive for the dashpot
    exc = (BandLimitedRandom(rms=15.0, f_lo=1.0, f_hi=60.0, duration=duration, seed=2)
           if isinstance(element, AirDashpot) else DRIVE)
    run = run_rig(rig, exc, inst, fs=fs, duration=duration, seed=3)
    rec, steps = prepare(run.record, cal)
    model = rig_boom(Surface((FLEXURE.term,)), run.truth.mass, source="flexure model")
    # the true model: the memoryless surface with the memory laws (an air dashpot has no law)
    truth_law = Surface(tuple(run.truth.surface.terms) + tuple(run.truth.memory))
    truth_gap = (compare(rig_boom(truth_law, run.truth.mass), rec).gap.overall
                 if not run.truth.dashpots else None)
    t0 = time.perf_counter()
    d = discover(model, rec, progress=progress)
    dt = time.perf_counter() - t0
    slug = name.split(" (")[0].replace(" ", "_")
    # quick: figures of the hidden effects only (drawing is most of a quick run's time)
    figs = _figures(d, out, f"rig_{slug}", f"rig, {name}", dpi) if dpi > 60 or expected else []
    named = [s.effect for s in d.accepted]
    stop = d.steps[-1] if d.steps and not d.steps[-1].accepted else None
    named_only = stop.effect if stop is not None and stop.effect in LAW_KIND else None
    truth_terms = {t.type: t.params for t in run.truth.surface.terms if t.type != "linear"}
    truth_terms.update({t.type: t.params for t in run.truth.memory})
    if isinstance(element, AirDashpot):
        truth_terms = {"maxwell": {"k": element.k_air, "c": element.c}}
    got = d.accepted[0].params if d.accepted else (
        stop.params if stop is not None and named_only else {})
    found = named[0] if named else named_only
    return {
        "name": name, "hidden": expected, "named": found, "added": named,
        "correct": found == expected, "params": got,
        "truth": truth_terms.get(expected, {}) if expected else {},
        "gap_before": d.first.gap.overall, "gap_after": d.last.gap.overall,
        "gap_ratio": d.last.gap.overall / d.first.gap.overall,
        "truth_gap": truth_gap, "message": d.message, "seconds": dt,
        "prepare": [s.text for s in steps], "figures": figs,
        "ranking": (d.steps[0].evidence[0].ranking.to_dict()
                    if d.steps and d.steps[0].evidence[0].ranking is not None else None),
    }


def _figures(d: Discovery, out: Path, stem: str, label: str, dpi: int) -> list[str]:
    names = []
    step = d.steps[0] if d.steps else None
    if step is not None:
        link = step.link or 1
        ev = next(e for e in step.evidence if e.link == link)
        # the studies' joints sit on a fixed base, so every link is observable and ranked
        assert ev.residual is not None and ev.ranking is not None
        fig = dp.residual_figure(ev.residual, title=f"{label}: residual of the model as given "
                                                    f"(link {link}; {ev.residual.explained:.0%} "
                                                    "a function of the state)")
        save_png(fig, out / f"{stem}_residual.png", dpi=dpi)
        ax = dp._axes(None, size=(7.0, 0.45 * len(ev.ranking.candidates) + 1.4))
        title = f"{label}: candidate effects on link {link}"
        mem = ev.memory
        if mem is not None and mem.choice is not None and mem.law is not None:
            # the memory law is scored on the same held-out blocks, beside the ranking
            base = ev.ranking.rms_baseline
            gain = 1.0 - (mem.choice.scores[mem.law] / base) ** 2 if base > 0 else 0.0
            title += f"\n{mem.kind.kind}: linear + {mem.law} explains {gain:.0%} held out"
        dp.plot_ranking(ev.ranking, ax, title=title)
        save_png(ax.figure, out / f"{stem}_ranking.png", dpi=dpi)
        names += [f"{stem}_residual.png", f"{stem}_ranking.png"]
    node = d.boom.n_nodes
    fig = dp.overlay_figure(d.first, d.last if d.accepted else None, node=node,
                            title=f"{label}: node {node}, measured, model as given and with "
                                  f"{', '.join(str(s.effect) for s in d.accepted) or 'nothing'} added")
    save_png(fig, out / f"{stem}_overlay.png", dpi=dpi)
    names.append(f"{stem}_overlay.png")
    return names


def _boom_case(hidden: tuple[int, Any] | None, duration: float, fs: float, out: Path,
               progress: Progress, dpi: int) -> dict[str, Any]:
    t = np.arange(0.0, duration + 0.5 / fs, 1.0 / fs)
    load = Sampled(t, BOOM_DRIVE.force(t), (3,), source="tip shaker")
    truth = _boom(hidden)
    rec = virtual_test(truth, load, duration, fs, noise_rel=0.005, seed=1)
    truth_gap = compare(truth, rec).gap.overall
    t0 = time.perf_counter()
    d = discover(_boom(None), rec, progress=progress)
    dt = time.perf_counter() - t0
    tag = "nothing" if hidden is None else f"{hidden[1].type}_joint{hidden[0]}"
    stem = f"boom_{tag}"
    step = d.steps[0]
    if dpi <= 60 and hidden is None:
        figs: list[str] = []
    else:
        figs = _figures(d, out, stem, f"boom, {tag.replace('_', ' ')}", dpi) + \
            _boom_figures(d, out, stem, dpi)
    added = [(s.effect, s.link) for s in d.accepted]
    return {
        "name": f"boom, {tag.replace('_', ' ')}",
        "hidden": None if hidden is None else {"effect": hidden[1].type, "link": hidden[0],
                                               "params": hidden[1].params},
        "added": [{"effect": e, "link": j} for e, j in added],
        "correct": (added == [] if hidden is None else added[:1] == [(hidden[1].type, hidden[0])]),
        "params": d.accepted[0].params if d.accepted else {},
        "gap_before": d.first.gap.overall, "gap_after": d.last.gap.overall,
        "gap_ratio": d.last.gap.overall / d.first.gap.overall, "truth_gap": truth_gap,
        "links_explained": {e.link: None if e.residual is None else e.residual.explained
                            for e in step.evidence},
        "message": d.message, "seconds": dt, "figures": figs,
    }


def _boom_figures(d: Discovery, out: Path, stem: str, dpi: int) -> list[str]:
    """Every link's residual on one force scale, and the gap per window."""
    step = d.steps[0]
    fig = Figure(figsize=(15.0, 4.6), layout="constrained")
    # one force scale for all links, so that the wrong joint stands out at a glance
    zmax = max(float(np.nanmax(np.abs(np.where(e.residual.map.valid, e.residual.map.mean,
                                                np.nan)))) for e in step.evidence
               if e.residual is not None)
    for k, ev in enumerate(step.evidence, start=1):
        if ev.residual is None:  # a link the record does not observe has no map to draw
            continue
        ax = fig.add_subplot(1, len(step.evidence), k, projection="3d")
        dp.plot_residual_surface(ev.residual, ax,
                                 title=f"link {ev.link}: {ev.residual.explained:.0%} a function "
                                       "of the state")
        ax.set_box_aspect(None, zoom=0.82)
        ax.set_zlim(-1.05 * zmax, 1.05 * zmax)
    fig.suptitle("in-situ residual force-state maps of the boom's links (model as given)")
    save_png(fig, out / f"{stem}_links.png", dpi=dpi)
    ax = dp._axes(None)
    dp.plot_gap_windows(d.first.gap, d.last.gap if d.accepted else None, ax,
                        title="boom: gap per time window, before and after")
    save_png(ax.figure, out / f"{stem}_windows.png", dpi=dpi)
    return [f"{stem}_links.png", f"{stem}_windows.png"]


def _fmt(v: Any) -> str:
    if isinstance(v, float):
        return f"{v:.4g}" if math.isfinite(v) else "-"
    return "-" if v is None else str(v)


def _report(summary: dict[str, Any]) -> str:
    lines = ["# What is the model missing?", "",
             "Effects hidden in the data of the virtual rig (the paper's 2 kg / 11 Hz flexure "
             "article measured through paper-like instruments: 0.5 % noise, channel delays, "
             "gains, accelerometer drift, corrected by a proof-mass calibration) and of a "
             "three-joint boom (node records with 0.5 % noise). The model given to the "
             "workflow is the flexure alone (rig) or linear joints (boom). Each step compares "
             "the model with the record (simulated with the measured force from the measured "
             "start), maps the residual force over the state (in situ for the boom's links), "
             "ranks the candidate effects held out, adds the winner, refits and re-simulates.",
             "",
             "Gap: normalised RMS error of displacement and velocity, sqrt((g_x^2 + g_v^2)/2), "
             "g_x = rms(x_sim - x_meas) / rms(x_meas).", "",
             "## Rig", "",
             "| hidden | named | params (fitted) | truth | gap before | gap after | after / "
             "before | true model's gap |", "|---|---|---|---|---|---|---|---|"]
    for r in summary["rig"]:
        p = ", ".join(f"{k} = {v:.4g}" for k, v in r["params"].items())
        tr = ", ".join(f"{k} = {v:.4g}" for k, v in r["truth"].items())
        lines.append(f"| {r['name']} | {r['named'] or 'nothing'} | {p or '-'} | {tr or '-'} | "
                     f"{_fmt(r['gap_before'])} | {_fmt(r['gap_after'])} | "
                     f"{_fmt(r['gap_ratio'])} | {_fmt(r['truth_gap'])} |")
    lines += ["", "![gaps](gaps.png)", ""]
    for r in summary["rig"]:
        lines += [f"### {r['name']}", "", f"{r['message']}", ""]
        lines += [f"![{f}]({f})" for f in r["figures"]] + [""]
    lines += ["## Boom", "", "| hidden | added | gap before | gap after | after / before | "
              "residual explained by the state, per link |", "|---|---|---|---|---|---|"]
    for b in summary["boom"]:
        hid = "nothing" if b["hidden"] is None else f"{b['hidden']['effect']} in joint " \
                                                    f"{b['hidden']['link']}"
        add = ", ".join(f"{a['effect']} in joint {a['link']}" for a in b["added"]) or "nothing"
        ex = ", ".join(f"{k}: {v:.0%}" for k, v in b["links_explained"].items())
        lines.append(f"| {hid} | {add} | {_fmt(b['gap_before'])} | {_fmt(b['gap_after'])} | "
                     f"{_fmt(b['gap_ratio'])} | {ex} |")
    lines.append("")
    for b in summary["boom"]:
        lines += [f"### {b['name']}", "", b["message"], ""]
        lines += [f"![{f}]({f})" for f in b["figures"]] + [""]
    return "\n".join(lines)


def run(out: Path, quick: bool = False, progress: Progress = None) -> dict[str, Any]:
    """Run the study into ``out``; returns the summary written to ``summary.json``.

    Parameters
    ----------
    out : Path   output folder (created)
    quick : bool   two rig scenarios and the boom on shorter records (seconds)
    progress : callable(str), optional
    """
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    fs, duration = (1000.0, 8.0) if quick else (2000.0, 16.0)
    # figures dominate the quick run's time: drawn coarser there
    dpi = 60 if quick else 130
    inst = paper_instruments(seed=11)
    say(progress, "calibrating the instruments on the proof mass")
    cal = calibrate(calibration_run(inst, fs=fs, duration=duration, seed=5).record, 1.0)
    rig_rows = []
    for name, element, expected in RIG_SCENARIOS:
        if quick and name not in QUICK_RIG:
            continue
        say(progress, f"rig: {name}")
        rig_rows.append(_rig_case(name, element, expected, inst, cal, fs, duration, out, None,
                                  dpi))
    boom_rows = []
    for hidden in (BOOM_HIDDEN[:1] if quick else BOOM_HIDDEN) + (None,):
        say(progress, f"boom: {'nothing hidden' if hidden is None else hidden[1].type}")
        boom_rows.append(_boom_case(hidden, 8.0 if quick else 16.0, 1000.0, out, None, dpi))
    ax = dp._axes(None, size=(9.0, 3.8))
    rows = rig_rows + boom_rows
    dp.plot_gap_levels([r["name"].replace(" (memory)", "").replace("boom, ", "boom\n")
                        for r in rows], [r["gap_before"] for r in rows],
                       [r["gap_after"] for r in rows], ax, limit=None,
                       title="gap of the model as given and after the workflow",
                       ylabel="gap (normalised RMS error)")
    ax.tick_params(axis="x", labelsize=7)
    save_png(ax.figure, out / "gaps.png", dpi=dpi)
    summary = {"study": "discover", "quick": quick, "fs": fs, "duration": duration,
               "rig": rig_rows, "boom": boom_rows,
               "all_correct": all(r["correct"] for r in rows)}
    write_json(out / "summary.json", summary)
    write_text(out / "report.md", _report(summary))
    return summary
