"""``report.md`` of the paper study: the tables beside the paper's, and the figures."""

from __future__ import annotations

import math
import os
from typing import Any

from cases.paper.compare import fmt, fmt_pct
from joints.io.files import write_text

PAPER_TABLE1 = [("Static stiffness", 7931, 10.90), ("Free transient vibration test", 8416, 11.23),
                ("Force-state-map fit", 8291, 11.14)]
PAPER_TABLE2 = [("Bench calibration", 5.95, 11.08, None), ("FMAP planar fit, 5 Hz", 6.71, 11.48, 624),
                ("20 Hz", 5.18, 11.71, 988), ("50 Hz", 7.43, 12.34, 2032)]
PAPER_TABLE3 = [("Calculated friction (mu = 0.42)", 9.30), ("Transient decay (11 Hz)", 3.96),
                ("FMAP planar fit, 5 Hz", 7.02), ("20 Hz", 5.05), ("50 Hz", 4.62)]


def _pm(v: float | None, s: float | None, digits: int = 4) -> str:
    if v is None:
        return "–"
    if s is None or s == 0:
        return fmt(v, digits)
    return f"{fmt(v, digits)} ± {fmt(s, 2)}"


def _img(name: str, alt: str) -> str:
    return f"![{alt}]({name})"


def _experiment_section(exps: list[dict[str, Any]], key: str, title: str, text: str) -> list[str]:
    lines = [f"### {title}", "", text, ""]
    runs = [e for e in exps if e["experiment"] == key]
    if not runs:
        return lines
    lines += ["| drive | parameter | truth | identified ± std | error | error / std |",
              "|---|---|---|---|---|---|"]
    for e in runs:
        for p in e["identified"].values():
            err = None if p["truth"] == 0 else p["rel_error"]
            sig = abs(p["value"] - p["truth"]) / p["std"] if p["std"] else None
            lines.append(f"| {e['drive_hz']:g} Hz | {p['label']} [{p['unit']}] | "
                         f"{fmt(p['truth'], 5)} | {_pm(p['value'], p['std'], 5)} | "
                         f"{fmt_pct(err) if err is not None else fmt(p['value'] - p['truth'], 3)} "
                         f"| {fmt(sig, 2)} |")
    lines.append("")
    for e in runs:
        figs = e.get("figures") or {}
        if figs:
            lines += [f"{_img(figs['surface'], title + ' surface')} "
                      f"{_img(figs['projection'], title + ' projection')}", "",
                      f"*{title} at {e['drive_hz']:g} Hz (peak x {1e3 * e['x_peak']:.2f} mm, "
                      f"peak v {1e3 * e['v_peak']:.0f} mm/s, fit rms {e['fit']['rms']:.3g} N).*",
                      ""]
    return lines


def _mm(x: float | None, digits: int = 4) -> str:
    return "–" if x is None else fmt(1e3 * x, digits)


def _identified(s: dict[str, Any], key: str, hz: float, name: str) -> float | None:
    """An identified value of the run ``key`` at ``hz`` from the summary (None if absent)."""
    for e in s["experiments"]:
        if e["experiment"] == key and e["drive_hz"] == hz and name in e["identified"]:
            return e["identified"][name]["value"]
    return None


def _diff(d: float | None, a: float | None, b: float | None, digits: int = 4) -> str:
    """Earth minus space; a difference at rounding level of the values shows as 0."""
    if d is None:
        return "–"
    scale = max(abs(a or 0.0), abs(b or 0.0))
    return "0" if abs(d) <= 1e-9 * scale else fmt(d, digits)


