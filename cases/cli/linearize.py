"""``forcestate linearize``: tangent and secant stiffness and damping of a joint, Earth vs space."""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path
from typing import Any

from cases.cli.args import number
from joints.errors import InputError

EPILOG = """\
examples:
  forcestate linearize joint.json --x0 0.001 --amplitude 0.0005 --frequency 20
  forcestate linearize joint.json --preload 19.62 --offload 0.5 --amplitude 0.0005 --frequency 20
  forcestate linearize joint.json --preload 19.62 --frequency 20 --sweep 0.0001:0.001:10 --plot figs/
  forcestate linearize joint.json --preload 19.62 --json

Without --x0 or --preload the joint is linearized about its unloaded (space) state.  Tangent:
k = df/dx, c = df/dv at the state; where the law is not differentiable there (a Coulomb step
at v = 0 without microslip, a deadband edge) the slope is reported as undefined (null in JSON)
with the reason.  Secant: the first-harmonic (describing function) k_eq, c_eq for
x = x0 + A cos(2 pi f t), with the energy dissipated per cycle and the loss factor.  With
--preload P [N] (the weight the joint carries in 1 g; --offload F the fraction carried by a
suspension) the Earth state solves f(x0, 0) = P (1 - F); with friction it is a band of states,
printed as such.  SI units throughout."""


def _fmt(v: float | None, unit: str = "", std: float | None = None) -> str:
    if v is None or not math.isfinite(v):
        return "undefined"
    s = f"{v:.6g}"
    if std is not None and math.isfinite(std) and std > 1e-10 * abs(v):  # below: rounding only
        s += f" +- {std:.2g}"
    return f"{s} {unit}".rstrip()


def _check_args(args: argparse.Namespace) -> dict[str, Any]:
    """Every argument checked before the joint file is read; returns the parsed values."""
    x0 = number("--x0", args.x0, unit="m")
    preload = number("--preload", args.preload, unit="N")
    offload = number("--offload", args.offload)
    amplitude = number("--amplitude", args.amplitude, positive=True, unit="m")
    frequency = number("--frequency", args.frequency, positive=True, unit="Hz")
    if x0 is not None and preload is not None:
        raise InputError("give either --x0 or --preload, not both")
    if offload is not None:
        if preload is None:
            raise InputError("--offload needs --preload")
        if not 0.0 <= offload <= 1.0:
            raise InputError(f"--offload must be within 0..1, got {args.offload!r}")
    if amplitude is not None and frequency is None:
        raise InputError("--amplitude needs --frequency [Hz]")
    sweep = None
    if args.sweep is not None:
        from joints.linearize.linearization import parse_sweep

        try:
            sweep = parse_sweep(args.sweep)
        except InputError as exc:
            raise InputError(f"--sweep: {exc}") from None
        if frequency is None:
            raise InputError("--sweep needs --frequency [Hz]")
    if frequency is not None and amplitude is None and sweep is None and args.plot is None:
        raise InputError("--frequency needs --amplitude or --sweep")
    return {"x0": x0, "preload": preload, "offload": offload or 0.0, "amplitude": amplitude,
            "frequency": frequency, "sweep": sweep}


def _print_state(title: str, lin: Any, sec: Any, state: Any = None) -> None:
    print(title)
    if state is not None:
        band = ""
        if state.set_valued:
            band = f" (stick band {state.band[0]:.6g} .. {state.band[1]:.6g} m; x0 by rule '{state.rule}')"
        print(f"  state      x0 = {state.x0:.6g} m, load {state.load:.6g} N{band}")
        if state.message:
            print(f"             note: {state.message}")
    print(f"  tangent    k = {_fmt(lin.k, 'N/m', lin.k_std)},  c = {_fmt(lin.c, 'N s/m', lin.c_std)}")
    if lin.message:
        print(f"             note: {lin.message}")
    if sec is not None:
        print(f"  secant     A = {sec.amplitude:.6g} m at {sec.frequency:.6g} Hz: "
              f"k_eq = {_fmt(sec.k, 'N/m', sec.k_std)},  c_eq = {_fmt(sec.c, 'N s/m', sec.c_std)}")
        print(f"             energy per cycle {_fmt(sec.energy_per_cycle, 'J')}, "
              f"loss factor {_fmt(sec.loss_factor)}")
        if sec.message:
            print(f"             note: {sec.message}")


