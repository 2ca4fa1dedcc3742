"""The reference paper's experiments rerun on the virtual rig: Tables 1-3, Figs. 6-13, error analysis.

Crawley and Aubert's force-state mapping paper tested a 2 kg mass on 11 Hz flexures with a
light air dashpot, a friction device, a cubic wire spring and rubber bumpers, at 5, 20 and
50 Hz.  This study builds each configuration on :mod:`joints.rig`, measures it through the
paper's kind of instrument chain (:func:`joints.measure.instruments.paper_instruments`: 0.5 % noise
on every channel, delays up to 0.5 ms, 1 % gain errors, Bessel filters, accelerometer drift),
calibrates the chain on a 1 kg proof mass as the paper did, identifies every joint by
force-state mapping (:func:`joints.identify.pipeline.identify`) and sets each identified value beside
the rig's truth.  It writes the analogues of the paper's tables and figures, the error
analysis (net-force error against the ratio of drive to natural frequency), ``summary.json``
and ``report.md`` into ``out``.

Every identified joint is written as a joint file, ``out/joints/<experiment>_<freq>hz.json``
(surface and table), for ``forcestate linearize``; the cubic, friction and bumper joints are
linearized about their 1 g and orbit states, the analogue of the paper's Fig. 13
(:mod:`cases.paper.linearization`, ``fig13_<experiment>.png``).
"""

from __future__ import annotations

import dataclasses
import json
import math
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from cases.paper.compare import Row, compare
from cases.paper.dashpot import PlanarPath, fit_maxwell
from cases.paper.decay import free_decay
from cases.paper.errors import error_analysis
from cases.paper.experiments import (
    BUMPERS,
    CUBIC,
    DAMPER,
    FRICTION,
    LVT,
    MASS,
    Drive,
    Experiment,
    experiments,
    ramp_period,
)
from cases.paper.figures import damper_figure, error_figure
from cases.paper.linearization import carrying, earth_vs_space_study, hysteresis_study
from cases.paper.report import write_report
from cases.study import Progress
from joints.errors import ForcestateError
from joints.identify.accuracy import TARGETS as ACCURACY_TARGETS
from joints.identify.fsmap import force_state_map
from joints.identify.pipeline import Identification, identify
from joints.io.files import write_json
from joints.io.jointfile import save_joint
from joints.laws.surface import Surface
from joints.laws.terms import Linear
from joints.measure.instruments import Instruments, paper_instruments
from joints.plots.maps import plot_projection, plot_surface, save_png
from joints.rig import PAPER_FN, Rig, calibration_run, run_rig
from joints.rig.drives import RampedSine
from joints.rig.elements import Flexure

#: the laboratory's instruments (delays and gains are properties of the chain)
INSTRUMENT_SEED = 2024
PROOF_MASS = 1.0  # [kg] the paper's calibration proof mass

#: the accuracy identify promises for drives at or below resonance
TARGETS = ACCURACY_TARGETS


@dataclass(frozen=True)
class Settings:
    """Record lengths and rates of a full or a quick run."""

    fs: float            # [Hz] sample rate
    duration: float      # [s] each test record
    ramp: float          # [s] ramp period of the drive envelope at 5 Hz
    cal_duration: float  # [s] calibration record
    ratios: tuple[float, ...]
    error_sets: int      # instrument sets of the Monte Carlo
    error_duration: float
    figures: bool        # every map's figures (quick: the first of each experiment)

    @classmethod
    def of(cls, quick: bool) -> Settings:
        if quick:
            return cls(fs=2500.0, duration=4.0, ramp=1.0, cal_duration=4.0,
                       ratios=(0.5, 1.0, 2.5), error_sets=1, error_duration=2.0,
                       figures=False)
        return cls(fs=5000.0, duration=20.0, ramp=2.0, cal_duration=20.0,
                   ratios=(0.25, 0.4, 0.6, 0.8, 1.0, 1.25, 1.6, 2.0, 2.5, 3.2, 4.0),
                   error_sets=6, error_duration=8.0, figures=True)


