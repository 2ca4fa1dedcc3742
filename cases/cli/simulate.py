"""``forcestate simulate``: time response of a boom file under a force history or excitation."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from cases.cli.args import number
from joints.errors import InputError, NumericalError

EPILOG = """\
examples:
  forcestate simulate boom.toml --excitation sine:node=3,amp=10,freq=5 --t-end 2 -o resp.csv
  forcestate simulate boom.toml --input forces.csv --t-end 1 --output-interval 1e-3 -o r.csv
  forcestate simulate boom.toml --state earth --excitation impulse:node=4,area=0.2,t0=0.01,width=0.002 \\
      --excitation random:node=2,rms=1,fmax=200,seed=1 --t-end 0.5 -o r.csv --plot figs --json

FORCES.csv: a 't' column and 'force[i]' columns (i = 1..N, 1 next to the base; force[0] on a
free base) for the driven nodes, linearly interpolated between samples; it must cover 0..t_end
(half a sample beyond its last time holds the last sample).  A single-joint record (t, force,
x, v, a) drives node 1 with its force; --t-end defaults to the last time of --input, and
--start-from-input starts from its first sample of x, v (a boom record: x[i], v[i]).
The step lands exactly on every output time: h = interval / ceil(interval / h_max), the
interval being t_end itself without --output-interval.

--excitation SPEC (repeatable; forces add), parameters in SI units:
  sine:node=I,amp=N,freq=HZ[,phase=RAD]           amp sin(2 pi freq t + phase)
  sweep:node=I,amp=N,f0=HZ,f1=HZ[,duration=S]     linear chirp f0 -> f1 over duration (default
                                                  t_end), zero after
  impulse:node=I,area=NS,t0=S,width=S             half-sine pulse of impulse area [N s]
  random:node=I,rms=N,fmax=HZ,seed=K[,duration=S] Gaussian samples every 1/(2 fmax) s, linearly
                                                  interpolated, seeded (same seed: same history)

--state orbit (default): no gravity, from rest.  --state earth: the boom file's gravity acting,
from the 1 g equilibrium (a free base is held by a soft fixture carrying the weight).
Scheme: fixed-step classical RK4 (the C core, or numpy with --method reference), the force
linear across each step; --dt defaults to a step from the boom's stiffness and the load's
time scale, lowered to divide --output-interval (default: the step).  --rtol halves the step
until a Richardson estimate of the relative error meets it.

