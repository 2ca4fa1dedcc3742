"""``forcestate export``: a boom file as an FMU (FMI 2.0 / 3.0, Co-Simulation / Model Exchange)."""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import sys
import tempfile
from pathlib import Path

from cases.cli.args import number
from joints.errors import InputError

EPILOG = """\
examples:
  forcestate export boom.toml -o boom.fmu                      # FMI 2.0 Co-Simulation
  forcestate export boom.toml -o boom3.fmu --fmi 3 --step 1e-4
  forcestate export boom.toml -o boom_me.fmu --kind me --v-reg 1e-4

The FMU: inputs force[i] [N] (external force on node i, 1 next to the base; force[0]: on a
free base); outputs x[i] [m], v[i] [m/s] (x[0], v[0]: a free base) and link_force[j] [N];
tunable parameters mass[i], base_mass, gravity.g, gravity.offload and the surface terms'
coefficients named after the joint file, e.g. link[2].linear.k, link[3].coulomb.fc
(link[j].<type>[n].<p> when a link has several terms of one type).  Tables are embedded at full precision.

Co-Simulation integrates with the fixed-step RK4 of 'forcestate simulate' at --step (default:
the step 'forcestate simulate' would choose), cutting any communication step into equal
sub-steps no longer than it; FMI 2.0 input derivatives ramp the force across a step.
Model Exchange exposes the state derivatives; Coulomb and deadband terms get event indicators
and are smooth between events; an ideal Coulomb step (v_slip = 0) is regularised to a ramp of
width --v-reg [m/s] (required then).

--state orbit (default): gravity parameter 0, at rest (as 'forcestate simulate').  --state
earth: the boom file's gravity, starting from the 1 g equilibrium (fixed base).
-o must not name the boom file or one of its joint files (symbolic links included).  The
boom's path and file names reach the FMU's sources only as escaped C string literals.
The FMU is built in a private folder and validated with fmpy before it is written
(atomically): a failed export leaves no file, folder or build cache entry behind.
--rebuild also rebuilds it from its sources with fmpy's CMake build.
--json prints {"fmu", "fmi", "kind", "token", "step", "v_reg", "inputs", "base_input",
"outputs", "parameters", "event_indicators", "validation": {..}} ("inputs": the node forces
force[1..N]; "base_input": true when the FMU also has force[0], a free base's)."""


def _made_parents(out: Path) -> list[Path]:
    """The missing folders above ``out``, nearest first (to remove again on failure)."""
    missing, p = [], out.parent
    while not p.exists() and p != p.parent:
        missing.append(p)
        p = p.parent
    return missing


def _run(args: argparse.Namespace) -> int:
    from export.package import export_fmu
    from export.validate import validate
    from structure.boomfile import load_boom

    step = number("--step", args.step, positive=True)
    v_reg = number("--v-reg", args.v_reg, nonnegative=True)
    out = Path(args.output)
    if out.suffix != ".fmu":
        raise InputError(f"-o {out}: an FMU file name ends in .fmu")
    from joints.io.files import refuse_clobber

    refuse_clobber({"boom file": args.boom}, files={"-o": out})
    boom = load_boom(args.boom)
    refuse_clobber({f"joint file of link {j}": lk.source
                    for j, lk in enumerate(boom.links, start=1) if lk.source != "inline"},
                   files={"-o": out})
    chatty = sys.stderr.isatty() and not args.json
    if chatty:
        print(f"  .. exporting {boom.n_nodes} nodes as FMI {args.fmi}.0 {args.kind.upper()}",
              file=sys.stderr)
    made = _made_parents(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    ok = False
    try:
        fd, tmp_name = tempfile.mkstemp(prefix=f".{out.name}.", suffix=".fmu", dir=out.parent)
    except BaseException:
        _remove_empty(made)
        raise
    os.close(fd)
    tmp = Path(tmp_name)
    try:
        res = export_fmu(boom, tmp, fmi=int(args.fmi), kind=args.kind, step=step,
                         state=args.state, v_reg=v_reg, model_identifier=args.model_identifier)
        if chatty:
            print("  .. validating with fmpy", file=sys.stderr)
        val = validate(tmp, rebuild=args.rebuild)
        if not val.ok:
            why = (val.problems + val.non_fmi + ((val.rebuild_message,) if val.rebuilt is False
                                                 else ()))
            raise InputError(f"the exported FMU does not validate: {why[0]}")
        os.replace(tmp, out)
        ok = True
    finally:
        with contextlib.suppress(FileNotFoundError):
            tmp.unlink()
        if not ok:
            _remove_empty(made)
    summary = {**res.to_dict(), "fmu": str(out),
               "validation": {**val.to_dict(), "fmu": str(out)}}
    if args.json:
        print(json.dumps(summary, allow_nan=False))
    else:
        kind = "Co-Simulation" if res.kind == "cs" else "Model Exchange"
        base = " + force[0] on the free base" if res.base_input else ""
        print(f"export: wrote {out} (FMI {res.fmi}.0 {kind}, {res.n_inputs} node inputs{base}, "
              f"{res.n_outputs} outputs, {res.n_parameters} parameters"
              + (f", {res.n_event_indicators} event indicators" if res.kind == "me" else "")
              + ")")
        if res.kind == "cs":
            print(f"  fixed internal step {res.step:.6g} s; token {res.token}")
        else:
            print(f"  coulomb_v_reg {res.v_reg:g} m/s; token {res.token}")
        print("  fmpy validation: no problem" + (f"; {val.rebuild_message}" if val.rebuilt
                                                   else ""))
    return 0


def _remove_empty(folders: list[Path]) -> None:
    for d in folders:  # nearest first; stop at the first that is not empty
        try:
            d.rmdir()
        except OSError:
            break


def register(sub: argparse._SubParsersAction) -> None:
    """Add the ``export`` verb."""
    p = sub.add_parser("export", help="export a boom as an FMU (FMI 2.0 / 3.0)",
                       description="Export a boom file as a standalone FMU.", epilog=EPILOG,
                       formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("boom", help="boom file (TOML)")
    p.add_argument("-o", "--output", required=True, metavar="BOOM.fmu", help="FMU to write")
    p.add_argument("--fmi", choices=("2", "3"), default="2", help="FMI version (default 2)")
    p.add_argument("--kind", choices=("cs", "me"), default="cs",
                   help="cs: Co-Simulation (default), me: Model Exchange")
    p.add_argument("--step", metavar="DT", help="fixed internal RK4 step [s] (Co-Simulation)")
    p.add_argument("--state", choices=("orbit", "earth"), default="orbit",
                   help="start values: orbit (default, no gravity, rest) or earth (1 g)")
    p.add_argument("--v-reg", metavar="V",
                   help="Model Exchange: ramp width [m/s] replacing ideal Coulomb steps")
    p.add_argument("--model-identifier", metavar="ID", help="C identifier (default: file name)")
    p.add_argument("--rebuild", action="store_true",
                   help="also check that the sources rebuild with fmpy's CMake build")
    p.add_argument("--json", action="store_true", help="print a JSON summary on stdout")
    p.set_defaults(func=_run)