LABELS = {
    "spring": {"linear.k": "flexure k", "linear.c": "damping c",
               "coulomb#1.fc": "LVT friction fc", "coulomb#1.v_slip": "LVT microslip v_slip"},
    "damper": {"linear.k": "flexure + dashpot k", "linear.c": "dashpot c",
               "coulomb#1.fc": "LVT friction fc", "coulomb#1.v_slip": "LVT microslip v_slip"},
    "friction": {"linear.k": "flexure k", "linear.c": "damping c",
                 "coulomb#1.fc": "device friction fc", "coulomb#1.v_slip": "device microslip",
                 "coulomb#2.fc": "LVT friction fc", "coulomb#2.v_slip": "LVT microslip"},
    "cubic": {"linear.k": "flexure k", "linear.c": "damping c", "cubic.k3": "wire k3",
              "coulomb#1.fc": "LVT friction fc", "coulomb#1.v_slip": "LVT microslip"},
    "bumpers": {"linear.k": "flexure k", "linear.c": "damping c",
                "deadband.gap": "bumper gap", "deadband.k": "bumper contact k",
                "deadband.c": "bumper contact c", "coulomb#1.fc": "device friction fc",
                "coulomb#1.v_slip": "device microslip", "coulomb#2.fc": "LVT friction fc",
                "coulomb#2.v_slip": "LVT microslip"},
}


def _calibrate(inst: Instruments, s: Settings, seed: int) -> tuple[Any, dict[str, Any]]:
    """The paper's calibration: a proof mass measured through the chain."""
    from joints.measure.calibration import calibrate

    cal_run = calibration_run(inst, s.fs, s.cal_duration, seed, proof_mass=PROOF_MASS)
    cal = calibrate(cal_run.record, PROOF_MASS)
    truth = cal_run.truth
    info: dict[str, Any] = {"proof_mass": PROOF_MASS, "channels": {}}
    est = _cal_table(cal)
    for ch in ("force", "x", "v", "a"):
        info["channels"][ch] = {
            "delay_true": truth.delays[ch] - truth.delays["x"],
            "delay_estimated": est[ch]["delay"], "delay_std": est[ch]["delay_std"],
            "gain_true": truth.gains[ch] / truth.gains["x"],
            "gain_estimated": est[ch]["gain"], "gain_std": est[ch]["gain_std"]}
    return cal, info


def _cal_table(cal: Any) -> dict[str, dict[str, float]]:
    """Per channel: delay [s] relative to x and gain (measured / true), with their std."""
    out = {}
    for ch in ("force", "x", "v", "a"):
        out[ch] = {"delay": float(cal.delay[ch]), "delay_std": float(cal.delay_std[ch]),
                   "gain": float(cal.gain[ch]), "gain_std": float(cal.gain_std[ch])}
    return out


def _drive(d: Drive, s: Settings) -> RampedSine:
    # several carrier cycles per ramp at every frequency, the same ramp length otherwise
    return RampedSine(amplitude=d.amplitude, frequency=d.frequency,
                      ramp_period=ramp_period(d.frequency, max(s.ramp, 10.0 / d.frequency)))


def _plot_law(ident: Identification, flexure_removed: bool) -> tuple[Any, Surface, Any]:
    """The map to plot, the fitted law drawn over it, and the samples of the projection."""
    fit = ident.fit.surface
    x, v = ident.record.require("x"), ident.record.require("v")
    if not flexure_removed:
        return ident.fsmap, fit, (x, ident.f_net)
    # the paper took the flexure's stiffness out of the friction, cubic and bumper maps
    k = sum(t.k for t in fit.terms if isinstance(t, Linear))
    f = ident.f_net - k * x
    shown = Surface(tuple(t.replace(k=0.0) if isinstance(t, Linear) else t for t in fit.terms))
    fsmap = force_state_map(x, v, f, ident.fsmap.shape, min_count=ident.fsmap.min_count,
                            mass=ident.mass)
    return fsmap, shown, (x, f)


def _figures(exp: Experiment, d: Drive, ident: Identification, out: Path) -> dict[str, str]:
    fsmap, law, samples = _plot_law(ident, exp.flexure_removed)
    tag = f"{exp.key}_{d.frequency:g}hz"
    note = ", flexure stiffness removed" if exp.flexure_removed else ""
    arts = plot_surface(fsmap, fitted=law,
                        title=f"{exp.title}, driven at {d.frequency:g} Hz{note}\n"
                              "surface: cell means; black wire frame: fitted terms")
    save_png(arts[0].axes.figure, out / f"{tag}_surface.png")
    arts = plot_projection(fsmap, fitted=law, samples=samples,
                           title=f"{exp.title}, driven at {d.frequency:g} Hz\n"
                                 f"projection on the v = 0 plane{note}")
    save_png(arts[0].axes.figure, out / f"{tag}_projection.png")
    return {"surface": f"{tag}_surface.png", "projection": f"{tag}_projection.png"}