def _state_rows(name: str, j: dict[str, Any]) -> list[str]:
    rows = []
    for which, label in (("earth", "Earth (1 g)"), ("space", "space (orbit)")):
        st, t, q = j[which]["state"], j[which]["tangent"], j[which]["secant"]
        lo, hi = st["band"]
        band = "–" if hi <= lo else f"{_mm(lo)} .. {_mm(hi)}" + (" (stick)" if st["set_valued"]
                                                                  else "")
        out = "" if q["in_range"] else " (orbit leaves the tested range)"
        rows.append(f"| {name} | {label} | {_mm(st['x0'])} | {band} | "
                    f"{_pm(t['k'], t['k_std'], 5)} | {_pm(t['c'], t['c_std'])} | "
                    f"{_pm(q['k'], q['k_std'], 5)}{out} | {_pm(q['c'], q['c_std'])} | "
                    f"{fmt(q['energy_per_cycle'], 3)} | {fmt(q['loss_factor'], 3)} |")
        name = ""
    d, e, s = j["difference"], j["earth"], j["space"]
    cells = [_diff(d["tangent"][k], e["tangent"][k], s["tangent"][k], 5 if k == "k" else 4)
             for k in ("k", "c")]
    cells += [_diff(d["secant"][k], e["secant"][k], s["secant"][k], 5 if k == "k" else 3)
              for k in ("k", "c", "energy_per_cycle", "loss_factor")]
    rows.append(f"| | Earth − space | {_mm(d['x0'])} | | " + " | ".join(cells) + " |")
    return rows


def _earth_space_text(s: dict[str, Any], key: str, j: dict[str, Any]) -> str:
    """What the numbers of one joint say, from the study's own values."""
    hz = j["drive_hz"]
    e, sp = j["earth"], j["space"]
    k_lin = _identified(s, key, hz, "linear.k")
    amp = f"{_mm(e['secant']['amplitude'], 2)} mm"
    if key == "cubic":
        k3 = _identified(s, key, hz, "cubic.k3")
        if k3 is None:
            return ""
        x0 = e["state"]["x0"]
        ratio = e["tangent"]["k"] / sp["tangent"]["k"]
        return (f"The wire hardens: at the Earth state x0 = {_mm(x0)} mm the tangent stiffness "
                f"exceeds the orbit value by 3 k3 x0² = {fmt(3 * k3 * x0**2, 5)} N/m (identified "
                f"k3 = {fmt(k3, 5)} N/m³), {fmt(ratio, 3)} times the orbit stiffness, and the "
                "secant adds (3/4) k3 A² to both. For small motion the test mass on this "
                f"joint rings {fmt(math.sqrt(ratio), 3)} times faster on the ground than in "
                "orbit: a model tuned to the ground test would be wrong in orbit by that much. "
                "The damping is the transducer's friction: its microslip slope at rest "
                f"(tangent c), much less over a {amp} orbit (c_eq), the same in both states.")
    if key == "friction":
        lo, hi = e["state"]["band"]
        return (f"A spring plus friction is the same law at every x: the weight moves the rest "
                f"state to x0 = {_mm(e['state']['x0'])} mm (P / k) but changes no slope, so "
                "Earth and orbit give the same tangent and secant (differences zero to "
                "rounding). What gravity changes is where the joint can rest: with "
                f"{fmt(e['state']['friction'], 3)} N of friction an ideal Coulomb joint holds "
                f"still anywhere in {_mm(lo)} .. {_mm(hi)} mm (a band {_mm(hi - lo, 3)} mm "
                "wide, 2 F / k), so the Earth state is a set, not a point; this joint's "
                "microslip creeps to the band's centre. Its large tangent damping is the "
                f"microslip slope fc / v_slip; a {amp} orbit at {hz:g} Hz stays inside the "
                "microslip band, so there the friction acts as a viscous damper; c_eq falls "
                "with amplitude once the mass slides (lower right).")
    if key == "bumpers":
        gap = _identified(s, key, hz, "deadband.gap")
        kc = _identified(s, key, hz, "deadband.k")
        if gap is None or kc is None or k_lin is None:
            return ""
        x0 = e["state"]["x0"]
        where = ("beyond the clearance: it rests on a bumper, so its tangent stiffness is "
                 f"flexure plus contact, {fmt(k_lin, 5)} + {fmt(kc, 5)} N/m"
                 if x0 > gap else "inside the clearance")
        return (f"The weight pushes the mass to x0 = {_mm(x0)} mm, {where} (identified gap "
                f"{_mm(gap, 3)} mm), where in orbit it floats on the flexure alone: the Earth "
                f"tangent stiffness is {fmt(e['tangent']['k'] / sp['tangent']['k'], 3)} times "
                "the orbit value, and the contact damping adds to c. With growing amplitude "
                "the orbit about the space state reaches the bumpers, the one about the Earth "
                "state leaves its bumper, and the two secant curves approach each other.")
    return ""


