"""``forcestate refine``: a joint refined on the simulation error of a record."""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

from cases.cli.args import number
from joints.errors import InputError

EPILOG = """\
examples:
  forcestate refine joint.json rig.csv -o refined.json
  forcestate refine joint.json rig.csv --mass 2.0 --segments 10 -o refined.json --json

The joint's law (its surface, else its table) is adjusted so that the displacement (and the
velocity, when the record measures it) simulated with the record's measured force matches
the record.  The record is cut into segments (--segments N or --segment-length T; default
about 20 natural periods each), each simulated from its own estimated initial state.  The
test mass is refined too when the joint file holds an estimated test_mass and --mass is not
given.  Prints the parameters with their standard errors, and the simulation error (RMSE,
NRMSE = rms(sim - meas) / rms(meas)) before and after, over the segments and over one run
of the whole record from its measured start.  JSON: {"joint_file", "parameters": [{"name",
"unit", "start", "value", "std"}], "covariance", "segments": {"before", "after"},
"free_run": {"before", "after"}, "mass", ...}."""


def check_output(out: str, inputs: list[str]) -> None:
    """Refuse an output path that is one of the inputs (it would be overwritten)."""
    po = Path(out).resolve()
    for p in inputs:
        if p is not None and Path(p).resolve() == po:
            raise InputError(f"-o {out}: is an input file; choose another output")


def _segments(args: argparse.Namespace) -> tuple[int | None, float | None]:
    seg_len = number("--segment-length", args.segment_length, positive=True, unit="s")
    n = None
    if args.segments is not None:
        try:
            n = int(args.segments)
        except ValueError:
            raise InputError(f"--segments must be an integer >= 1, got {args.segments!r}") from None
        if n < 1:
            raise InputError(f"--segments must be an integer >= 1, got {args.segments!r}")
    if n is not None and seg_len is not None:
        raise InputError("give --segments or --segment-length, not both")
    return n, seg_len


def format_refinement(ref: Any) -> str:
    """Parameters and errors as plain text."""
    lines = []
    if len(ref.names) <= 40:
        lines.append(f"  {'parameter':<20s} {'start':>14s} {'refined':>14s} {'std':>11s}  unit")
        for n, u, s, v, e in zip(ref.names, ref.units, ref.start, ref.values, ref.std,
                                 strict=True):
            lines.append(f"  {n:<20s} {s:14.6g} {v:14.6g} {e:11.3g}  {u}")
    else:
        lines.append(f"  table corrected on {len(ref.names)} nodes")
    lines.append(f"  segments ({ref.n_segments}, estimated starts): before {ref.segments_before.describe()}")
    lines.append(f"  {'':>33s}after  {ref.segments_after.describe()}")
    lines.append(f"  whole record from its measured start: before {ref.free_before.describe()}")
    lines.append(f"  {'':>38s}after  {ref.free_after.describe()}")
    lines.append(f"  objective {ref.objective_start:.4g} -> {ref.objective_end:.4g} "
                 f"({ref.nfev} evaluations, {ref.substeps} RK4 steps per sample; "
                 f"residual correlation {ref.correlation_time:.3g} samples); {ref.message}")
    if ref.held:
        lines.append(f"  held: {', '.join(ref.held)}")
    return "\n".join(lines)


def refined_joint(joint: Any, ref: Any) -> Any:
    """The joint with its refined law, mass and a ``meta["refine"]`` summary."""
    from joints.io.jointfile import Joint, TestMass
    from joints.laws.surface import Surface

    surface, table = joint.surface, joint.table
    if isinstance(ref.law, Surface):
        surface = ref.law
    else:
        table = ref.law
    tm = TestMass(ref.mass, ref.mass_std) if ref.mass_estimated else joint.test_mass
    meta = {**joint.meta, "refine": ref.to_dict()}
    return Joint(surface, table, tm, meta)


def _run(args: argparse.Namespace) -> int:
    from joints.io.jointfile import load_joint, save_joint
    from joints.io.recordio import load_record
    from structure.refine.fit import refine

    check_output(args.output, [args.joint, args.record])
    mass = number("--mass", args.mass, positive=True, unit="kg")
    n_seg, seg_len = _segments(args)
    joint = load_joint(args.joint)
    if mass is None and joint.test_mass is None:
        raise InputError(f"{args.joint}: holds no test_mass; give --mass (the test mass in kg)")
    record = load_record(args.record)
    law = joint.law("table" if args.table else "surface")
    if mass is not None:
        m0 = mass
    else:
        assert joint.test_mass is not None  # checked above
        m0 = joint.test_mass.value
    ref = refine(law, m0, record, estimate_mass=mass is None, n_segments=n_seg,
                 segment_length=seg_len)
    save_joint(refined_joint(joint, ref), args.output)
    if args.json:
        print(json.dumps({"joint_file": str(args.output), **ref.to_dict()}, allow_nan=False))
    else:
        print(f"refined joint written to {args.output}")
        print(format_refinement(ref))
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    """Add the ``refine`` verb."""
    p = sub.add_parser("refine", help="refine a joint on the simulation error of a record",
                       description="Adjust a joint's law (and an estimated test mass) so that "
                                   "its simulated response to the record's measured force "
                                   "matches the record.",
                       epilog=EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("joint", help="joint file (JSON)")
    p.add_argument("record", help="single-joint record with t, force, x (v when measured)")
    p.add_argument("-o", "--output", required=True, metavar="JOINT2.json",
                   help="refined joint file to write")
    p.add_argument("--mass", metavar="M", help="test mass [kg] (held); default: the joint "
                                                "file's test_mass, refined")
    p.add_argument("--segments", metavar="N", help="number of segments")
    p.add_argument("--segment-length", metavar="T", help="segment length [s]")
    p.add_argument("--table", action="store_true",
                   help="refine the joint's table (a smooth correction) instead of its surface")
    p.add_argument("--json", action="store_true", help="print the result as one JSON object")
    p.set_defaults(func=_run)
