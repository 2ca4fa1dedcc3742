"""Benchmark of the exported FMU (a script, not a test): ``python benchmarks/bench_fmu.py``.

Prints, in one run, on one 10-joint nonlinear boom with table and surface joints, the time
of the same simulation (RK4 at the same fixed step, the same piecewise-linear load):

* the in-process compiled path (``structure.simulate.integrate``, the C core in one ctypes call):
  the baseline;
* the FMI 2.0 Co-Simulation FMU in fmpy's ``simulate_fmu`` (fmpy's loop, the load held at
  each communication point), at two communication steps (10 internal steps, and 1);
* the FMI 3.0 Co-Simulation FMU in fmpy's ``simulate_fmu``;
* the FMI 2.0 FMU in forcestate's master (``export.cosim``) with ramped inputs, which also
  reproduces the compiled path's numbers (the largest difference is printed);
* the FMI 2.0 Model Exchange FMU in fmpy with CVode (its events at every friction / contact
  edge), at a tolerance of 1e-8;

each as seconds and as a ratio to the baseline, and the export (compile) time.
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np

from export.cosim import FmuComponent, cosimulate
from export.package import export_fmu
from joints.laws.surface import Surface
from joints.laws.table import Table
from joints.laws.terms import Coulomb, Cubic, Deadband, Linear, QuadraticDamping
from structure.boom import Boom, Link
from structure.simulate.integrate import simulate
from structure.simulate.loads import Sampled

STEP = 1e-4      # [s] the fixed internal RK4 step of both paths
COMM = 1e-3      # [s] communication step / output interval (load knots)


def friction_table() -> Table:
    """A measured-style table: k d + c w + fc tanh(w / 0.02), 31 x 31 cells."""
    xc = np.linspace(-0.01, 0.01, 31)
    vc = np.linspace(-1.0, 1.0, 31)
    f = 1.5e4 * xc[:, None] + 2.0 * vc[None, :] + 4.0 * np.tanh(vc[None, :] / 0.02)
    return Table.from_cells(xc, vc, f, extrapolation="linear")


def boom_of(n: int = 10) -> Boom:
    """n joints: cubic, Coulomb (microslip), table, deadband, quadratic damping, repeated."""
    pattern = [
        Link(Surface((Linear(k=3.0e4, c=3.0), Cubic(k3=2.0e8)))),
        Link(Surface((Linear(k=2.0e4, c=1.0), Coulomb(fc=3.0, v_slip=0.02)))),
        Link(friction_table()),
        Link(Surface((Linear(k=1.0e4, c=2.0), Deadband(gap=5e-4, k=4.0e4, c=5.0)))),
        Link(Surface((Linear(k=2.5e4, c=1.0), QuadraticDamping(c2=20.0)))),
    ]
    return Boom(tuple(1.0 + 0.5 * ((j * 7) % 3) for j in range(n)),
                tuple(pattern[j % 5] for j in range(n)))


def load_of(n: int, t_end: float, seed: int = 7) -> Sampled:
    """Random forces on the tip, piecewise linear between knots COMM apart."""
    rng = np.random.default_rng(seed)
    t = np.arange(int(round(t_end / COMM)) + 1) * COMM
    return Sampled(t, rng.normal(0.0, 20.0, (t.size, 1)), (n,))


def best_of(fn, repeat: int) -> tuple[float, object]:
    best, out = np.inf, None
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t0)
    return best, out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--t-end", type=float, default=2.0, help="simulated time [s]")
    ap.add_argument("--repeat", type=int, default=3, help="best of this many runs")
    args = ap.parse_args()
    from fmpy import simulate_fmu

    n = 10
    boom = boom_of(n)
    load = load_of(n, args.t_end)
    tmp = Path(tempfile.mkdtemp(prefix="bench-fmu-"))
    fmus = {}
    t0 = time.perf_counter()
    for name, fmi, kind in (("cs2", 2, "cs"), ("cs3", 3, "cs"), ("me2", 2, "me")):
        fmus[name] = export_fmu(boom, tmp / f"{name}.fmu", fmi=fmi, kind=kind, step=STEP,
                                use_cache=False)
    t_export = time.perf_counter() - t0
    n_steps = int(round(args.t_end / STEP))
    sig = np.array([(float(t), float(f)) for t, f in zip(load.t, load.values[:, 0], strict=True)],
                   dtype=[("time", float), (f"force[{n}]", float)])
    outputs = [f"x[{n}]"]

    base, ref = best_of(lambda: simulate(boom, load, args.t_end, dt=STEP, output_interval=COMM,
                                         method="compiled", energy=False), args.repeat)
    rows = [("in-process compiled (structure.simulate.integrate)", base, "")]

    def fmpy_cs(name: str, interval: float):
        return simulate_fmu(str(fmus[name].path), stop_time=args.t_end, output_interval=interval,
                            input=sig, output=outputs)

    for name, interval, label in (("cs2", COMM, "FMI 2.0 CS in fmpy, H = 10 steps"),
                                  ("cs2", STEP, "FMI 2.0 CS in fmpy, H = 1 step"),
                                  ("cs3", COMM, "FMI 3.0 CS in fmpy, H = 10 steps")):
        sec, _ = best_of(lambda name=name, interval=interval: fmpy_cs(name, interval),
                         args.repeat)
        rows.append((label, sec, "input held over each H"))

    def master():
        return cosimulate([FmuComponent(fmus["cs2"].path, "b")], [], args.t_end, COMM, load=load,
                          load_target="b", ramp=True, record=[f"b.x[{n}]"])

    sec, res = best_of(master, args.repeat)
    diff = float(np.max(np.abs(res.values[:, 0] - ref.x[:, -1])) / np.max(np.abs(ref.x[:, -1])))
    rows.append(("FMI 2.0 CS in export.cosim, H = 10 steps, ramped", sec,
                 f"max rel. difference from compiled {diff:.1e}"))
    sec, _ = best_of(lambda: simulate_fmu(str(fmus["me2"].path), stop_time=args.t_end,
                                          output_interval=COMM, output=outputs,
                                          relative_tolerance=1e-8,
                                          start_values={f"x[{n}]": 1e-3}), 1)
    rows.append(("FMI 2.0 ME in fmpy, CVode rtol 1e-8 (free decay)", sec, "events at mode edges"))

    print(f"boom: {n} joints (cubic, Coulomb, table, deadband, quadratic), {args.t_end:g} s, "
          f"RK4 step {STEP:g} s ({n_steps} steps), load knots {COMM:g} s; best of {args.repeat}")
    print(f"export (compile + package) of 3 FMUs: {t_export:.2f} s")
    print(f"{'path':54s} {'time [s]':>9s} {'x baseline':>10s}  note")
    for label, sec, note in rows:
        print(f"{label:54s} {sec:9.4f} {sec / base:10.1f}  {note}")


if __name__ == "__main__":
    main()