def _cannot_carry(s: dict[str, Any]) -> str:
    bad = [f"`{j['file']}`" for j in s.get("joint_files", []) if not j["carries"]]
    if not bad:
        return ""
    n = len(s["joint_files"])
    return (f" {len(bad)} of the {n} joint files cannot carry this weight within their tested "
            f"range ({', '.join(bad)}; section Joint files): a lighter carried mass or an "
            "off-loading fraction would be needed to linearize those about 1 g.")


def _earth_space_section(s: dict[str, Any]) -> list[str]:
    es = s["earth_vs_space"]
    st = es["setting"]
    off = (f", of which an off-loading suspension carries {100 * st['offload']:g} %"
           if st["offload"] else ", no off-loading suspension")
    L = ["## Earth versus space: the identified joints linearized (paper Eq. 4, Fig. 13)", "",
         "The joints the study identified, read back from their joint files, linearized "
         "about their 1 g state and their orbit state (`joints.linearize.reference.earth_vs_space`). "
         f"Preload: the weight of the {st['mass']:g} kg test mass, P = M g = "
         f"{st['preload']:.6g} N{off} -- the rig stood with its flexure axis vertical, so the "
         "joint carries the mass it holds. Each joint is the one identified at the lowest "
         "drive frequency (below resonance): that test moved the mass furthest, and the Earth "
         "state, its friction band and the secant orbits must lie inside the range a joint was "
         "tested over (a surface is not valid beyond it)." + _cannot_carry(s), "",
         "Tangent: k = df/dx and c = df/dv at (x0, 0). Secant: the first harmonic of the "
         f"force for x = x0 + A cos(w t), A = {1e3 * st['amplitude']:g} mm, at the frequency "
         "the joint was identified at, with the energy it dissipates per cycle and the loss "
         "factor. ± one standard uncertainty from the fitted terms. Rest band: where the "
         "joint could rest if its friction were ideal Coulomb (with microslip it creeps to "
         "x0).", "",
         "| joint | state | x0 [mm] | rest band [mm] | tangent k [N/m] | tangent c [N s/m] | "
         "secant k_eq [N/m] | secant c_eq [N s/m] | energy per cycle [J] | loss factor |",
         "|---|---|---|---|---|---|---|---|---|---|"]
    names = {"cubic": "cubic spring", "friction": "Coulomb friction",
             "bumpers": "friction + bumpers"}
    for key, j in es["joints"].items():
        L += _state_rows(f"{names.get(key, key)} ({j['drive_hz']:g} Hz)", j)
    L.append("")
    for key, j in es["joints"].items():
        L += [f"**{names.get(key, key).capitalize()}.** {_earth_space_text(s, key, j)}", "",
              _img(j["figure"], f"Earth versus space, {names.get(key, key)}"), ""]
    L += ["The same numbers from the command line, in the study's output folder (the CLI "
          "reads the same joint files with the same functions):", "", "```"]
    L += [j["command"] for j in es["joints"].values()]
    L += ["```", "", "Add `--json` for the machine-readable form, `--sweep A1:A2:N` for the "
          "k_eq(A), c_eq(A) curves, `--plot DIR` for the figure.", ""]
    if s.get("hysteresis"):
        L += _hysteresis_section(s["hysteresis"])
    return L


def _tiny(v: float, scale: float) -> str:
    """``v`` to 4 digits, or 0 where it is rounding (below 1e-12 of ``scale``)."""
    return "0" if abs(v) <= 1e-12 * abs(scale) else f"{v:.4g}"


