"""The boom of cases/boom as an FMU: exported, validated, co-simulated with a tip controller.

The spacecraft boom of ``cases/boom`` (joints identified on the virtual rig: a cubic spring,
Coulomb friction, friction with bumpers, linear tube segments between; a free spacecraft) is

1. exported as FMI 2.0 Co-Simulation, FMI 3.0 Co-Simulation and FMI 2.0 Model Exchange
   (and, with its joints as lookup tables, once more as FMI 2.0 Co-Simulation), each
   validated with fmpy (schema, names, units, model structure) and checked to export only
   FMI functions;
2. run open loop under the same tip disturbance (a half-sine impulse) through fmpy and
   compared with the in-process ``structure.simulate.integrate`` at the same step (and, when ecospy
   is installed, run in ecospy too);
3. co-simulated with a sampled PD tip-position controller (a Python model exchanging
   ``x[N]``, ``v[N]`` and ``force[N]`` with the FMU at a fixed communication step ``H``),
   against the monolithic closed loop -- the same boom and controller integrated together
   in process (``simulate`` with a ``Feedback`` load at half the FMU's step, the controller
   inside every RK4 stage) -- for a range
   of ``H``: the co-simulation converges to it, at first order in ``H`` (the zero-order hold
   of the exchanged signals).
"""

from __future__ import annotations

import math
import time
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.figure import Figure

from cases.study import Progress, say
from export.build import captured_output
from export.cosim import (
    Connection,
    FmuComponent,
    PythonModel,
    cosimulate,
    observed_order,
)
from export.cosim_plots import plot_difference, plot_overlay, plot_step_convergence
from export.package import export_fmu
from export.validate import validate
from joints.io.files import write_json, write_text
from joints.plots.maps import save_png
from structure.boomfile import load_boom
from structure.simulate.integrate import simulate, suggest_dt
from structure.simulate.loads import Feedback, Impulse, Sampled

#: tip disturbance: half-sine impulse [N s] starting at t0 [s], lasting width [s]
IMPULSE = {"area": 0.05, "t0": 0.01, "width": 0.002}
#: PD tip-position controller: f = KP (r - x_tip) - KD v_tip, setpoint step R at T_STEP
#: (the spacecraft is free: the tip thruster moves the whole craft, a 0.8 Hz closed-loop mode;
#: sampled at the largest H below, KD H / m_tip and the local tip frequency stay well inside
#: the zero-order-hold stability limits)
KP, KD = 5.0e3, 60.0      # [N/m], [N s/m]
R, T_STEP = 2.0e-3, 0.0256  # [m], [s] (on the grid of every communication step used)



def _boom_files(out: Path, quick: bool, progress: Progress) -> tuple[Path, Path]:
    """The boom of cases/boom (its joints identified on the virtual rig), written to ``out``."""
    from cases.boom import boom_toml, identify_joints

    say(progress, "identifying the joints of cases/boom on the virtual rig")
    identify_joints(out, quick)
    write_text(out / "boom.toml", boom_toml("surface"))
    write_text(out / "boom_table.toml", boom_toml("table"))
    return out / "boom.toml", out / "boom_table.toml"


def _exports(out: Path, boom_file: Path, table_file: Path, step: float,
             progress: Progress) -> dict[str, dict[str, Any]]:
    specs = {"fmi2_cs": (boom_file, 2, "cs"), "fmi3_cs": (boom_file, 3, "cs"),
             "fmi2_me": (boom_file, 2, "me"), "fmi2_cs_table": (table_file, 2, "cs")}
    done: dict[str, dict[str, Any]] = {}
    for name, (src, fmi, kind) in specs.items():
        say(progress, f"exporting and validating {name}")
        path = out / f"{name}.fmu"
        t0 = time.perf_counter()
        res = export_fmu(load_boom(src), path, fmi=fmi, kind=kind, step=step)
        seconds = time.perf_counter() - t0
        val = validate(path)
        done[name] = {"path": path, "fmu": path.name, "fmi": fmi, "kind": kind,
                      "boom": src.name, "token": res.token, "export_seconds": seconds,
                      "inputs": res.n_inputs, "base_input": res.base_input,
                      "outputs": res.n_outputs,
                      "parameters": res.n_parameters, "event_indicators": res.n_event_indicators,
                      "problems": list(val.problems), "exported_functions": len(val.exported),
                      "non_fmi_symbols": list(val.non_fmi)}
    return done