def damper_path(ident: Identification) -> PlanarPath:
    """What the planar fit of a damper record sees: its path, and the fit's friction columns."""
    rec = ident.record
    x, v = rec.require("x"), rec.require("v")
    # the fit's other columns: each further term's own basis (the friction's)
    others = [col for t in ident.fit.surface.terms if not isinstance(t, Linear)
              for col in np.asarray(t.basis(x, v)).T]
    return PlanarPath.of(rec.t, x, v, others)


def _run_one(exp: Experiment, d: Drive, inst: Instruments, cal: Any, s: Settings, seed: int,
             out: Path, figures: bool, quick: bool,
             paths: dict[float, PlanarPath] | None = None) -> dict[str, Any]:
    run = run_rig(exp.rig, _drive(d, s), inst, s.fs, s.duration, seed)
    ident = identify(run.record, mass=MASS, calibration=cal, terms=list(exp.terms))
    truth = run.truth.effective_surface
    rows = compare(truth, ident.fit.surface, LABELS[exp.key])
    res: dict[str, Any] = {
        "experiment": exp.key, "drive_hz": d.frequency, "force_amplitude": d.amplitude,
        "ratio": d.frequency / run.truth.natural_frequency,
        "x_peak": float(np.abs(run.truth.x).max()), "v_peak": float(np.abs(run.truth.v).max()),
        "rows": rows, "fit": {"rms": ident.fit.rms, "r2": ident.fit.r2, "n": ident.fit.n,
                              "message": ident.fit.message},
        "map_fit": None, "figures": {},
    }
    if ident.map_fit is not None:
        res["map_fit"] = compare(truth, ident.map_fit.surface, LABELS[exp.key])
    if exp.key == "damper":
        eq = run.truth.dashpot_equivalent()
        if eq is None:
            raise ForcestateError(f"paper: the {exp.key} rig has no dashpot equivalent")
        res["dashpot_equivalent"] = {"k": eq.k, "c": eq.c}
        if paths is not None:
            paths[d.frequency] = damper_path(ident)
    if figures:
        res["figures"] = _figures(exp, d, ident, out)
    res["joint_file"] = _save_joint(exp, d, ident, out, quick)
    return res


def _save_joint(exp: Experiment, d: Drive, ident: Identification, out: Path, quick: bool) -> str:
    """Write the identified joint (surface and table) where ``forcestate linearize`` reads it."""
    name = f"joints/{exp.key}_{d.frequency:g}hz.json"
    meta = {**ident.joint.meta, "study": "paper", "quick": quick, "experiment": exp.key,
            "title": exp.title, "drive_hz": d.frequency, "force_amplitude": d.amplitude,
            "mass": MASS}
    save_joint(dataclasses.replace(ident.joint, meta=meta), out / name)
    return name


def _row_dict(rows: list[Row]) -> dict[str, Any]:
    return {r.key: r.to_dict() for r in rows}


def _param(res: dict[str, Any], key: str) -> Row:
    row = next((r for r in res["rows"] if r.key == key), None)
    if row is None:
        raise ForcestateError(f"paper: {res['experiment']} run has no parameter {key!r}")
    return row