def _hysteresis_section(h: dict[str, Any]) -> list[str]:
    """A joint with memory about its 1 g and orbit states (loops and describing function)."""
    sp, ea = h["states"]["space"], h["states"]["earth"]
    L = ["### A joint with memory in 1 g and in orbit", "",
         "None of the paper's joints has memory, so its map is one surface. A joint that "
         "sticks and slips (here the rig's flexure and cubic wire spring with a Jenkins "
         "slider: a spring as stiff as the flexure in series with a 6 N slider) has no single "
         "surface: its force over a cycle is a loop, and the loop depends on the amplitude. "
         f"The 1 g state takes the load ({ea['load']:.4g} N) ramped on slowly from rest, "
         f"along the virgin loading curve: x0 = {1e3 * ea['x0']:.4g} mm, with the slider "
         "slipped to its limit. Each loop is the periodic cycle x = x0 + A cos(w t) at "
         f"{h['frequency']:g} Hz reached after that (`joints.linearize.hysteresis`).", "",
         "| A [mm] | orbit k_eq [N/m] | 1 g k_eq [N/m] | orbit c_eq [N s/m] | 1 g c_eq [N s/m] "
         "| energy per cycle [J] (orbit / 1 g) |", "|---|---|---|---|---|---|"]
    for a, b in zip(sp["loops"], ea["loops"], strict=True):
        L.append(f"| {1e3 * a['amplitude']:.3g} | {a['k_eq']:.5g} | {b['k_eq']:.5g} | "
                 f"{_tiny(a['c_eq'], a['k_eq'])} | {_tiny(b['c_eq'], b['k_eq'])} | "
                 f"{_tiny(a['energy'], 1.0)} / {_tiny(b['energy'], 1.0)} |")
    L += ["", "The slider's loop does not care where it sits: the dissipation (c_eq, energy "
          "per cycle) is the same in both states within the cycle integration. The stiffness "
          "does not: the cubic spring is stiffer about the 1 g deflection, so a ground test "
          "reads a higher k_eq at every amplitude, and the slip, which softens the joint "
          "above A = fs / k, comes on at the same amplitude in both.", "",
          _img(h["figure"], "hysteresis loops and describing function, 1 g and orbit"), ""]
    return L


def _joint_files_section(s: dict[str, Any]) -> list[str]:
    P = s["earth_vs_space"]["setting"]["load"]
    L = ["## Joint files", "",
         "Every identified joint is written as a joint file (`forcestate/joint`: the fitted "
         "surface and the lookup table of cell means, with the tested range) for "
         "`forcestate linearize`, `simulate` and the boom files. The last columns: the force "
         "the joint gives at rest over its tested range, and whether it can carry the "
         f"{P:.4g} N weight within it.", "",
         "| joint file | drive | tested x [mm] | tested v [mm/s] | f(x, 0) over the range [N] | "
         f"carries {P:.4g} N |", "|---|---|---|---|---|---|"]
    for j in s["joint_files"]:
        xr, vr, fr = j["x_range"], j["v_range"], j["load_range"]
        L.append(f"| `{j['file']}` | {j['drive_hz']:g} Hz | "
                 f"{_mm(xr[0], 3)} .. {_mm(xr[1], 3)} | {_mm(vr[0], 3)} .. {_mm(vr[1], 3)} | "
                 f"{fmt(fr[0], 3)} .. {fmt(fr[1], 3)} | {'yes' if j['carries'] else 'no'} |")
    L.append("")
    return L


