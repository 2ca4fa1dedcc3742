"""``forcestate nlmodes``: amplitude-dependent frequency, damping and shape of a boom's mode."""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

from cases.cli.frf import harmonics_of, integer, load_for_harmonic, parse_range
from joints.errors import NumericalError

EPILOG = """\
examples:
  forcestate nlmodes boom.toml --mode 1 --amplitudes 1e-5:1e-3 -o modes.csv
  forcestate nlmodes boom.toml --mode 1 --state earth --amplitudes 1e-5:2e-3 --points 30 \\
      --harmonics 7 -o modes.csv --plot figs

The nonlinear mode by the extended periodic motion concept: the periodic motion of the
undriven boom in which an artificial negative damping -xi M v cancels the dissipation,
by harmonic balance (H harmonics and a constant term, AFT).  --mode counts the flexible
modes of the tangent linearization (as 'forcestate modes', the rigid-body mode of a free base
left out); the amplitudes [m] (--points of them, log-spaced) are first-harmonic amplitudes
at the node of largest motion in that tangent mode.  --state as in 'forcestate modes'.
--v-slip regularises ideal Coulomb steps (as in 'forcestate frf').

MODES.csv: amplitude [m], frequency [Hz], damping_ratio (xi / (2 w)), shape[i] (in-phase
first-harmonic amplitude of node i over the reference node's), written atomically."""


def write_modes(path: str | Path, bb: Any) -> None:
    """Write MODES.csv atomically."""
    from joints.io.files import atomic_open

    n = bb.problem.boom.n_nodes
    shape = bb.shape()
    with atomic_open(path, "w") as fh:
        fh.write(",".join(["amplitude", "frequency", "damping_ratio"]
                          + [f"shape[{i}]" for i in range(1, n + 1)]) + "\n")
        for k in range(bb.amplitude.size):
            fh.write(",".join(repr(float(v)) for v in (bb.amplitude[k], bb.frequency[k],
                                                        bb.damping_ratio[k], *shape[k])) + "\n")


def _plot(bb: Any, folder: Path) -> str:
    from matplotlib.figure import Figure

    from joints.io.files import atomic_open
    from structure.harmonic.plots import plot_damping

    folder.mkdir(parents=True, exist_ok=True)
    fig = Figure(figsize=(10.0, 4.0), layout="constrained")
    a1, a2 = fig.subplots(1, 2)
    a1.semilogx(bb.amplitude * 1e3, bb.frequency, "k-")
    a1.set_xlabel(f"modal amplitude at node {bb.reference} [mm]")
    a1.set_ylabel("natural frequency [Hz]")
    a1.grid(True, linewidth=0.3, alpha=0.5)
    plot_damping(bb, a2)
    fig.suptitle(f"nonlinear mode {bb.mode}, {bb.problem.state} state")
    with atomic_open(folder / "nlmode.png", "wb") as fh:
        fig.savefig(fh, format="png", dpi=120)
    return str(folder / "nlmode.png")


def _run(args: argparse.Namespace) -> int:
    import numpy as np

    from structure.harmonic.nlmodes import backbone
    from structure.harmonic.solve import problem

    boom = load_for_harmonic(args)
    H, nt = harmonics_of(args)
    mode = integer("--mode", args.mode, 1)
    a1, a2 = parse_range("--amplitudes", args.amplitudes, "m")
    n = integer("--points", args.points, 2)
    pb = problem(boom, args.state, None, H, nt)
    bb = backbone(pb, mode, np.geomspace(a1, a2, n))
    if not bb.success:
        raise NumericalError(bb.message)
    write_modes(args.output, bb)
    figs = [_plot(bb, Path(args.plot))] if args.plot else []
    summary = {"output": str(args.output), **bb.summary(), "figures": figs,
               "regularisation_v_slip": None if args.v_slip is None else float(args.v_slip)}
    if args.json:
        print(json.dumps(summary, allow_nan=False))
    else:
        print(f"nlmodes: wrote {args.output} (mode {mode}, {bb.amplitude.size} amplitudes at node "
              f"{bb.reference}, {H} harmonics)")
        print(f"  frequency {bb.frequency[0]:.6g} -> {bb.frequency[-1]:.6g} Hz, damping ratio "
              f"{bb.damping_ratio[0]:.4g} -> {bb.damping_ratio[-1]:.4g}")
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    """Add the ``nlmodes`` verb."""
    p = sub.add_parser("nlmodes", help="nonlinear modes (amplitude-dependent frequency, damping)",
                       description="Nonlinear modes of a boom by the extended periodic motion "
                                   "concept (harmonic balance).",
                       epilog=EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("boom", help="boom file (TOML)")
    p.add_argument("--mode", required=True, metavar="M", help="flexible mode, 1 = lowest")
    p.add_argument("--state", choices=("orbit", "earth"), default="orbit",
                   help="orbit (default) or earth (1 g equilibrium)")
    p.add_argument("--amplitudes", required=True, metavar="A1:A2", help="modal amplitudes [m]")
    p.add_argument("--points", default="20", metavar="N", help="amplitudes, log-spaced (default 20)")
    p.add_argument("--harmonics", default="5", metavar="H", help="harmonics (default 5)")
    p.add_argument("--samples", metavar="NT", help="time samples per period")
    p.add_argument("--v-slip", metavar="V", help="regularise ideal Coulomb steps with this ramp [m/s]")
    p.add_argument("-o", "--output", required=True, metavar="MODES.csv", help="CSV to write")
    p.add_argument("--plot", metavar="DIR", help="write nlmode.png there")
    p.add_argument("--json", action="store_true", help="print a JSON summary on stdout")
    p.set_defaults(func=_run)
