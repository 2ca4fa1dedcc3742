"""``forcestate score``: a joint or a boom simulated with a record's force, its error per channel."""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import TYPE_CHECKING

from cases.cli.args import number
from joints.errors import InputError

if TYPE_CHECKING:
    from joints.io.record import BoomRecord, Record

EPILOG = """\
examples:
  forcestate score joint.json rig.csv
  forcestate score boom.toml boom_record.csv --json
  forcestate score joint.json periodic.csv --periodic 3.3554 --mass 1.0

MODEL is a joint file (with a single-joint record t,force,x[,v]; its test_mass or --mass)
or a boom file (TOML, with a boom record t, force[i], x[i], v[i]).  The model is driven by
the record's measured force from the record's first sample and its measured x, v (v derived
when not measured); --skip T leaves the first T seconds out of the comparison; --periodic P
repeats the record's last period P [s] until the simulated response is periodic and compares
its last period with the record's.  Prints RMSE and NRMSE = rms(sim - meas) / rms(meas) of
every x (and v, when measured).  JSON: {"model", "record", "mode", "channels": [{"name",
"unit", "rmse", "nrmse", "rms_measured"}], "t_compared", "n_compared", "success", ...}."""


def _run(args: argparse.Namespace) -> int:
    from structure.refine.score import score

    periodic = number("--periodic", args.periodic, positive=True, unit="s")
    skip = number("--skip", args.skip, nonnegative=True, unit="s")
    mass = number("--mass", args.mass, positive=True, unit="kg")
    if periodic is not None and skip is not None:
        raise InputError("give --periodic or --skip, not both")
    model = Path(args.model)
    if model.suffix.lower() == ".toml":
        from joints.io.recordio import load_boom_record
        from structure.boomfile import load_boom

        if mass is not None:
            raise InputError("--mass applies to a joint file; a boom file states its masses")
        boom = load_boom(model)
        record: Record | BoomRecord = load_boom_record(args.record)
    else:
        from joints.io.jointfile import load_joint
        from joints.io.recordio import load_record
        from structure.discover.compare import rig_boom

        joint = load_joint(model)
        if mass is None:
            if joint.test_mass is None:
                raise InputError(f"{model}: holds no test_mass; give --mass (the test mass "
                                 "in kg)")
            mass = joint.test_mass.value
        boom = rig_boom(joint.law("table" if args.table else "surface"), mass, source=str(model))
        record = load_record(args.record)
    sc = score(boom, record, periodic=periodic, skip=skip)
    if args.json:
        print(json.dumps({"model": str(model), "record": str(args.record), **sc.to_dict()},
                         allow_nan=False))
    else:
        span = f"t = {sc.t_compared[0]:g} .. {sc.t_compared[1]:g} s ({sc.n_compared} samples)"
        if sc.mode == "periodic":
            how = f"periodic steady state after {sc.periods} periods, last period"
        elif sc.mode == "skip":
            how = f"from the measured start, first {skip:g} s skipped"
        else:
            how = "from the measured start"
        print(f"score of {model} on {args.record}: {how}, {span}")
        print(f"  {'channel':<8s} {'RMSE':>12s} {'NRMSE':>9s} {'rms meas.':>12s}")
        for c in sc.channels:
            print(f"  {c.name:<8s} {c.rmse:12.4g} {c.nrmse:9.3%} {c.rms_measured:12.4g}  {c.unit}")
        if not sc.success:
            print(f"  note: {sc.message}")
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    """Add the ``score`` verb."""
    p = sub.add_parser("score", help="a model's simulation error on a record (RMSE, NRMSE)",
                       description="Simulate a joint or a boom with a record's measured force "
                                   "and print RMSE and NRMSE per channel.",
                       epilog=EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("model", help="joint file (JSON) or boom file (TOML)")
    p.add_argument("record", help="single-joint record (with a joint) or boom record")
    p.add_argument("--periodic", metavar="P", help="period [s]: compare the periodic steady state")
    p.add_argument("--skip", metavar="T", help="leave the first T seconds out [s]")
    p.add_argument("--mass", metavar="M", help="test mass [kg] of a joint (default: its test_mass)")
    p.add_argument("--table", action="store_true", help="simulate the joint's table, not its surface")
    p.add_argument("--json", action="store_true", help="print the result as one JSON object")
    p.set_defaults(func=_run)