def _print_sweep(name: str, sw: Any) -> None:
    print(f"  sweep about {name} (x0 = {sw.x0:.6g} m) at {sw.frequency:.6g} Hz:")
    print(f"    {'A [m]':>12s} {'k_eq [N/m]':>14s} {'c_eq [N s/m]':>14s} {'E [J]':>12s} {'eta':>10s}")
    for i in range(sw.amplitude.size):
        flag = "" if sw.in_range[i] else "  (outside valid range)"
        print(f"    {sw.amplitude[i]:12.5g} {sw.k[i]:14.6g} {sw.c[i]:14.6g} {sw.energy_per_cycle[i]:12.4g} "
              f"{sw.loss_factor[i]:10.4g}{flag}")


def _write_plot(folder: Path, law: Any, vals: dict[str, Any], es: Any, lin: Any) -> str:
    from matplotlib.figure import Figure

    from joints.linearize.linearization import secant_sweep
    from joints.plots.linearization import (
        default_amplitudes,
        plot_earth_space,
        plot_secant_curves,
        plot_tangent_planes,
    )
    from joints.plots.maps import save_png

    freq = vals["frequency"]
    amps = vals["sweep"]
    if es is not None:
        if freq is None:
            raise InputError("--plot with --preload needs --frequency [Hz] for the k_eq(A), c_eq(A) curves")
        fig = plot_earth_space(law, vals["preload"], vals["offload"], frequency=freq, amplitudes=amps,
                               result=es)
    else:
        fig = Figure(figsize=(14.0, 5.0), layout="constrained")
        gs = fig.add_gridspec(1, 3, width_ratios=(1.3, 1.0, 1.0))
        ax3 = fig.add_subplot(gs[0, 0], projection="3d")
        plot_tangent_planes(law, {"state": lin}, ax3, title="force-state surface and tangent plane")
        if freq is not None:
            if amps is None:
                amps = default_amplitudes(law, [lin.x0], freq)
            plot_secant_curves({"state": secant_sweep(law, lin.x0, amps, freq)},
                               (fig.add_subplot(gs[0, 1]), fig.add_subplot(gs[0, 2])),
                               tangents={"state": lin})
        fig.suptitle(f"linearization at x0 = {lin.x0:.4g} m")
    path = folder / "linearize.png"
    save_png(fig, path)
    return str(path)


