"""``forcestate frf``: forced response curves of a boom by harmonic balance with continuation."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

from cases.cli.args import number
from joints.errors import InputError, NumericalError

EPILOG = """\
examples:
  forcestate frf boom.toml --node 5 --force 1 --band 2:10 -o frf.csv
  forcestate frf boom.toml --node 5 --force 1 --band 4:10 --state earth --harmonics 7 -o frf.csv --plot figs
  forcestate frf boom.toml --node 5 --frequency 6 --force-range 0.1:3 -o force.csv --json

The boom is driven by F sin(2 pi f t) on --node and its periodic response sought by
harmonic balance (H harmonics and a constant term, the laws evaluated over --samples time
samples per period: alternating frequency-time), followed by pseudo-arclength continuation
in frequency over --band (or in force amplitude over --force-range at --frequency), with
adaptive steps through turning points and the stability of every point by Hill's method.
--state orbit (default): no gravity; earth: about the 1 g equilibrium with gravity acting.
An ideal Coulomb step (v_slip = 0) needs a stated regularisation: --v-slip V gives it a
ramp of width V [m/s] (a time integration compared with the curve must use the same).

FRF.csv: frequency [Hz], (force [N] for --force-range), h1[i] (first-harmonic amplitude of
node i, m) and amplitude[i] (half peak-to-peak over the period, m) for every node, stable
(1/0), written atomically.  --json prints {"output", "points", "turning_points", "peak", ..}."""


def parse_range(flag: str, text: str, unit: str) -> tuple[float, float]:
    """``A:B`` with ``0 < A < B``, or an InputError naming the flag and the text."""
    parts = str(text).split(":")
    if len(parts) != 2:
        raise InputError(f"{flag} must be A:B [{unit}], got {text!r}")
    a = number(flag, parts[0], unit=unit)
    b = number(flag, parts[1], unit=unit)
    assert a is not None and b is not None
    if not (0 < a < b):
        raise InputError(f"{flag} {text!r} is empty or not positive: need 0 < A < B [{unit}]")
    return a, b


def load_for_harmonic(args: argparse.Namespace) -> Any:
    """The boom file, regularised if asked (shared with ``nlmodes``)."""
    from structure.boomfile import load_boom
    from structure.harmonic.solve import regularize

    boom = load_boom(args.boom)
    v = number("--v-slip", args.v_slip, positive=True, unit="m/s")
    return regularize(boom, v) if v is not None else boom


def integer(flag: str, text: str, least: int) -> int:
    """An integer option ``>= least``, or an InputError naming the flag and the text."""
    try:
        val = int(text)
    except (TypeError, ValueError):
        raise InputError(f"{flag} must be an integer >= {least}, got {text!r}") from None
    if val < least:
        raise InputError(f"{flag} must be an integer >= {least}, got {text!r}")
    return val


def harmonics_of(args: argparse.Namespace) -> tuple[int, int | None]:
    """--harmonics and --samples (shared with ``nlmodes``)."""
    H = integer("--harmonics", args.harmonics, 1)
    nt = None if args.samples is None else integer("--samples", args.samples, 2 * H + 1)
    return H, nt


def write_frf(path: str | Path, branch: Any, with_force: bool) -> None:
    """Write FRF.csv atomically (columns in the module notes)."""
    from joints.io.files import atomic_open

    n = branch.problem.boom.n_nodes
    cols = ["frequency"] + (["force"] if with_force else [])
    cols += [f"h1[{i}]" for i in range(1, n + 1)] + [f"amplitude[{i}]" for i in range(1, n + 1)]
    cols.append("stable")
    h1, amp = branch.h1(), branch.amplitude()
    with atomic_open(path, "w") as fh:
        fh.write(",".join(cols) + "\n")
        for k in range(branch.n_points):
            row = [repr(float(branch.frequency[k]))]
            if with_force:
                row.append(repr(float(branch.force[k])))
            row += [repr(float(a)) for a in h1[k]] + [repr(float(a)) for a in amp[k]]
            row.append("1" if branch.stable[k] else "0")
            fh.write(",".join(row) + "\n")


def _plot(branch: Any, node: int, folder: Path, x: str) -> str:
    from matplotlib.figure import Figure

    from joints.io.files import atomic_open
    from structure.harmonic.plots import plot_response

    folder.mkdir(parents=True, exist_ok=True)
    fig = Figure(figsize=(7.5, 4.5), layout="constrained")
    ax = fig.add_subplot()
    plot_response(branch, node, ax, label=f"HB, H = {branch.problem.basis.n_harmonics}", x=x)
    ax.legend(fontsize=8)
    ax.set_title(f"forced response, {branch.problem.state} state, drive on node {branch.problem.node}")
    with atomic_open(folder / "frf.png", "wb") as fh:
        fig.savefig(fh, format="png", dpi=120)
    return str(folder / "frf.png")


def _run(args: argparse.Namespace) -> int:
    from structure.harmonic.continuation import force_response, frequency_response
    from structure.harmonic.solve import problem

    boom = load_for_harmonic(args)
    H, nt = harmonics_of(args)
    node = args.node
    if node < 0 or node > boom.n_nodes or (node == 0 and boom.base != "free"):
        raise InputError(f"--node {node} does not exist: the boom has nodes 1..{boom.n_nodes}")
    points = integer("--points", args.points, 2)
    if args.band is not None:
        if args.frequency is not None or args.force_range is not None:
            raise InputError("--band continues in frequency: give --force, not --frequency/--force-range")
        if args.force is None:
            raise InputError("--band needs --force F0 [N]")
        f1, f2 = parse_range("--band", args.band, "Hz")
        force = number("--force", args.force, unit="N")
        assert force is not None
        if force == 0.0:
            raise InputError("--force must be non-zero [N], got 0")
    else:
        if args.frequency is None or args.force_range is None:
            raise InputError("give --band F1:F2 with --force F0, or --frequency F with --force-range A1:A2")
        freq = number("--frequency", args.frequency, positive=True, unit="Hz")
        a1, a2 = parse_range("--force-range", args.force_range, "N")
    pb = problem(boom, args.state, node, H, nt)
    chatty = sys.stderr.isatty() and not args.json
    if chatty:
        print(f"  .. harmonic balance, {H} harmonics, {pb.basis.n_time} samples", file=sys.stderr)
    if args.band is not None:
        assert force is not None
        br = frequency_response(pb, force, f1, f2, points=points)
    else:
        assert freq is not None
        br = force_response(pb, freq, a1, a2, points=points)
    if not br.success:
        raise NumericalError(br.message)
    write_frf(args.output, br, args.band is None)
    figs = [_plot(br, node if node >= 1 else boom.n_nodes, Path(args.plot),
                  "frequency" if args.band is not None else "force")] if args.plot else []
    summary = {"output": str(args.output), **br.summary(), "figures": figs,
               "regularisation_v_slip": None if args.v_slip is None else float(args.v_slip)}
    if args.json:
        print(json.dumps(summary, allow_nan=False))
    else:
        pk = summary["peak"]
        print(f"frf: wrote {args.output} ({br.n_points} points, {H} harmonics, {pb.basis.n_time} "
              f"samples, {summary['stable_points']} stable)")
        print(f"  peak: node {pk['node']} amplitude {pk['amplitude']:.6g} m at {pk['frequency']:.6g} Hz"
              + (f", {pk['force']:.6g} N" if args.band is None else ""))
        for tp in br.turning:
            print(f"  turning point at {tp['frequency']:.6g} Hz, {tp['force']:.6g} N")
        if args.v_slip is not None:
            print(f"  regularisation: ideal Coulomb steps given a ramp v_slip = {float(args.v_slip):g} m/s")
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    """Add the ``frf`` verb."""
    p = sub.add_parser("frf", help="forced response curves by harmonic balance",
                       description="Forced response of a boom by multi-harmonic balance with "
                                   "continuation in frequency or force amplitude.",
                       epilog=EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("boom", help="boom file (TOML)")
    p.add_argument("--node", type=int, required=True, metavar="N", help="driven node (1..N)")
    p.add_argument("--force", metavar="F0", help="force amplitude [N] (with --band)")
    p.add_argument("--band", metavar="F1:F2", help="frequency band [Hz]")
    p.add_argument("--frequency", metavar="F", help="fixed frequency [Hz] (with --force-range)")
    p.add_argument("--force-range", metavar="A1:A2", help="force amplitudes [N]")
    p.add_argument("--state", choices=("orbit", "earth"), default="orbit",
                   help="orbit (default, no gravity) or earth (1 g equilibrium)")
    p.add_argument("--harmonics", default="5", metavar="H", help="harmonics (default 5)")
    p.add_argument("--samples", metavar="NT", help="time samples per period (default 8 (2H+1), >= 64)")
    p.add_argument("--points", default="100", metavar="N", help="about how many points (default 100)")
    p.add_argument("--v-slip", metavar="V", help="regularise ideal Coulomb steps with this ramp [m/s]")
    p.add_argument("-o", "--output", required=True, metavar="FRF.csv", help="CSV to write")
    p.add_argument("--plot", metavar="DIR", help="write frf.png there")
    p.add_argument("--json", action="store_true", help="print a JSON summary on stdout")
    p.set_defaults(func=_run)