def _rel(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.max(np.abs(a - b)) / np.max(np.abs(b)))


def _open_loop(fmus: dict[str, dict[str, Any]], boom_file: Path, table_file: Path, step: float,
               t_end: float, progress: Progress) -> dict[str, Any]:
    """FMUs under the tip impulse against structure.simulate.integrate at the same step."""
    boom, boom_tab = load_boom(boom_file), load_boom(table_file)
    n = boom.n_nodes
    # the impulse sampled on the step grid: the load both sides integrate (simulate ramps
    # linearly between samples inside each RK4 step, and so does an FMI 2.0 FMU given the
    # slopes; FMI 3.0 Co-Simulation holds each sample over its step)
    t_grid = step * np.arange(int(round(t_end / step)) + 1, dtype=float)
    load = Sampled(t_grid, Impulse(node=n, **IMPULSE).forces(t_grid), (n,))
    oi = 10 * step
    ref = {b: simulate(bm, load, t_end, dt=step, output_interval=oi)
           for b, bm in (("boom.toml", boom), ("boom_table.toml", boom_tab))}
    xs = [f"x[{i}]" for i in range(n + 1)]
    runs: dict[str, Any] = {}
    for name in ("fmi2_cs", "fmi3_cs", "fmi2_cs_table"):
        say(progress, f"open loop: {name} through fmpy")
        info = fmus[name]
        res = cosimulate([FmuComponent(info["path"], "boom")], [], t_end, step, load=load,
                         load_target="boom", ramp=True, record=[f"boom.{c}" for c in xs])
        r = ref[info["boom"]]
        got = res.values[::10]
        want = np.column_stack([r.base()[0], r.x])
        runs[name] = {"t": res.t[::10], "x": got, "rel_diff": _rel(got, want),
                      "comm_step": step, "input": "ramped" if info["fmi"] == 2 else "held"}
    # Model Exchange by CVode from the state the impulse leaves (no input: fmpy applies ME
    # inputs only at its own sample times)
    say(progress, "open loop: fmi2_me with CVode")
    from fmpy import simulate_fmu

    t_kick = IMPULSE["t0"] + IMPULSE["width"]
    k0 = int(math.ceil(t_kick / oi - 1e-9))
    r = ref["boom.toml"]
    start = {"x[0]": float(r.base()[0][k0]), "v[0]": float(r.base()[1][k0])}
    start.update({f"x[{i + 1}]": float(r.x[k0, i]) for i in range(n)})
    start.update({f"v[{i + 1}]": float(r.v[k0, i]) for i in range(n)})
    t0 = float(r.t[k0])
    o = simulate_fmu(str(fmus["fmi2_me"]["path"]), start_time=t0, stop_time=t_end,
                     output_interval=oi, output=xs, start_values=start,
                     relative_tolerance=1e-10)
    k = np.round((o["time"] - t0) / oi)
    ok = np.isclose(o["time"], t0 + k * oi, rtol=0, atol=1e-12)
    _, first = np.unique(k[ok], return_index=True)
    o = o[ok][first]
    got = np.column_stack([o[c] for c in xs])
    want = np.column_stack([r.base()[0], r.x])[k0:k0 + got.shape[0]]
    runs["fmi2_me"] = {"t": o["time"], "x": got, "rel_diff": _rel(got, want),
                       "comm_step": None, "input": "none (from the post-impulse state)"}
    return {"reference": ref, "runs": runs, "load": load, "output_interval": oi}