def _tables(results: list[dict[str, Any]], decays: dict[str, Any]) -> dict[str, Any]:
    """The analogues of the paper's Tables 1-3 and of its cubic and bumper results."""
    by = {(r["experiment"], r["drive_hz"]): r for r in results}
    k_true = Rig(mass=MASS).natural_frequency
    k_flex = next(e.k for e in Rig(mass=MASS).parts if isinstance(e, Flexure))
    t1 = [{"technique": "rig truth (static stiffness)", "k": k_flex, "k_std": 0.0,
           "fn": k_true, "truth_k": k_flex}]
    dec = decays.get("spring")
    if dec and dec["k"] is not None:
        t1.append({"technique": "free transient vibration test", "k": dec["k"], "k_std": None,
                   "fn": dec["f"], "truth_k": k_flex})
    for (key, f), r in sorted(by.items()):
        if key == "spring":
            k = _param(r, "linear.k")
            t1.append({"technique": f"force-state-map fit, {f:g} Hz", "k": k.value,
                       "k_std": k.std, "fn": math.sqrt(k.value / MASS) / (2 * math.pi),
                       "truth_k": k.truth})
    t2 = [{"technique": "bench calibration (orifice)", "c": DAMPER.c, "c_std": 0.0,
           "w0": math.sqrt((k_flex + 0.0) / MASS) / (2 * math.pi), "k_damper": None,
           "k_damper_std": None, "truth_c": DAMPER.c, "truth_k": None}]
    for (key, f), r in sorted(by.items()):
        if key != "damper":
            continue
        k, c = _param(r, "linear.k"), _param(r, "linear.c")
        spring = by.get(("spring", f))
        k_ref, k_ref_std = ((_param(spring, "linear.k").value, _param(spring, "linear.k").std)
                            if spring else (k_flex, 0.0))
        # the spring-mass rig has no damper: the damping its planar fit finds at the same
        # drive (the instrument chain's, the friction's trade) is not the damper's either
        c_ref, c_ref_std = ((_param(spring, "linear.c").value, _param(spring, "linear.c").std)
                            if spring else (0.0, 0.0))
        eq = r["dashpot_equivalent"]
        t2.append({"technique": f"FMAP planar fit, {f:g} Hz", "c": c.value, "c_std": c.std,
                   "c_damper": c.value - c_ref, "c_damper_std": math.hypot(c.std, c_ref_std),
                   "w0": math.sqrt(k.value / MASS) / (2 * math.pi),
                   "k_damper": k.value - k_ref, "k_damper_std": math.hypot(k.std, k_ref_std),
                   "truth_c": eq["c"], "truth_k": eq["k"],
                   "k_reference": "spring-mass fit at the same frequency" if spring
                   else "rig flexure k"})
    fc_total = FRICTION.fc + LVT.fc
    t3 = [{"technique": "rig setting (device + LVT)", "fc": fc_total, "fc_std": 0.0,
           "device": FRICTION.fc, "lvt": LVT.fc}]
    dec = decays.get("friction")
    if dec and dec["fc"] is not None:
        t3.append({"technique": f"transient decay ({dec['f']:.2f} Hz)", "fc": dec["fc"],
                   "fc_std": None, "device": None, "lvt": None})
    for (key, f), r in sorted(by.items()):
        if key != "friction":
            continue
        dev, lvt = _param(r, "coulomb#1.fc"), _param(r, "coulomb#2.fc")
        t3.append({"technique": f"FMAP fit, {f:g} Hz", "fc": dev.value + lvt.value,
                   "fc_std": math.hypot(dev.std, lvt.std), "device": dev.value,
                   "device_std": dev.std, "lvt": lvt.value, "lvt_std": lvt.std})
    return {"table1": t1, "table2": t2, "table3": t3}


