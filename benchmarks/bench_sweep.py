"""Speed of the uncertainty propagation and of sweeps on Dask's local scheduler.

1. A 1000-draw Monte Carlo of a 10-node boom's 1 g and orbit modes (the three joints of the
   boom study, identified on the virtual rig, and seven tube segments), on 2 workers.
2. A time-response sweep of 200 points, each a simulation of at least 0.2 s, on 1 worker
   (in this process) and on 2 worker processes; prints the ratio.

Usage::

    python benchmarks/bench_sweep.py [--draws 1000] [--points 200] [--workers 2] [--repeats 2]

The machine may be shared: the script also prints the CPU time of this process and the
load average, so that a slow run can be told from a slow machine.
"""

from __future__ import annotations

import argparse
import functools
import os
import tempfile
import time
from pathlib import Path

from cases.boom import identify_joints
from joints.io.files import write_text
from structure.boomfile import load_boom
from structure.sweep.results import staged, write_results
from structure.sweep.run import dask_map, mapper, run_sweep
from structure.sweep.spec import load_sweep
from structure.uncertainty import monte_carlo
from structure.uncertainty.outputs import modal_outputs

LAYOUT10 = ("cubic", "tube", "friction", "tube", "friction_bumpers", "tube", "tube", "tube",
            "tube", "tube")


def boom10(folder: Path) -> Path:
    """A 10-node boom file with the boom study's joints (0.5 kg nodes, free base)."""
    lines = ["[boom]", 'base = "free"', "base_mass = 200.0", ""]
    for link in LAYOUT10:
        lines += ["[[boom.node]]", "mass = 0.5"]
        lines += (["k = 5.0e4", "c = 2.0"] if link == "tube" else [f'joint = "joints/{link}.json"'])
        lines.append("")
    lines += ["[gravity]", "g = 9.81", "offload = 0.0", ""]
    write_text(folder / "boom10.toml", "\n".join(lines))
    return folder / "boom10.toml"


def both_states(boom, n_modes: int = 2) -> dict[str, float]:
    """1 g and orbit modal outputs of one boom."""
    out = {f"earth.{k}": v for k, v in modal_outputs(boom, "earth", n_modes).items()}
    out.update({f"orbit.{k}": v for k, v in modal_outputs(boom, "orbit", n_modes).items()})
    return out


def _clock(fn):
    t, c = time.perf_counter(), time.process_time()
    res = fn()
    return res, time.perf_counter() - t, time.process_time() - c


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--draws", type=int, default=1000)
    ap.add_argument("--points", type=int, default=200)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--repeats", type=int, default=2, help="runs of the sweep per worker count")
    args = ap.parse_args()
    print(f"cpus {os.cpu_count()}, load average at start {os.getloadavg()[0]:.2f}")
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        identify_joints(folder, quick=True)
        boom = load_boom(boom10(folder))

        mc, wall, cpu = _clock(lambda: monte_carlo(both_states, boom, args.draws, seed=1,
                                                   mapper=mapper(workers=args.workers)))
        print(f"Monte Carlo, 10-node boom, 1 g and orbit modes: {args.draws} draws on "
              f"{args.workers} workers in {wall:.1f} s (target < 30 s; {len(mc.failures)} "
              f"failed; parent CPU {cpu:.1f} s); load {os.getloadavg()[0]:.2f}")
        one = functools.partial(both_states, boom)
        _, w1, c1 = _clock(lambda: [one() for _ in range(20)])
        print(f"  one draw in this process: {1e3 * w1 / 20:.0f} ms wall, {1e3 * c1 / 20:.0f} ms CPU "
              f"(1000 draws on 2 free cores would take about {1000 * c1 / 20 / 2:.0f} s)")

        # time responses: the boom study's 5-node boom driven by a sine on the tip
        from cases.boom import boom_toml

        write_text(folder / "boom.toml", boom_toml())
        sweep = "\n".join([
            "[sweep]", 'boom = "boom.toml"', 'state = "orbit"', "",
            "[sweep.analysis]", 'name = "simulate"', "t_end = 60.0", "output_interval = 0.001",
            'excitation = {kind = "sine", node = 5, amp = 2.0, freq = 8.0}', "",
            "[[sweep.parameter]]", 'name = "analysis.excitation.amp"',
            f"range = [0.5, 5.0, {args.points}]", ""])
        write_text(folder / "resp.toml", sweep)
        spec = load_sweep(folder / "resp.toml")
        from structure.sweep.analyses import evaluate
        from structure.sweep.grid import point_options

        opts = point_options(spec.options, {"analysis.excitation.amp": 2.0})
        _, t_point, _ = _clock(lambda: evaluate(spec.boom, "simulate", opts))  # also compiles
        _, t_point, c_point = _clock(lambda: evaluate(spec.boom, "simulate", opts))
        print(f"time-response point: {t_point:.3f} s wall, {c_point:.3f} s CPU each "
              "(target >= 0.2 s)")
        dask_map(abs, [1], workers=2)  # Dask's own imports, outside the timings
        runs: dict[int, float] = {}
        for n in [1, args.workers] * args.repeats:  # interleaved, the least of each kept
            outcomes, wall, _ = _clock(lambda n=n: run_sweep(spec, workers=n))
            runs[n] = min(wall, runs.get(n, wall))
            failed = sum(o.outputs is None for o in outcomes)
            print(f"  {args.points} points on {n} worker(s): {wall:.1f} s ({failed} failed); "
                  f"load {os.getloadavg()[0]:.2f}")
        with staged(folder / "out") as o:
            write_results(spec, outcomes, o, figures=False)
        print(f"  each point on 1 worker: {runs[1] / args.points:.3f} s on average "
              "(target >= 0.2 s)")
        print(f"speed-up with {args.workers} workers: {runs[1] / runs[args.workers]:.2f}x "
              "(target >= 1.7x)")
        ceiling = machine_ceiling(args.workers)
        print(f"  this machine's own ratio for {args.workers} pure-CPU processes against one: "
              f"{ceiling:.2f}x (the most any scheduler can reach here; a shared or "
              "oversubscribed host gives less than the worker count)")


def _spin(n: int) -> float:
    t = time.perf_counter()
    s = 0
    for i in range(n):
        s += i
    return time.perf_counter() - t


def machine_ceiling(workers: int, n: int = 10_000_000) -> float:
    """The throughput ratio of ``workers`` concurrent CPU-bound processes against one."""
    import multiprocessing

    ctx = multiprocessing.get_context("fork")
    one = min(_spin(n) for _ in range(2))
    with ctx.Pool(workers) as pool:
        many = max(pool.map(_spin, [n] * workers))
    return workers * one / many


if __name__ == "__main__":
    main()