def _run(args: argparse.Namespace) -> int:
    from joints.io.files import refuse_clobber
    from joints.io.jointfile import load_joint
    from joints.laws.passivity import check_energy
    from joints.laws.surface import Surface
    from joints.linearize.linearization import secant, secant_sweep, tangent, valid_range
    from joints.linearize.reference import earth_vs_space, space_state

    vals = _check_args(args)
    if args.plot is not None and Path(args.plot).exists() and not Path(args.plot).is_dir():
        raise InputError(f"--plot {args.plot}: exists and is not a folder")
    refuse_clobber({"joint file": args.joint},
                   folders={"--plot": (args.plot, lambda rel: rel == "linearize.png")})
    joint = load_joint(args.joint)
    law = joint.law(args.law)
    kind = "surface" if law is joint.surface else "table"
    amp, freq, amps = vals["amplitude"], vals["frequency"], vals["sweep"]
    out: dict[str, Any] = {"joint": str(args.joint), "law": kind}
    es = lin = sec = state = None
    sweeps: dict[str, Any] = {}
    if vals["preload"] is not None:
        es = earth_vs_space(law, vals["preload"], vals["offload"], amp, freq, rule=args.rule)
        out.update(es.to_dict())
        if amps is not None:
            sweeps = {"earth": secant_sweep(law, es.earth.state.x0, amps, freq),
                      "space": secant_sweep(law, es.space.state.x0, amps, freq)}
            out["sweep"] = {k: sw.to_dict() for k, sw in sweeps.items()}
    else:
        if vals["x0"] is None:
            state = space_state(law, rule=args.rule)
        x0 = state.x0 if state is not None else vals["x0"]
        lin = tangent(law, x0, 0.0)
        sec = secant(law, x0, amp, freq) if amp is not None else None
        out.update({"x0": x0, "state": None if state is None else state.to_dict(),
                    "tangent": lin.to_dict(), "secant": None if sec is None else sec.to_dict()})
        if amps is not None:
            sweeps = {"the state": secant_sweep(law, x0, amps, freq)}
            out["sweep"] = sweeps["the state"].to_dict()
    warnings: list[str] = []
    if valid_range(law) is not None:
        check = check_energy(law)
        out["energy_check"] = check.to_dict()
        warnings += list(check.warnings)
    out["warnings"] = warnings
    plots: list[str] = []
    if args.plot is not None:
        from joints.io.files import Staging

        with Staging() as st:
            _write_plot(st.folder(args.plot), law, vals, es, lin)
        plots.append(str(Path(args.plot) / "linearize.png"))
    out["plots"] = plots
    if args.json:
        print(json.dumps(out, allow_nan=False))
        return 0
    terms = f": {' + '.join(law.types())}" if isinstance(law, Surface) else ""
    print(f"joint {args.joint} ({kind}{terms})")
    if es is not None:
        _print_state("earth (1 g)", es.earth.tangent, es.earth.secant, es.earth.state)
        _print_state("space (orbit)", es.space.tangent, es.space.secant, es.space.state)
        d = es.differences()
        print("earth - space")
        print(f"  x0 {d['x0']:.6g} m;  tangent dk = {_fmt(d['tangent']['k'], 'N/m')}, "
              f"dc = {_fmt(d['tangent']['c'], 'N s/m')}")
        if d["secant"] is not None:
            print(f"  secant dk_eq = {_fmt(d['secant']['k'], 'N/m')}, "
                  f"dc_eq = {_fmt(d['secant']['c'], 'N s/m')}")
    else:
        assert lin is not None
        _print_state("state (unloaded)" if state is not None else "state", lin, sec, state)
    for name, sw in sweeps.items():
        _print_sweep(name, sw)
    for w in warnings:
        print(f"warning: {w}", file=sys.stderr)
    for p in plots:
        print(f"  figure {p}")
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    """Add the ``linearize`` verb."""
    p = sub.add_parser(
        "linearize", help="tangent and secant stiffness and damping of a joint (Earth vs space)",
        description="Linearize a joint law about a reference state: the tangent slopes k = df/dx, "
                    "c = df/dv (paper Eq. 4) and the secant (first-harmonic) k_eq, c_eq at an "
                    "amplitude; with --preload, about its 1 g state and its orbit state side by side.",
        epilog=EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("joint", metavar="JOINT.json", help="joint file (forcestate identify writes it)")
    p.add_argument("--x0", metavar="X", help="reference displacement x0 [m] (v0 = 0)")
    p.add_argument("--preload", metavar="P", help="weight the joint carries in 1 g [N]: Earth vs space")
    p.add_argument("--offload", metavar="F", help="fraction 0..1 of the weight carried by a suspension")
    p.add_argument("--amplitude", metavar="A", help="secant amplitude A [m]")
    p.add_argument("--frequency", metavar="HZ", help="secant frequency [Hz]")
    p.add_argument("--sweep", metavar="A1:A2:N", help="secant sweep over N amplitudes from A1 to A2 [m]")
    p.add_argument("--law", choices=("surface", "table"), default="surface",
                   help="which law of the joint file to use when it has both (default: surface)")
    p.add_argument("--rule", choices=("centre", "loaded"), default="centre",
                   help="state used within a friction band: 'centre' (friction carries nothing, "
                        "default) or 'loaded' (where slow loading from rest stops)")
    p.add_argument("--plot", metavar="DIR", help="write linearize.png (the paper's Fig. 13 analogue)")
    p.add_argument("--json", action="store_true", help="print the result as one JSON object")
    p.set_defaults(func=_run)