def write_report(path: str | os.PathLike[str], s: dict[str, Any]) -> None:
    """Write the report of a summary produced by :func:`cases.paper.run`."""
    st = s["settings"]
    tb = s["tables"]
    L: list[str] = [
        "# Force-state mapping: the reference paper's experiments on the virtual rig",
        "",
        ("*Quick setting: short records, one drive per experiment; numbers are less accurate "
         "than a full run (`forcestate case paper`).*" if s["quick"] else ""),
        "",
        "The reference test article is simulated (`joints.rig`): a "
        f"{st['mass']:g} kg mass on steel flexures at {st['natural_frequency']:g} Hz, to which "
        "the paper's elements are attached one configuration at a time. Every record goes "
        "through an instrument chain like the paper's (`joints.measure.instruments.paper_instruments`, "
        f"seed {st['instrument_seed']}): white noise of {100 * st['noise_rel']:.1f} % of each "
        f"channel's RMS, pure delays up to {1e3 * st['max_delay']:.1f} ms that differ between "
        "channels, 4-pole Bessel anti-alias filters, gain errors up to 1 % on force, velocity "
        "and acceleration, and a drifting accelerometer. The linear velocity transducer rubs "
        "with 0.6 N of friction in every test (the paper's Fig. 8). The chain is calibrated on "
        "a 1 kg proof mass, then every test record is corrected (delays, gains, drift), mapped "
        f"on a {st['grid'][0]} x {st['grid'][1]} grid and fitted with the rig's terms "
        "(`joints.identify.pipeline`). Each identified number is set beside the rig's truth.",
        "",
        f"Sampling {st['fs']:g} Hz, {st['duration']:g} s per record, ramped-sine drives at "
        "constant force amplitude as in the paper (except the friction test at 50 Hz, driven "
        "harder so that the mass leaves the 50 mm/s microslip band).",
        "",
        "## Calibration of the instrument chain",
        "",
        "Delays are relative to the displacement channel (the LVDT, the primary standard); "
        "gains are measured / true, relative to the displacement channel.",
        "",
        "| channel | true delay [µs] | estimated [µs] | true gain | estimated gain |",
        "|---|---|---|---|---|",
    ]
    for ch, c in s["calibration"]["channels"].items():
        est = _pm(1e6 * c["delay_estimated"], 1e6 * c["delay_std"], 4)
        L.append(f"| {ch} | {1e6 * c['delay_true']:.2f} | {est} "
                 f"| {c['gain_true']:.5f} | {_pm(c['gain_estimated'], c['gain_std'], 6)} |")
    L += ["", "## Table 1 analogue: flexure-mounted mass", "",
          "| technique | flexure stiffness [N/m] | natural frequency [Hz] | error vs truth |",
          "|---|---|---|---|"]
    for r in tb["table1"]:
        err = (r["k"] - r["truth_k"]) / r["truth_k"]
        L.append(f"| {r['technique']} | {_pm(r['k'], r['k_std'], 6)} | {r['fn']:.3f} | "
                 f"{fmt_pct(err)} |")
    L += ["", "The paper's Table 1: " + "; ".join(f"{n} {k} N/m, {f} Hz"
                                                 for n, k, f in PAPER_TABLE1) + ".", ""]
    bare = s["decay"].get("spring_without_lvt") or {}
    if bare.get("f") is not None:
        L += [f"The free decay runs slow because the transducer rubs: its microslip band acts "
              f"as a stiff damper near every turning point. The same decay without the "
              f"transducer's friction gives {bare['f']:.3f} Hz ({bare['k']:.1f} N/m).", ""]
    L += ["## Table 2 analogue: air damper, light damping", "",
          "The dashpot is a Maxwell element (an air column of 3000 N/m in series with an "
          "orifice of 6 N s/m), so a planar fit at one frequency finds its equivalent "
          "`k_eff = k_air (w tau)^2 / (1 + (w tau)^2)`, `c_eff = c / (1 + (w tau)^2)`. "
          "Damper stiffness = fitted k minus the spring-mass fit at the same frequency, as "
          "the paper did; the damper's own damping (used for the Maxwell law below) is the "
          "fitted c minus the spring-mass fit's c likewise.", "",
          "| technique | damping [N s/m] | truth c_eff | ω0 [Hz] | damper stiffness [N/m] | "
          "truth k_eff |", "|---|---|---|---|---|---|"]
    for r in tb["table2"]:
        L.append(f"| {r['technique']} | {_pm(r['c'], r['c_std'])} | {fmt(r['truth_c'])} | "
                 f"{r['w0']:.2f} | {_pm(r['k_damper'], r['k_damper_std'])} | "
                 f"{fmt(r['truth_k'])} |")
    L += ["", "The paper's Table 2: " + "; ".join(
        f"{n}: {c} N s/m, {w} Hz" + (f", {k} N/m" if k else "") for n, c, w, k in PAPER_TABLE2)
        + ".", ""]
    mx = s.get("dashpot_maxwell")
    if mx:
        L += [f"**The dashpot as one Maxwell law.** The damper's own k_eff and c_eff at every "
              f"drive, fitted together (weighted by the planar fits' standard errors; "
              f"`cases.paper.dashpot`), give one law: air column k = {_pm(mx['k'], mx['k_std'])} "
              f"N/m, orifice c = {_pm(mx['c'], mx['c_std'])} N s/m, relaxation time "
              f"tau = {1e3 * mx['tau']:.4g} ms (rig truth {s['truth']['damper']['k_air']:g} "
              f"N/m, {s['truth']['damper']['c']:g} N s/m)"
              + (f", reduced chi-square {mx['chi2_red']:.3g} over {mx['dof']} degrees of "
                 "freedom" if mx["chi2_red"] is not None else
                 " (one drive: exactly determined, nothing left to check it against)")
              + ". A ramped drive is not one frequency (its envelope spreads it, and each "
              "ramp rings the rig at its natural frequency), so the law is compared with the "
              "plane it gives along each record's own path, in the planar fit's least squares "
              "(`cases.paper.dashpot.PlanarPath`), rather than with its describing function "
              "at the drive frequency. What that one law gives at each drive, against the "
              "damper's own planar values there (difference: Maxwell minus planar, in % and in "
              "the planar fits' standard errors) and against the rig's truth (its describing "
              "function at the drive frequency):", "",
              "| drive [Hz] | planar k_eff [N/m] | Maxwell k_eq [N/m] | difference | truth "
              "k_eff | planar c_eff [N s/m] | Maxwell c_eq [N s/m] | difference | truth c_eff |",
              "|---|---|---|---|---|---|---|---|---|"]
        tr = s["truth"]["damper"]
        tau = tr["c"] / tr["k_air"]
        for d in mx["drives"]:
            wt2 = (2 * math.pi * d["f"] * tau) ** 2
            L.append(f"| {d['f']:g} | {_pm(d['k_planar'], d['k_planar_std'])} | {d['k_eq']:.4g} | "
                     f"{100 * d['k_rel']:+.2f} % ({d['k_z']:+.2f} std) | "
                     f"{tr['k_air'] * wt2 / (1 + wt2):.4g} | "
                     f"{_pm(d['c_planar'], d['c_planar_std'])} | {d['c_eq']:.4g} | "
                     f"{100 * d['c_rel']:+.2f} % ({d['c_z']:+.2f} std) | "
                     f"{tr['c'] / (1 + wt2):.4g} |")
        L.append("")
        if mx["chi2_red"] is not None and mx["chi2_red"] > 2.0:
            L += [f"A reduced chi-square of {mx['chi2_red']:.3g}: the planar fits scatter about "
                  f"the one law {math.sqrt(mx['chi2_red']):.2g} times more than their standard "
                  "errors say, so the differences in standard errors above overstate how far "
                  "the law is from each fit; the truth column shows which side is off.", ""]
    if any(e["experiment"] == "damper" for e in s["experiments"]):
        L += [_img("damper_vs_frequency.png", "dashpot k_eff and c_eff against frequency"), ""]
    L += ["## Table 3 analogue: Coulomb friction", "",
          "The friction device (6 N, microslip ramp over the first 50 mm/s) plus the "
          "transducer's 0.6 N; the fit has one Coulomb term for each.", "",
          "| technique | friction force [N] | device [N] | LVT [N] |", "|---|---|---|---|"]
    for r in tb["table3"]:
        L.append(f"| {r['technique']} | {_pm(r['fc'], r['fc_std'])} | "
                 f"{_pm(r.get('device'), r.get('device_std'))} | "
                 f"{_pm(r.get('lvt'), r.get('lvt_std'))} |")
    L += ["", "The paper's Table 3: " + "; ".join(f"{n} {v} N" for n, v in PAPER_TABLE3) + ". "
          "The free decay reads less friction than the device's level because the microslip "
          "ramp weakens the friction near the turning points, where the mass is slow -- one "
          "reason the paper's transient decay (3.96 N) fell short of its other estimates.", ""]

    L += ["## Every experiment: identified values and figures", "",
          "Surfaces: mean net force `F - M a` of every cell with at least 5 samples, "
          "black wire frame: the fitted terms. Projections: cell means against x, one line "
          "per velocity column, coloured by velocity; grey: the samples; dashed: the fit.", ""]
    texts = {
        "spring": ("spring", "Spring-mass system (paper Figs. 6-8)",
                   "The flexures alone: a plane whose slope is the flexure stiffness. The "
                   "small step at v = 0 is the transducer's friction, clearest at 50 Hz "
                   "where the amplitude is smallest (the paper's Fig. 8)."),
        "damper": ("damper", "Air dashpot (paper Fig. 9)",
                   "A plane tilted in v (damping) and, more with frequency, in x "
                   "(compressibility of the air)."),
        "friction": ("friction", "Coulomb friction (paper Fig. 10)",
                     "Flexure stiffness removed: the force steps with the sign of the "
                     "velocity, ramping over the microslip band."),
        "cubic": ("cubic", "Cubic spring (paper Fig. 11)",
                  "Flexure stiffness removed: hardening on both sides, no dependence on v."),
        "bumpers": ("bumpers", "Friction plus impact bumpers (paper Figs. 12a, 12b)",
                    "Flexure stiffness removed: flat inside the clearance, stiff beyond it, "
                    "with the friction step and the contact damping's loops."),
    }
    for k, title, text in texts.values():
        L += _experiment_section(s["experiments"], k, title, text)

    if s.get("earth_vs_space"):
        L += _earth_space_section(s)
        L += _joint_files_section(s)

    ea = s["error_analysis"]
    L += ["## Error analysis: net-force error against frequency ratio", "",
          "Monte Carlo on the rig (a linear spring-mass with 1 % damping), each run with the "
          "paper's instruments and its own calibration, at constant response amplitude: "
          "rms of (measured F - M a minus the true joint force) over rms of the true joint "
          "force. Dashed: the closed form for the force and accelerometer noise alone.", "",
          _img("error_analysis.png", "net-force error against frequency ratio"), "",
          "| f / f_n | " + " | ".join(f"{r:g}" for r in ea["ratios"]) + " |",
          "|---|" + "---|" * len(ea["ratios"]),
          "| median error [%] | " + " | ".join(f"{100 * m:.2f}" for m in ea["median"]) + " |",
          "| closed form [%] | " + " | ".join(f"{100 * m:.2f}" for m in ea["closed_form"]) + " |",
          "", "As the paper found: below resonance the force transducer's error dominates, at "
              "resonance the accelerometer's, and above it the net force is the small "
              "difference of two large numbers and its error grows as (f / f_n)^2.", ""]

    acc = s["acceptance"]
    L += ["## Targets at or below resonance", "",
          "The foundation issue's targets: k within 0.5 %, c within 3 %, fc within 3 %, k3 "
          "within 3 %, gap and contact k within 5 %.", "",
          "| experiment | drive | parameter | truth | identified | error | target | met |",
          "|---|---|---|---|---|---|---|---|"]
    for a in acc:
        L.append(f"| {a['experiment']} | {a['drive_hz']:g} Hz | {a['parameter']} | "
                 f"{fmt(a['truth'], 5)} | {_pm(a['value'], a['std'], 5)} | "
                 f"{fmt_pct(a['rel_error'])} | {100 * a['target']:.1f} % | "
                 f"{'yes' if a['met'] else '**no**'} |")
    L += ["", f"All targets met: **{'yes' if s['acceptance_met'] else 'no'}**.", "",
          "## What the numbers do not show", "",
          "The standard errors are statistical (noise, with correlated residuals accounted "
          "for over time blocks). They do not contain the biases of the method: a residual "
          "channel delay turns stiffness into damping (a displacement late by tau adds "
          "k tau to c: 0.1 N s/m per 10 µs here), noise on the velocity blurs a sharp "
          "friction step, and far above resonance the net force is mostly noise. A number "
          "several standard errors from the truth is such a bias, not bad luck.", "",
          f"*Run time {s['elapsed_s']:.1f} s.*", ""]
    write_text(path, "\n".join(L))