def _ecospy_check(fmus: dict[str, dict[str, Any]], step: float, n_steps: int) -> dict[str, Any]:
    """The FMI 2.0 and 3.0 FMUs in ecospy against fmpy, force held on the same grid."""
    try:
        import ecospy
    except (ImportError, OSError) as exc:
        return {"available": False, "why": str(exc).splitlines()[0]}
    ecospy.EcosLib.set_log_level("warn")
    out: dict[str, Any] = {"available": True}
    t = np.arange(n_steps + 1, dtype=float) * step
    for name in ("fmi2_cs", "fmi3_cs"):
        path = fmus[name]["path"]
        n = fmus[name]["inputs"]
        load = Impulse(node=n, **IMPULSE)
        f = load.forces(t)[:, 0]
        cols = [f"x[{n}]", f"v[{n}]", f"link_force[{n}]"]
        ref = cosimulate([FmuComponent(path, "boom")], [], t[-1], step,
                         load=Sampled(t, f[:, None], (n,)), load_target="boom", ramp=False,
                         record=[f"boom.{c}" for c in cols])
        rows = []
        # ecospy's loader prints notes on the process's stdout: keep --json output clean
        with captured_output(), ecospy.EcosSimulationStructure() as ss:
            ss.add_model("boom", str(path))
            with ecospy.EcosSimulation(structure=ss, step_size=step) as sim:
                sim.init()
                for k in range(n_steps + 1):
                    sim.set_real(f"boom::force[{n}]", float(f[k]))
                    rows.append([sim.get_real(f"boom::{c}") for c in cols])
                    if k < n_steps:
                        sim.step(1)
                sim.terminate()
        out[name] = {"max_abs_diff": float(np.max(np.abs(np.array(rows) - ref.values))),
                     "steps": n_steps}
    return out


def _setpoint(t: float) -> float:
    return R if t >= T_STEP else 0.0


def _controller() -> PythonModel:
    return PythonModel("ctrl", inputs=("x_tip", "v_tip"), outputs=("force",),
                       output=lambda t, s, u: {"force": KP * (_setpoint(t) - u["x_tip"])
                                               - KD * u["v_tip"]})


def _monolithic(boom_file: Path, h: float, t_end: float, every: int) -> tuple[np.ndarray,
                                                                             np.ndarray]:
    """The closed loop in process: ``simulate`` at ``h`` with the controller in every stage."""
    boom = load_boom(boom_file).in_orbit()
    n = boom.n_nodes

    def control(t: float, x: np.ndarray, v: np.ndarray) -> list[float]:
        return [KP * (_setpoint(t) - x[-1]) - KD * v[-1]]

    r = simulate(boom, Feedback((n,), control), t_end, dt=h, output_interval=every * h,
                 energy=False)
    if not r.success:
        raise RuntimeError(f"closed loop in process: {r.message}")
    x = r.x if r.base_x is None else np.column_stack([r.base_x, r.x])
    return r.t, x


