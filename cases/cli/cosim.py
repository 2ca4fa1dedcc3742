"""``forcestate cosim``: run a boom FMU through fmpy with a force history, write its response."""

from __future__ import annotations

import argparse
import json
import re
import sys
from pathlib import Path

from cases.cli.args import number
from joints.errors import InputError, NumericalError

EPILOG = """\
examples:
  forcestate cosim boom.fmu --t-end 1 -o free.csv
  forcestate cosim boom.fmu --input forces.csv --t-end 1 --step 1e-3 -o resp.csv --json
  forcestate cosim boom.fmu --input forces.csv --t-end 1 --set mass[2]=1.5 -o resp.csv

FORCES.csv: the file 'forcestate simulate --input' reads (a 't' column and 'force[i]' columns,
i = 1..N, and force[0] for a free base), linearly interpolated; it must cover 0..t_end.  The
FMU (Co-Simulation, FMI 2.0 or 3.0) is stepped by fmpy at the fixed communication step --step
(default: the FMU's default experiment step).  FMI 2.0: the force's slope over each step is
passed as an input derivative, so the FMU sees the same linear interpolation as 'forcestate
simulate' when the samples lie on the step grid (use --hold to hold it instead).  FMI 3.0
Co-Simulation has no input derivatives: the force is held over each step.

--set NAME=VALUE (repeatable) sets a parameter or an initial state before initialization,
e.g. --set link[1].linear.k=8000 --set x[3]=0.01.

A communication step is cut by the FMU into equal RK4 sub-steps no longer than its fixed
internal step; a step that needs more than 1e9 of them is refused (exit 2), as is a run whose
recorded values would need more than half the memory.  Long steps are passed to the FMU in
pieces of about 0.1 s of computing, so Ctrl-C stops the run within a second (exit 130);
nothing is written then.  -o must not name the FMU or the --input file (symbolic links
included).  An FMU without a shared library for this platform is refused with one line.

OUT.csv: the response CSV of 'forcestate simulate': t, [x[0], v[0] for a free base],
x[1..N], v[1..N], link_force[1..N] at the communication points, written atomically.
--json prints {"output", "fmu", "fmi", "step", "n_outputs", "t_end", "max_abs_x"}."""


def _settings(items: list[str] | None) -> dict[str, float]:
    out = {}
    for item in items or []:
        name, sep, value = item.partition("=")
        if not sep or not name.strip():
            raise InputError(f"--set {item!r}: expected NAME=VALUE")
        try:
            out[name.strip()] = float(value)
        except ValueError:
            raise InputError(f"--set {item!r}: value {value!r} is not a number") from None
    return out


def _columns(outputs: tuple[str, ...]) -> list[str]:
    """The response CSV columns the FMU provides, in the response file's order."""
    from structure.simulate.responsefile import columns

    nodes = [int(m.group(1)) for o in outputs if (m := re.fullmatch(r"x\[(\d+)\]", o))]
    n = max(nodes, default=0)
    cols = columns(n, free_base=0 in nodes)[1:]
    missing = [c for c in cols if c not in outputs]
    if not nodes or missing:
        raise InputError(f"the FMU is not a forcestate boom (outputs lack {missing[:3] or 'x[i]'})")
    return cols


def run(fmu: str | Path, t_end: float, step: float | None = None, forces: str | None = None,
        settings: dict[str, float] | None = None, hold: bool = False, progress=None):
    """Run a boom FMU with an optional FORCES.csv; returns ``(CosimResult, columns, fmi)``."""
    from export.cosim import FmuComponent, cosimulate
    from structure.simulate.loads import load_forces_csv

    comp = FmuComponent(fmu, "boom", parameters=settings)
    if step is None:
        de = comp.md.defaultExperiment
        if de is None or de.stepSize is None:
            raise InputError(f"{fmu}: the FMU gives no default step: pass --step")
        step = float(de.stepSize)
    if step > t_end * (1 + 1e-12):
        # fmpy would return the start point alone: a response with nothing in it
        raise InputError(f"communication step {step:g} s is longer than --t-end {t_end:g} s")
    comp.check_step(step)
    cols = _columns(comp.outputs)
    load = load_forces_csv(forces) if forces else None
    if load is not None:
        lo, hi = load.t_span
        if lo > 1e-12 * t_end or hi < t_end * (1 - 1e-12):
            raise InputError(f"{forces}: samples cover t in [{lo:g}, {hi:g}] s; the run needs "
                             f"[0, {t_end:g}] s")
    res = cosimulate([comp], [], t_end, step, load=load, load_target="boom", ramp=not hold,
                     record=[f"boom.{c}" for c in cols], progress=progress)
    return res, cols, comp.fmi


def _run(args: argparse.Namespace) -> int:
    import numpy as np

    from joints.io.files import atomic_open, refuse_clobber
    from structure.simulate import csvtext

    t_end = number("--t-end", args.t_end, positive=True)
    step = number("--step", args.step, positive=True)
    assert t_end is not None  # --t-end is required
    refuse_clobber({"FMU": args.fmu, "--input force file": args.input},
                   files={"-o": args.output})
    chatty = sys.stderr.isatty() and not args.json

    def progress(msg: str) -> None:
        if chatty:
            print(f"  .. {msg}", file=sys.stderr)

    res, cols, fmi = run(args.fmu, t_end, step, args.input, _settings(args.set), args.hold,
                         progress)
    if not res.success:
        raise NumericalError(res.message)
    with atomic_open(args.output, "wb") as fh:
        fh.write((",".join(["t", *cols]) + "\n").encode("utf-8"))
        csvtext.write_rows(fh, np.column_stack([res.t, res.values]))   # "%.17g", in C
    xcols = [i for i, c in enumerate(cols) if c.startswith("x[")]
    summary = {"output": str(args.output), "fmu": str(args.fmu), "fmi": fmi, "step": res.step,
               "n_outputs": int(res.t.size), "t_end": float(res.t[-1]),
               "max_abs_x": np.max(np.abs(res.values[:, xcols]), axis=0).tolist()}
    if args.json:
        print(json.dumps(summary, allow_nan=False))
    else:
        print(f"cosim: wrote {args.output} ({res.t.size} outputs to t = {res.t[-1]:g} s, "
              f"communication step {res.step:g} s, FMI {fmi}.0 through fmpy)")
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    """Add the ``cosim`` verb."""
    p = sub.add_parser("cosim", help="run a boom FMU through fmpy (fixed communication step)",
                       description="Co-simulate a boom FMU with a force history.", epilog=EPILOG,
                       formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("fmu", help="the boom FMU (Co-Simulation)")
    p.add_argument("--input", metavar="FORCES.csv", help="force history: t, force[i] columns")
    p.add_argument("--t-end", required=True, metavar="T", help="simulated time [s]")
    p.add_argument("--step", metavar="H", help="communication step [s] (default: the FMU's)")
    p.add_argument("--set", metavar="NAME=VALUE", action="append",
                   help="parameter or initial state before initialization (repeatable)")
    p.add_argument("--hold", action="store_true",
                   help="hold the force over each step instead of ramping it (FMI 2.0)")
    p.add_argument("-o", "--output", required=True, metavar="OUT.csv", help="response CSV")
    p.add_argument("--json", action="store_true", help="print a JSON summary on stdout")
    p.set_defaults(func=_run)
