"""``forcestate earth-orbit``: each link's k, c and the boom's modes in 1 g and in orbit."""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path
from typing import Any

EPILOG = """\
examples:
  forcestate earth-orbit boom.toml
  forcestate earth-orbit boom.toml --amplitude 1e-3 --json --plot figures/

Prints per link its static state, stiffness k and damping c about the 1 g state (the boom
file's [gravity]) and about the orbit state, and per mode the natural frequency and damping
ratio in both, with the differences (orbit - earth).  JSON: {"links": [{"earth": {"x0", "k",
"c", ..}, "orbit": {..}}, ..], "modes": {"earth": [..], "orbit": [..]}, "differences": ..}.
--plot DIR writes the figures (PNG) there."""


def _joint_ranges(eo: Any, j: int) -> tuple[tuple[float, float], tuple[float, float]] | None:
    """Ranges for a joint figure when its law states none: a few times its states and band."""
    from joints.linearize.linearization import valid_range

    law = eo.boom.links[j - 1].law
    if valid_range(law) is not None:
        return None
    e, o = eo.earth_links[j - 1], eo.orbit_links[j - 1]
    vals = [abs(v) for v in (e.x0, o.x0, *e.band, *o.band) if math.isfinite(v)]
    half = 2.0 * max(vals + [eo.amplitude or 0.0, 1e-3])
    flex = [m.frequency for m in eo.orbit.modes if m.frequency > 0]
    f = min(flex) if flex else 10.0
    return (-half, half), (-2 * math.pi * f * half, 2 * math.pi * f * half)


def write_figures(eo: Any, out: Path, progress: Any = None) -> list[str]:
    """Write the 1 g versus orbit figures into ``out``; returns the file names."""
    from matplotlib.figure import Figure

    from joints.plots.linearization import plot_static_states, plot_tangent_planes
    from joints.plots.maps import save_png
    from structure.plots.boom import (
        plot_link_properties,
        plot_mode_comparison,
        plot_mode_shapes,
        plot_static_deflection,
    )

    out.mkdir(parents=True, exist_ok=True)
    names = []

    def save(fig: Figure, name: str) -> None:
        save_png(fig, out / name)
        names.append(name)
        if progress:
            progress(f"wrote {out / name}")

    fig = Figure(figsize=(10.0, 4.0), layout="constrained")
    plot_mode_comparison(eo, fig.subplots(1, 2))
    save(fig, "modes_earth_orbit.png")
    fig = Figure(figsize=(10.0, 4.0), layout="constrained")
    plot_link_properties(eo, fig.subplots(1, 2))
    save(fig, "links_earth_orbit.png")
    fig = Figure(figsize=(7.0, 4.2), layout="constrained")
    plot_static_deflection(eo, fig.add_subplot())
    save(fig, "static_deflection.png")
    fig = Figure(figsize=(11.0, 4.2), layout="constrained")
    a1, a2 = fig.subplots(1, 2, sharey=True)
    plot_mode_shapes(eo.earth, a1)
    plot_mode_shapes(eo.orbit, a2)
    save(fig, "mode_shapes.png")
    for j, link in enumerate(eo.boom.links, start=1):
        if link.kind != "joint":
            continue
        es = eo.joint_states(j)
        rng = _joint_ranges(eo, j)
        xr, vr = (None, None) if rng is None else rng
        fig = Figure(figsize=(13.0, 5.2), layout="constrained")
        ax3 = fig.add_subplot(1, 2, 1, projection="3d")
        ax2 = fig.add_subplot(1, 2, 2)
        plot_tangent_planes(link.law, es, ax3, x_range=xr, v_range=vr,
                            title=f"link {j}: force-state surface, tangent planes")
        plot_static_states(link.law, es, ax2, x_range=xr, v_range=vr,
                           title=f"link {j}: v = 0 plane, 1 g load {es.earth.state.load:.4g} N")
        save(fig, f"link{j}_earth_orbit.png")
    return names


def _run(args: argparse.Namespace) -> int:
    from cases.cli.args import number
    from joints.io.files import refuse_clobber
    from structure.boomfile import read_boom
    from structure.earthorbit import earth_orbit

    amp = number("--amplitude", args.amplitude, positive=True)
    if args.plot is not None and Path(args.plot).exists() and not Path(args.plot).is_dir():
        from joints.errors import InputError

        raise InputError(f"--plot {args.plot}: exists and is not a folder")
    boom, note = read_boom(args.boom)
    inputs = {"boom file": args.boom}
    inputs.update({f"joint file of link {j}": lk.source for j, lk in enumerate(boom.links, 1)
                   if lk.source not in ("inline", "<memory>")})
    refuse_clobber(inputs, folders={"--plot": (args.plot, lambda rel: rel.endswith(".png"))})
    eo = earth_orbit(boom, amp, rule=args.rule)
    from cases.cli.modes import instability

    warnings = [f"{name}: {w}" for name, res in (("earth", eo.earth), ("orbit", eo.orbit))
                for w in instability(res)]
    figures: list[str] = []
    if args.plot:
        from joints.io.files import Staging

        tty = (not args.json) and sys.stderr.isatty()
        with Staging() as st:
            figures = write_figures(eo, st.folder(args.plot),
                                    (lambda m: print(f"  .. {m}", file=sys.stderr)) if tty
                                    else None)
    if args.json:
        d = eo.to_dict()
        if args.plot:
            d["figures"] = [str(Path(args.plot) / f) for f in figures]
        d["warnings"] = warnings
        print(json.dumps(d, indent=2, allow_nan=False))
    else:
        print(eo.table())
        if figures:
            print(f"\nfigures written to {args.plot}: {', '.join(figures)}")
    if not args.json:
        for w in warnings:
            print(f"warning: {w}", file=sys.stderr)
    if note and not args.json:
        print(note, file=sys.stderr)
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    """Add the ``earth-orbit`` verb."""
    p = sub.add_parser("earth-orbit", help="1 g versus orbit: link k, c and boom modes side by side",
                       description="Linearize a boom about its 1 g and its orbit state and compare "
                                   "each link's stiffness and damping and the boom's modes.",
                       epilog=EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("boom", help="boom file (TOML)")
    p.add_argument("--amplitude", metavar="A",
                   help="secant linearization at this link amplitude [m] (default: tangent)")
    p.add_argument("--rule", choices=("centre", "loaded"), default="centre",
                   help="state used within a friction stick band (default centre)")
    p.add_argument("--plot", metavar="DIR", help="write the figures (PNG) into DIR")
    p.add_argument("--json", action="store_true", help="print the comparison as one JSON object")
    p.set_defaults(func=_run)
