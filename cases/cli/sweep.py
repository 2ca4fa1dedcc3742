"""``forcestate sweep``: a declarative parameter sweep (grid, list, Monte Carlo) run through Dask."""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

from cases.cli.args import number

EPILOG = """\
examples:
  forcestate sweep offload.toml -o out/offload
  forcestate sweep mc.toml -o out/mc --workers 2
  forcestate sweep big.toml -o out/big --scheduler tcp://10.0.0.5:8786

The sweep file names the boom, the analysis (modes | earth-orbit | simulate | frf) with its
options, the parameters to vary ([[sweep.parameter]]: a boom field such as gravity.offload,
node[2].mass, link[1].linear.k, or analysis.NAME; values = [...] or range = [start, stop,
count]) and optionally [sweep.monte_carlo] samples = N (joint parameters drawn from their
covariance, seeded by [sweep] seed).  Each point runs as an independent task: on Dask's
local scheduler by default (--workers processes, or threads with --threads), or on an
existing dask.distributed cluster given by --scheduler or $FORCESTATE_SCHEDULER.

DIR receives results.csv (tidy: point, [sample], one column per swept parameter, output,
value), results.parquet when pyarrow is installed, failures.csv (point, parameters,
message: a failed point does not stop the sweep), summary.json and sweep_*.png figures.
DIR is replaced only when the sweep completes; an interrupted sweep leaves nothing."""


def _workers(text: str | None) -> int | None:
    from joints.errors import InputError

    if text is None:
        return None
    try:
        n = int(text)
    except ValueError:
        raise InputError(f"--workers must be an integer >= 1, got {text!r}") from None
    if n < 1:
        raise InputError(f"--workers must be an integer >= 1, got {text!r}")
    return n


def _run(args: argparse.Namespace) -> int:
    from structure.sweep.results import staged, write_results
    from structure.sweep.run import connect, run_sweep, scheduler_address
    from structure.sweep.spec import load_sweep

    workers = _workers(args.workers)
    timeout = number("--timeout", args.timeout, positive=True, unit="s")
    spec = load_sweep(args.sweep)
    address = scheduler_address(args.scheduler)
    if address is not None and workers is not None:
        from joints.errors import InputError

        raise InputError("--workers is for the local scheduler; a cluster has its own workers")
    client = connect(address, timeout if timeout is not None else 10.0) if address else None
    chatty = sys.stderr.isatty() and not args.json
    t0 = time.perf_counter()
    try:
        outcomes = run_sweep(spec, client=client, workers=workers,
                             local="threads" if args.threads else "processes", progress=chatty)
    finally:
        if client is not None:
            client.close()
    elapsed = time.perf_counter() - t0
    where = address or ("this process" if workers == 1 else
                        f"local {'threads' if args.threads else 'processes'}")
    with staged(args.output) as tmp:
        summary = write_results(spec, outcomes, tmp, figures=not args.no_figures,
                                extra={"sweep_file": str(args.sweep), "scheduler": where,
                                       "elapsed": elapsed})
    summary["output"] = str(args.output)
    if args.json:
        print(json.dumps(summary, indent=2, allow_nan=False))
    else:
        n_eval = summary["evaluations"]
        draws = f" x {spec.samples} draws" if spec.samples else ""
        print(f"sweep: {spec.n_points} point(s){draws}, {n_eval} evaluation(s) of "
              f"{spec.analysis} on {where} in {elapsed:.3g} s; {summary['failed']} failed")
        print(f"  wrote {Path(args.output) / 'results.csv'} ({summary['rows']} rows), "
              f"failures.csv, summary.json" + (f" and {len(summary.get('figures', []))} figures"
                                                if not args.no_figures else ""))
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    """Add the ``sweep`` verb."""
    p = sub.add_parser("sweep", help="run a parameter sweep or Monte Carlo study through Dask",
                       description="Run every point of a sweep file (a grid of boom fields and "
                                   "analysis options, optionally with Monte Carlo draws of the "
                                   "joints) as independent tasks through Dask.",
                       epilog=EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("sweep", help="sweep file (TOML)")
    p.add_argument("-o", "--output", required=True, metavar="DIR", help="output folder")
    p.add_argument("--scheduler", metavar="ADDR",
                   help="address of a dask.distributed scheduler (default $FORCESTATE_SCHEDULER, "
                        "else Dask's local scheduler)")
    p.add_argument("--workers", metavar="N", help="local workers (default the CPU count)")
    p.add_argument("--threads", action="store_true",
                   help="local threads instead of processes")
    p.add_argument("--timeout", metavar="S", help="seconds to wait for the scheduler (default 10)")
    p.add_argument("--no-figures", action="store_true", help="write the tables only")
    p.add_argument("--json", action="store_true", help="print the summary as one JSON object")
    p.set_defaults(func=_run)