def _closed_loop(fmus: dict[str, dict[str, Any]], boom_file: Path, step: float, t_end: float,
                 factors: list[int], progress: Progress) -> dict[str, Any]:
    n = fmus["fmi2_cs"]["inputs"]
    grid = max(factors) * step  # errors are compared where every run has a point
    # the setpoint step falls on a communication point of every run
    say(progress, "closed loop: monolithic reference (in process)")
    t_ref, x_ref = _monolithic(boom_file, step / 2, t_end, every=2 * max(factors))
    xs = [f"x[{i}]" for i in range(n + 1)]
    runs: dict[str, Any] = {}
    for fmi in (2, 3):
        for m in factors if fmi == 2 else factors[:1]:
            H = m * step
            say(progress, f"closed loop: FMI {fmi}.0 co-simulation at H = {H:.3g} s")
            res = cosimulate([_controller(), FmuComponent(fmus[f"fmi{fmi}_cs"]["path"], "boom")],
                             [Connection(f"boom.x[{n}]", "ctrl.x_tip"),
                              Connection(f"boom.v[{n}]", "ctrl.v_tip"),
                              Connection("ctrl.force", f"boom.force[{n}]")],
                             t_end, H, record=[f"boom.{c}" for c in xs] + ["ctrl.force"])
            if not res.success:
                raise RuntimeError(res.message)
            keep = slice(None, None, max(factors) // m)
            x = res.values[keep, :-1]
            rows = min(x.shape[0], x_ref.shape[0])
            runs[f"fmi{fmi}_H{m}"] = {
                "fmi": fmi, "H": H, "factor": m, "t": res.t, "x_tip": res.values[:, n],
                "force": res.values[:, -1], "rel_error": _rel(x[:rows], x_ref[:rows])}
    steps = [runs[f"fmi2_H{m}"]["H"] for m in factors]
    errors = [runs[f"fmi2_H{m}"]["rel_error"] for m in factors]
    same = float(np.max(np.abs(runs[f"fmi3_H{factors[0]}"]["x_tip"]
                               - runs[f"fmi2_H{factors[0]}"]["x_tip"])))
    return {"t_ref": t_ref, "x_ref": x_ref, "runs": runs, "steps": steps, "errors": errors,
            "order": observed_order(steps, errors), "fmi3_vs_fmi2_max_abs": same, "grid": grid}


# -- figures ----------------------------------------------------------------------------------
def _figures(out: Path, ol: dict[str, Any], cl: dict[str, Any], step: float, n: int,
             dpi: int) -> list[str]:
    names = []
    ref = ol["reference"]["boom.toml"]
    fig = Figure(figsize=(8.0, 6.0), layout="constrained")
    ax1, ax2 = fig.subplots(2, 1, sharex=True)
    tip = ref.x[:, n - 1] - ref.base_x
    runs = {k: (v["t"], v["x"][:, n] - v["x"][:, 0]) for k, v in ol["runs"].items()
            if k != "fmi2_cs_table"}
    plot_overlay((ref.t, tip), runs, ax1, ylabel="tip relative to the spacecraft [mm]",
                 reference_label="structure.simulate.integrate")
    ax1.set_title("Open loop: tip impulse, FMUs through fmpy against the in-process simulation")
    diffs = {}
    for k, v in ol["runs"].items():
        r = ol["reference"]["boom_table.toml" if k.endswith("table") else "boom.toml"]
        want = np.column_stack([r.base_x, r.x])
        i0 = int(np.searchsorted(r.t, v["t"][0] - 1e-12))
        diffs[k] = (v["t"], np.max(np.abs(v["x"] - want[i0:i0 + v["x"].shape[0]]), axis=1))
    plot_difference(diffs, ax2, ylabel="max over nodes |x_FMU - x_simulate| [m]")
    ax2.legend(fontsize=8, loc="center right", framealpha=0.95)
    save_png(fig, out / "open_loop.png", dpi)
    names.append("open_loop.png")

    fig = Figure(figsize=(8.0, 6.0), layout="constrained")
    ax1, ax2 = fig.subplots(2, 1, sharex=True)
    show = {f"H = {v['H'] * 1e3:.3g} ms": (v["t"], v["x_tip"]) for k, v in cl["runs"].items()
            if v["fmi"] == 2 and v["factor"] in (cl["runs_shown"])}
    plot_overlay((cl["t_ref"], cl["x_ref"][:, n]), show, ax1, ylabel="tip position x[N] [mm]",
                 reference_label="monolithic (in process)")
    ax1.axhline(R * 1e3, color="gray", lw=0.6, ls=":")
    ax1.set_title("Closed loop: FMU + sampled PD tip controller, setpoint step "
                  f"{R * 1e3:g} mm at {T_STEP:g} s")
    for v in cl["runs"].values():
        if v["fmi"] == 2 and v["factor"] in cl["runs_shown"]:
            ax2.step(v["t"], v["force"], where="post", lw=0.9,
                     label=f"H = {v['H'] * 1e3:.3g} ms")
    ax2.set_xlabel("time [s]")
    ax2.set_ylabel("controller force on the tip [N]")
    ax2.grid(alpha=0.3)
    ax2.legend(fontsize=8)
    save_png(fig, out / "closed_loop.png", dpi)
    names.append("closed_loop.png")

    fig = Figure(figsize=(6.5, 4.5), layout="constrained")
    ax = fig.add_subplot()
    plot_step_convergence(cl["steps"], cl["errors"], ax, order=cl["order"], internal_step=step)
    ax.set_title("Co-simulation converges to the monolithic closed loop")
    save_png(fig, out / "convergence.png", dpi)
    names.append("convergence.png")
    return names


# -- the study ---------------------------------------------------------------------------------
def run(out: Path, quick: bool = False, progress: Progress = None) -> dict[str, Any]:
    """Export, validate and co-simulate the boom of ``cases/boom``; write figures, summary, report."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    boom_file, table_file = _boom_files(out, quick, progress)
    boom = load_boom(boom_file)
    # the FMU's fixed internal step: the in-process default, rounded down to a tidy value so
    # that the communication steps below are exact multiples of it
    h0 = suggest_dt(boom.in_orbit())
    step = 10.0 ** math.floor(math.log10(h0)) * math.floor(h0 / 10.0 ** math.floor(math.log10(h0)))
    fmus = _exports(out, boom_file, table_file, step, progress)
    t_open = 0.15 if quick else 0.6
    ol = _open_loop(fmus, boom_file, table_file, step, t_open, progress)
    eco = _ecospy_check(fmus, step, 100 if quick else 1000)
    factors = [1, 4, 16, 64] if quick else [1, 2, 4, 8, 16, 32, 64, 128]
    t_closed = 0.128 * (1 if quick else 8)
    t_closed = max(factors) * step * math.ceil(t_closed / (max(factors) * step))
    cl = _closed_loop(fmus, boom_file, step, t_closed, factors, progress)
    cl["runs_shown"] = [factors[0], factors[len(factors) // 2], factors[-1]]
    dpi = 60 if quick else 130  # the quick setting checks the figures, not their looks
    n = boom.n_nodes
    figures = _figures(out, ol, cl, step, n, dpi)

    summary: dict[str, Any] = {
        "study": "cosim", "quick": quick,
        "boom": {"file": "boom.toml", "table_file": "boom_table.toml", "nodes": n,
                 "base": boom.base, "from": "cases/boom (joints identified on the virtual rig)"},
        "internal_step": step,
        "exports": {k: {kk: vv for kk, vv in v.items() if kk != "path"} for k, v in fmus.items()},
        "validation_problems": sum(len(v["problems"]) for v in fmus.values()),
        "open_loop": {
            "t_end": t_open, "disturbance": {"node": n, **IMPULSE},
            "runs": {k: {"rel_diff": v["rel_diff"], "comm_step": v["comm_step"],
                         "input": v["input"]} for k, v in ol["runs"].items()}},
        "ecospy": eco,
        "closed_loop": {
            "t_end": t_closed, "controller": {"kp": KP, "kd": KD, "setpoint": R,
                                              "t_step": T_STEP},
            "monolithic": f"RK4 at {step / 2:g} s with the controller in every stage",
            "steps": cl["steps"], "rel_errors": cl["errors"], "observed_order": cl["order"],
            "fmi3_vs_fmi2_max_abs": cl["fmi3_vs_fmi2_max_abs"]},
        "figures": figures,
    }
    write_json(out / "summary.json", summary)
    write_text(out / "report.md", _report(summary))
    return summary


def _report(s: dict[str, Any]) -> str:
    ex = s["exports"]
    lines = [
        "# Co-simulation of the exported boom",
        "",
        f"The boom of `cases/boom` ({s['boom']['nodes']} nodes on a {s['boom']['base']} "
        "spacecraft; its joints identified by force-state mapping on the virtual rig) exported "
        "as FMUs by `forcestate export`, validated with fmpy, and run through fmpy against the "
        "in-process simulation." + (" *Quick setting: short runs, few steps.*" if s["quick"]
                                    else ""),
        "",
        f"Fixed internal step of the Co-Simulation FMUs: {s['internal_step']:g} s.",
        "",
        "## Exports",
        "",
        "| FMU | FMI | kind | boom | inputs (node forces + base) | outputs | parameters | "
        "event indicators | "
        "fmpy problems | exported functions (all FMI) | export [s] |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for v in ex.values():
        lines.append(f"| {v['fmu']} | {v['fmi']}.0 | {v['kind'].upper()} | {v['boom']} | "
                     f"{v['inputs']}{' + force[0]' if v.get('base_input') else ''} | "
                     f"{v['outputs']} | {v['parameters']} | "
                     f"{v['event_indicators']} | {len(v['problems'])} | "
                     f"{v['exported_functions']} ({'yes' if not v['non_fmi_symbols'] else 'no'})"
                     f" | {v['export_seconds']:.2f} |")
    ol = s["open_loop"]
    lines += [
        "",
        "## Open loop: the FMU against `forcestate simulate`",
        "",
        f"Half-sine impulse of {ol['disturbance']['area']:g} N s on node "
        f"{ol['disturbance']['node']} at t = {ol['disturbance']['t0']:g} s, "
        f"{ol['t_end']:g} s simulated, RK4 at the same step in both.",
        "",
        "| FMU | force input | communication step [s] | max relative difference of x |",
        "|---|---|---|---|",
    ]
    for k, v in ol["runs"].items():
        cs = "CVode (ME)" if v["comm_step"] is None else f"{v['comm_step']:g}"
        lines.append(f"| {k} | {v['input']} | {cs} | {v['rel_diff']:.3g} |")
    lines += [
        "",
        "FMI 2.0 receives the force's slope over each communication step as an input "
        "derivative, so it integrates the very load `simulate` integrates; FMI 3.0 "
        "Co-Simulation has no input derivatives and holds each sample for one step, which "
        "differs from the interpolated load at the step's order. Model Exchange runs CVode "
        "from the state the impulse leaves, with its friction and bumper modes switched at "
        "events; it differs from the fixed-step RK4 by RK4's error across those switches.",
        "",
        "![open loop](open_loop.png)",
        "",
    ]
    eco = s["ecospy"]
    if eco.get("available"):
        lines += ["ecospy (an independent co-simulation engine) runs the same FMUs with the "
                  "force held on the same grid: maximum absolute difference from fmpy "
                  + ", ".join(f"{k} {eco[k]['max_abs_diff']:.3g}" for k in ("fmi2_cs", "fmi3_cs"))
                  + f" over {eco['fmi2_cs']['steps']} steps.", ""]
    else:
        lines += [f"ecospy not available here ({eco.get('why', '')}).", ""]
    cl = s["closed_loop"]
    c = cl["controller"]
    lines += [
        "## Closed loop: the FMU with a tip-position controller",
        "",
        f"PD controller f = kp (r - x_tip) - kd v_tip with kp = {c['kp']:g} N/m, "
        f"kd = {c['kd']:g} N s/m, setpoint step r = {c['setpoint'] * 1e3:g} mm at "
        f"{c['t_step']:g} s, sampled at the communication points (a Python model exchanging "
        "x[N], v[N] and force[N] with the FMU, force held over each step). Monolithic "
        f"reference: {cl['monolithic']} (the same C core, in process).",
        "",
        "| communication step H [s] | H / internal step | max relative error of x |",
        "|---|---|---|",
    ]
    for H, e in zip(cl["steps"], cl["rel_errors"], strict=True):
        lines.append(f"| {H:.4g} | {round(H / s['internal_step'])} | {e:.3g} |")
    lines += [
        "",
        f"Observed order of convergence: {cl['observed_order']:.2f} (the zero-order hold of "
        "the exchanged signals is first order). FMI 3.0 and FMI 2.0 closed loops at the "
        f"smallest step differ by {cl['fmi3_vs_fmi2_max_abs']:.3g} m.",
        "",
        "![closed loop](closed_loop.png)",
        "",
        "![convergence](convergence.png)",
        "",
    ]
    return "\n".join(lines)