RESPONSE.csv: t, [x[0], v[0] for a free base], x[1..N], v[1..N], link_force[1..N] at the
output interval, written atomically.  --json prints {"output", "success", "method", "dt",
"n_steps", "n_outputs", "t_end", "max_abs_x", "max_abs_link_force", "energy": {..}}."""


def _floats(flag: str, text: str | None) -> list[float] | None:
    """``"0.001,0,0.002"`` -> a list of finite numbers [SI units]."""
    if text is None:
        return None
    vals = []
    for item in text.split(","):
        v = number(flag, item.strip())
        assert v is not None
        vals.append(v)
    return vals


def _start_state(path: str) -> tuple[list[float], list[float]]:
    """x0, v0 from the first sample of a record (single joint: node 1; boom: every node)."""
    from joints.io.recordio import load_boom_record, load_record
    from joints.measure.channels import complete

    p = Path(path)
    try:
        rec = load_record(p)
        if rec.x is None or rec.v is None:
            rec = complete(rec)
        assert rec.x is not None and rec.v is not None  # complete() derives both
        return [float(rec.x[0])], [float(rec.v[0])]
    except InputError as first:
        try:
            brec = load_boom_record(p)
        except InputError:
            raise first from None
        if brec.x is None:
            raise InputError(f"{p}: --start-from-input needs x[i] columns") from None
        v = brec.v[0] if brec.v is not None else [0.0] * brec.n_nodes
        return [float(a) for a in brec.x[0]], [float(a) for a in v]


PLOTS = ("displacements.png", "link_forces.png", "energy.png")


def _run(args: argparse.Namespace) -> int:
    from joints.io.files import Staging, check_input_file, refuse_clobber
    from structure.boomfile import read_boom
    from structure.simulate import loads as excitation
    from structure.simulate.integrate import simulate
    from structure.simulate.responsefile import write_response

    # every argument is checked before any work; every output written at the end
    t_end = number("--t-end", args.t_end, positive=True)
    dt = number("--dt", args.dt, positive=True)
    oi = number("--output-interval", args.output_interval, positive=True)
    rtol = number("--rtol", args.rtol, positive=True)
    x0 = _floats("--x0", args.x0)
    v0 = _floats("--v0", args.v0)
    if args.start_from_input and not args.input:
        raise InputError("--start-from-input needs --input (a record with x, v columns)")
    if args.start_from_input and (x0 is not None or v0 is not None):
        raise InputError("give --x0/--v0 or --start-from-input, not both")
    if t_end is None and not args.input:
        raise InputError("--t-end is required without --input (whose last time is the default)")
    check_input_file(args.boom, "boom file")
    if args.input:
        check_input_file(args.input, "forces file")
    boom, note = read_boom(args.boom)
    inputs = {"boom file": args.boom, "forces file": args.input}
    inputs.update({f"joint file of link {j}": lk.source for j, lk in enumerate(boom.links, 1)
                   if lk.source not in ("inline", "<memory>")})
    refuse_clobber(inputs, {"-o": args.output},
                   {"--plot": (args.plot, lambda rel: rel in PLOTS)})
    if args.plot is not None and Path(args.plot).exists() and not Path(args.plot).is_dir():
        raise InputError(f"--plot {args.plot}: exists and is not a folder")
    if Path(args.output).is_dir():
        raise InputError(f"-o {args.output}: is a folder; give the response CSV's file name")
    if args.plot is not None and Path(args.plot).resolve() == Path(args.output).resolve():
        raise InputError("-o and --plot name the same path")
    load: excitation.Load | None
    if args.input:
        load = excitation.load_forces_csv(args.input)
        if t_end is None:
            t_end = load.t_span[1]
        if args.start_from_input:
            x0, v0 = _start_state(args.input)
    else:
        load = excitation.combine([excitation.parse(s, t_end) for s in args.excitation or []])
    assert t_end is not None
    chatty = sys.stderr.isatty() and not args.json
    if chatty:
        print(f"  .. simulating {boom.n_nodes} nodes to t = {t_end:g} s", file=sys.stderr)
    from cases.cli._progress import bar

    with bar("simulate", enabled=not args.json) as progress:
        r = simulate(boom, load, t_end, state=args.state, x0=x0, v0=v0, dt=dt,
                     output_interval=oi, method=args.method, rtol=rtol, progress=progress)
    if not r.success:
        raise NumericalError(r.message)
    with Staging() as st:
        write_response(st.file(args.output), r)
        if args.plot:
            _plots(r, st.folder(args.plot))
    if note and not args.json:
        print(note, file=sys.stderr)
    summary = {"output": str(args.output), **r.summary()}
    if args.json:
        print(json.dumps(summary, allow_nan=False))
    else:
        e = r.energy.summary() if r.energy is not None else {}
        print(f"simulate: wrote {args.output} ({r.t.size} outputs to t = {r.t[-1]:.10g} s, "
              f"dt = {r.dt:.4g} s, {r.method} path, {r.n_steps} steps)")
        if e:
            print(f"  energy [J]: work in {e['work_external'] + e['work_gravity']:.6g} = kinetic "
                  f"{e['kinetic_change']:.6g} + stored {e['stored']:.6g} + dissipated "
                  f"{e['dissipated']:.6g} + tables {e['unsplit']:.6g} (closure {e['closure']:.2e})")
        if r.message != "ok":
            print(f"  note: {r.message.removeprefix('ok; ')}")
    return 0


def _plots(r, folder: Path) -> None:
    from matplotlib.figure import Figure

    from joints.io.files import atomic_open
    from structure.plots.response import plot_displacements, plot_energy, plot_link_forces

    folder.mkdir(parents=True, exist_ok=True)
    for name, fn in (("displacements", plot_displacements), ("link_forces", plot_link_forces),
                     ("energy", plot_energy)):
        if name == "energy" and r.energy is None:
            continue
        fig = Figure(figsize=(7.5, 4.0), layout="constrained")
        fn(r, fig.add_subplot())
        with atomic_open(folder / f"{name}.png", "wb") as fh:
            fig.savefig(fh, format="png", dpi=120)


def register(sub: argparse._SubParsersAction) -> None:
    """Add the ``simulate`` verb."""
    p = sub.add_parser("simulate", help="time response of a boom (fixed-step RK4, compiled)",
                       description="Integrate the nonlinear boom under a force history.",
                       epilog=EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("boom", help="boom file (TOML)")
    src = p.add_mutually_exclusive_group()
    src.add_argument("--input", metavar="FORCES.csv",
                     help="force history: t, force[i] columns (or a single-joint record's "
                          "force column, on node 1)")
    src.add_argument("--excitation", metavar="SPEC", action="append",
                     help="built-in excitation (repeatable), see below")
    p.add_argument("--t-end", metavar="T",
                   help="simulated time [s] (default with --input: its last time)")
    p.add_argument("--x0", metavar="X1,X2,..",
                   help="initial displacements [m], one per node (base first for a free base)")
    p.add_argument("--v0", metavar="V1,V2,..", help="initial velocities [m/s], as --x0")
    p.add_argument("--start-from-input", action="store_true",
                   help="start from the first sample (x, v) of the --input record")
    p.add_argument("--state", choices=("orbit", "earth"), default="orbit",
                   help="orbit (default, no gravity, from rest) or earth (1 g equilibrium)")
    p.add_argument("--output-interval", metavar="DT", help="output interval [s] (default: step)")
    p.add_argument("--dt", metavar="H", help="RK4 step [s] (default: from the boom and load)")
    p.add_argument("--rtol", metavar="R", help="requested relative error (halves the step)")
    p.add_argument("--method", choices=("compiled", "reference"), default="compiled",
                   help="compiled C core (default; falls back when no compiler) or reference")
    p.add_argument("-o", "--output", required=True, metavar="RESPONSE.csv",
                   help="response CSV to write")
    p.add_argument("--plot", metavar="DIR", help="write displacement, link force, energy PNGs")
    p.add_argument("--json", action="store_true", help="print a JSON summary on stdout")
    p.set_defaults(func=_run)
