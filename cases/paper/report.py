"""``report.md`` of the paper study: the tables beside the paper's, and the figures."""

from __future__ import annotations

import os
from typing import Any

from cases.paper.compare import fmt, fmt_pct
from joints.files import write_text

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
        "through an instrument chain like the paper's (`joints.instruments.paper_instruments`, "
        f"seed {st['instrument_seed']}): white noise of {100 * st['noise_rel']:.1f} % of each "
        f"channel's RMS, pure delays up to {1e3 * st['max_delay']:.1f} ms that differ between "
        "channels, 4-pole Bessel anti-alias filters, gain errors up to 1 % on force, velocity "
        "and acceleration, and a drifting accelerometer. The linear velocity transducer rubs "
        "with 0.6 N of friction in every test (the paper's Fig. 8). The chain is calibrated on "
        "a 1 kg proof mass, then every test record is corrected (delays, gains, drift), mapped "
        f"on a {st['grid'][0]} x {st['grid'][1]} grid and fitted with the rig's terms "
        "(`joints.identify`). Each identified number is set beside the rig's truth.",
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
          "the paper did.", "",
          "| technique | damping [N s/m] | truth c_eff | ω0 [Hz] | damper stiffness [N/m] | "
          "truth k_eff |", "|---|---|---|---|---|---|"]
    for r in tb["table2"]:
        L.append(f"| {r['technique']} | {_pm(r['c'], r['c_std'])} | {fmt(r['truth_c'])} | "
                 f"{r['w0']:.2f} | {_pm(r['k_damper'], r['k_damper_std'])} | "
                 f"{fmt(r['truth_k'])} |")
    L += ["", "The paper's Table 2: " + "; ".join(
        f"{n}: {c} N s/m, {w} Hz" + (f", {k} N/m" if k else "") for n, c, w, k in PAPER_TABLE2)
        + ".", ""]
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