def _acceptance(results: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """Every targeted parameter of every run at or below resonance, against its target."""
    out = []
    for r in results:
        if r["ratio"] > 1.0:
            continue
        for row in r["rows"]:
            if row.key in TARGETS and row.rel_error is not None:
                out.append({"experiment": r["experiment"], "drive_hz": r["drive_hz"],
                            "parameter": row.label, "key": row.key, "truth": row.truth,
                            "value": row.value, "std": row.std, "rel_error": row.rel_error,
                            "target": TARGETS[row.key],
                            "met": abs(row.rel_error) <= TARGETS[row.key]})
    return out


def run(out: Path, quick: bool = False, progress: Progress = None) -> dict[str, Any]:
    """Rerun the paper's experiments on the virtual rig; write figures, summary, report."""
    say = progress or (lambda _m: None)
    t_start = time.perf_counter()
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    s = Settings.of(quick)
    inst = paper_instruments(seed=INSTRUMENT_SEED)
    say("calibrating the instrument chain on a 1 kg proof mass")
    cal, cal_info = _calibrate(inst, s, seed=1)

    results: list[dict[str, Any]] = []
    paths: dict[float, PlanarPath] = {}
    seed = 100
    for exp in experiments(quick):
        for i, d in enumerate(exp.drives):
            say(f"{exp.title}: {d.frequency:g} Hz")
            seed += 1
            results.append(_run_one(exp, d, inst, cal, s, seed, out, s.figures or i == 0,
                                   quick, paths))

    say("free transient decay tests")
    decays = {
        "spring": free_decay(Rig(mass=MASS).attach(LVT), inst, cal, s.fs,
                             min(s.duration, 4.0), 3e-3, seed=11),
        "friction": free_decay(Rig(mass=MASS).attach(FRICTION, LVT), inst, cal, s.fs,
                               min(s.duration, 4.0), 12e-3, seed=12),
        # the same decay with the transducer's friction taken off: what it does to the period
        "spring_without_lvt": free_decay(Rig(mass=MASS), inst, cal, s.fs,
                                         min(s.duration, 4.0), 3e-3, seed=13),
    }
    tables = _tables(results, decays)

    say("error analysis: net-force error against frequency ratio")
    setups = [(inst, cal)]
    for j in range(1, s.error_sets):
        other = paper_instruments(seed=INSTRUMENT_SEED + j)
        setups.append((other, _calibrate(other, s, seed=1 + j)[0]))
    errors = error_analysis(s.ratios, setups, s.fs, s.error_duration, MASS, seed0=5000,
                            progress=say)
    save_png(error_figure(errors), out / "error_analysis.png")

    damper_points = []
    for r in results:
        if r["experiment"] == "damper":
            kd = next(t for t in tables["table2"] if t["technique"].endswith(f" {r['drive_hz']:g} Hz"))
            damper_points.append({"f": r["drive_hz"], "k": kd["k_damper"],
                                  "k_std": kd["k_damper_std"], "c": kd["c_damper"],
                                  "c_std": kd["c_damper_std"],
                                  "path": paths.get(r["drive_hz"])})
    maxwell = fit_maxwell(damper_points) if damper_points else None
    save_png(damper_figure(DAMPER, damper_points, maxwell), out / "damper_vs_frequency.png")

    say("Earth versus space linearization of the identified joints")
    # each joint from its lowest-frequency test (below resonance): the widest tested range
    lowest: dict[str, dict[str, Any]] = {}
    for r in results:
        if r["experiment"] not in lowest or r["drive_hz"] < lowest[r["experiment"]]["drive_hz"]:
            lowest[r["experiment"]] = r
    titles = {e.key: e.title for e in experiments(quick)}
    earth_space = earth_vs_space_study(
        {k: {"file": r["joint_file"], "drive_hz": r["drive_hz"], "title": titles[k]}
         for k, r in lowest.items()}, out, mass=MASS, offload=0.0, say=say)
    load = earth_space["setting"]
    hysteresis = hysteresis_study(out, MASS, quick=quick, say=say)
    joint_files = [{"file": r["joint_file"], "experiment": r["experiment"],
                    "drive_hz": r["drive_hz"],
                    **carrying(out / r["joint_file"], load["preload"], load["offload"])}
                   for r in results]

    acceptance = _acceptance(results)
    summary: dict[str, Any] = {
        "study": "paper", "quick": quick,
        "settings": {"fs": s.fs, "duration": s.duration, "mass": MASS,
                     "natural_frequency": PAPER_FN, "instrument_seed": INSTRUMENT_SEED,
                     "noise_rel": 0.005, "max_delay": 0.5e-3, "grid": [20, 20]},
        "truth": {"lvt": {"fc": LVT.fc, "v_slip": LVT.v_slip},
                  "damper": {"k_air": DAMPER.k_air, "c": DAMPER.c},
                  "friction": {"fc": FRICTION.fc, "v_slip": FRICTION.v_slip},
                  "cubic": {"k3": CUBIC.k3},
                  "bumpers": {"gap": BUMPERS.gap, "k": BUMPERS.k, "c": BUMPERS.c}},
        "calibration": cal_info,
        "experiments": [{**{k: v for k, v in r.items() if k not in ("rows", "map_fit")},
                         "identified": _row_dict(r["rows"]),
                         "map_fit": None if r["map_fit"] is None else _row_dict(r["map_fit"])}
                        for r in results],
        "decay": decays, "tables": tables, "error_analysis": errors,
        "joint_files": joint_files, "earth_vs_space": earth_space,
        "dashpot_maxwell": (None if maxwell is None
                            else {k: v for k, v in maxwell.items() if k != "term"}),
        "hysteresis": hysteresis,
        "acceptance": acceptance,
        "acceptance_met": all(a["met"] for a in acceptance),
        "figures": sorted(p.name for p in out.glob("*.png")),
    }
    summary["elapsed_s"] = time.perf_counter() - t_start
    summary = json.loads(json.dumps(summary, default=_jsonable))
    write_json(out / "summary.json", summary)
    write_report(out / "report.md", summary)
    return summary


def _jsonable(obj: Any) -> Any:
    if isinstance(obj, Row):
        return obj.to_dict()
    if isinstance(obj, (np.floating, np.integer)):
        return obj.item()
    raise TypeError(f"not JSON serialisable: {type(obj).__name__}")
