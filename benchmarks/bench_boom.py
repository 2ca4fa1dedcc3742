"""Benchmark of the boom's time integration (a script, not a test): ``python benchmarks/bench_boom.py``.

Prints, in one run, on a 10-joint nonlinear boom with table and surface joints:

* the compiled path's time (C core, one ctypes call), the reference path's time (numpy),
* ``scipy.integrate.solve_ivp`` (LSODA) on a plainly written numpy right-hand side, with its
  tolerances tightened until it reaches the fixed-step run's accuracy, both measured against a
  fine reference (the compiled RK4 at a 64 times smaller step),
* the ratios, and the compiled path's time for 10, 100 and 1000 joints with the fitted growth
  exponent (least-squares slope of log time over log N).

Targets (issue 4): compiled >= 50 x faster than LSODA at equal accuracy; exponent <= 1.1.
The load is piecewise linear between knots 1 ms apart, so that the fixed-step run (whose step
divides 1 ms, the force linear across each step) and LSODA integrate the same problem.
"""

from __future__ import annotations

import argparse
import time

import numpy as np
from scipy.integrate import solve_ivp

from joints.laws.surface import Surface
from joints.laws.table import Table
from joints.laws.terms import Coulomb, Cubic, Deadband, Linear, QuadraticDamping
from structure.boom import Boom, Link
from structure.simulate.integrate import simulate
from structure.simulate.loads import Sampled

KNOT = 1e-3        # [s] load knots and output interval


def friction_table() -> Table:
    """A measured-style table: k d + c w + fc tanh(w / 0.02), 31 x 31 cells."""
    xc = np.linspace(-0.01, 0.01, 31)
    vc = np.linspace(-1.0, 1.0, 31)
    f = 1.5e4 * xc[:, None] + 2.0 * vc[None, :] + 4.0 * np.tanh(vc[None, :] / 0.02)
    return Table.from_cells(xc, vc, f, extrapolation="linear")


def boom_of(n: int) -> Boom:
    """n joints (n a multiple of 5): cubic, Coulomb (microslip), table, deadband, quadratic."""
    table = friction_table()
    pattern = [
        Link(Surface((Linear(k=3.0e4, c=3.0), Cubic(k3=2.0e8)))),
        Link(Surface((Linear(k=2.0e4, c=1.0), Coulomb(fc=3.0, v_slip=0.02)))),
        Link(table),
        Link(Surface((Linear(k=1.0e4, c=2.0), Deadband(gap=5e-4, k=4.0e4, c=5.0)))),
        Link(Surface((Linear(k=2.5e4, c=1.0), QuadraticDamping(c2=20.0)))),
    ]
    links = tuple(pattern[j % 5] for j in range(n))
    masses = tuple(1.0 + 0.5 * ((j * 7) % 3) for j in range(n))
    return Boom(masses, links)


def load_of(n: int, t_end: float, seed: int = 7) -> Sampled:
    """Random forces on the tip and the middle node, piecewise linear between 1 ms knots."""
    rng = np.random.default_rng(seed)
    t = np.arange(0.0, t_end + KNOT / 2, KNOT)
    tip = 20.0 * np.sin(2 * np.pi * 8.0 * t) + 5.0 * rng.standard_normal(t.size)
    mid = 5.0 * rng.standard_normal(t.size)
    return Sampled(t, np.column_stack([tip, mid]), (n, max(1, n // 2)))


def plain_rhs(boom: Boom, load: Sampled):
    """The right-hand side as a user would write it: numpy formulas per term type."""
    n = boom.n_nodes
    m = np.array(boom.masses)
    p = {name: np.zeros(n) for name in ("k", "c", "k3", "fc", "vs", "gap", "kc", "cc", "c2")}
    tables = []
    for j, link in enumerate(boom.links):
        if isinstance(link.law, Table):
            tables.append((j, link.law))
            continue
        for t in link.law.terms:
            if t.type == "linear":
                p["k"][j] += t.k
                p["c"][j] += t.c
            elif t.type == "cubic":
                p["k3"][j] += t.k3
            elif t.type == "coulomb":
                p["fc"][j], p["vs"][j] = t.fc, t.v_slip
            elif t.type == "deadband":
                p["gap"][j], p["kc"][j], p["cc"][j] = t.gap, t.k, t.c
            elif t.type == "quadratic_damping":
                p["c2"][j] += t.c2
    has_fc = p["fc"] > 0
    vs = np.where(p["vs"] > 0, p["vs"], 1.0)
    tj = np.array([j for j, _ in tables], dtype=int)
    law = tables[0][1] if tables else None   # every table link shares one law here
    driven = np.array(load.nodes) - 1

    def rhs(t: float, y: np.ndarray) -> np.ndarray:
        x, v = y[:n], y[n:]
        d = np.diff(x, prepend=0.0)
        w = np.diff(v, prepend=0.0)
        pen = np.where(d > p["gap"], d - p["gap"], np.where(d < -p["gap"], d + p["gap"], 0.0))
        f = (p["k"] * d + p["c"] * w + p["k3"] * d**3 + p["c2"] * w * np.abs(w)
             + p["kc"] * pen + p["cc"] * w * (np.abs(d) > p["gap"])
             + np.where(has_fc, p["fc"] * np.clip(w / vs, -1.0, 1.0), 0.0))
        if law is not None:
            f[tj] = law.force(d[tj], w[tj])
        fe = np.zeros(n)
        fe[driven] = [np.interp(t, load.t, load.values[:, c]) for c in range(driven.size)]
        net = fe - f
        net[:-1] += f[1:]
        return np.concatenate([v, net / m])

    return rhs


def error(x: np.ndarray, v: np.ndarray, ref) -> float:
    """Largest deviation of x and v from the reference, each relative to its range."""
    return max(np.max(np.abs(x - ref.x)) / np.max(np.abs(ref.x)),
               np.max(np.abs(v - ref.v)) / np.max(np.abs(ref.v)))


def best_time(fn, repeat: int) -> tuple[float, float, object]:
    """Best CPU time and best wall time [s] of ``repeat`` calls, and the last result.

    Everything timed here is single-threaded, so on an idle machine the two agree; on a
    shared one the CPU time leaves out the waits for a core, and the ratios use it.
    """
    out, cpu, wall = None, np.inf, np.inf
    for _ in range(repeat):
        t0, w0 = time.process_time(), time.perf_counter()
        out = fn()
        cpu = min(cpu, time.process_time() - t0)
        wall = min(wall, time.perf_counter() - w0)
    return cpu, wall, out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--t-end", type=float, default=1.0, help="simulated time [s]")
    ap.add_argument("--dt", type=float, default=2.5e-4, help="fixed step [s] (divides 1 ms)")
    ap.add_argument("--repeat", type=int, default=5, help="best of this many compiled runs")
    args = ap.parse_args()
    t_end, h = args.t_end, args.dt

    boom = boom_of(10)
    load = load_of(10, t_end)
    kw = dict(dt=h, output_interval=KNOT, energy=False)
    simulate(boom, load, KNOT, **kw)   # build/load the C core outside the timings
    fine = simulate(boom, load, t_end, dt=h / 64, output_interval=KNOT, energy=False)
    t_c, w_c, rc = best_time(lambda: simulate(boom, load, t_end, **kw), args.repeat)
    assert rc.method == "compiled" and rc.success, rc.message
    t_r, w_r, rr = best_time(lambda: simulate(boom, load, t_end, method="reference", **kw), 1)
    err_fixed = error(rc.x, rc.v, fine)
    print(f"10-joint boom (cubic, Coulomb with microslip, table, deadband, quadratic damping), "
          f"t_end = {t_end:g} s, step {h:g} s ({rc.n_steps} steps); times: CPU (wall)")
    print(f"  fixed-step RK4 error against the fine reference (h/64): {err_fixed:.3e}")
    print(f"  compiled path : {t_c * 1e3:10.2f} ms ({w_c * 1e3:.2f})")
    print(f"  reference path: {t_r * 1e3:10.2f} ms ({w_r * 1e3:.2f})   compiled is "
          f"{t_r / t_c:.0f} x faster; the paths differ by {error(rr.x, rr.v, rc):.1e}")

    rhs = plain_rhs(boom, load)
    y0 = np.zeros(2 * boom.n_nodes)
    t_eval = fine.t
    scale = np.concatenate([np.full(boom.n_nodes, np.max(np.abs(fine.x))),
                            np.full(boom.n_nodes, np.max(np.abs(fine.v)))])
    chosen = None
    for rtol in (1e-3, 1e-4, 1e-5, 1e-6, 1e-7, 1e-8, 1e-9, 1e-10):
        t_l, w_l, sol = best_time(lambda rtol=rtol: solve_ivp(
            rhs, (0.0, t_eval[-1]), y0, method="LSODA", t_eval=t_eval, rtol=rtol,
            atol=rtol * scale), 1)
        if not sol.success:
            print(f"  LSODA rtol={rtol:.0e}: failed ({sol.message})")
            continue
        e = error(sol.y[:boom.n_nodes].T, sol.y[boom.n_nodes:].T, fine)
        print(f"  LSODA rtol={rtol:.0e}, atol=rtol*range: error {e:.3e}, {t_l * 1e3:9.1f} ms "
              f"({w_l * 1e3:.1f}), {sol.nfev} evaluations")
        if e <= err_fixed:
            chosen = (rtol, t_l, w_l, e)
            break
    if chosen is None:
        print("  LSODA did not reach the fixed-step accuracy at rtol >= 1e-10")
    else:
        rtol, t_l, w_l, e = chosen
        print(f"  => at equal accuracy LSODA takes {t_l * 1e3:.1f} ms: the compiled path is "
              f"{t_l / t_c:.0f} x faster (wall: {w_l / w_c:.0f} x; target >= 50), the "
              f"reference path {t_l / t_r:.1f} x")

    print("compiled path against the number of joints (same load shape, same steps):")
    sizes, times, walls = [10, 100, 1000], [], []
    for n in sizes:
        b, ld = boom_of(n), load_of(n, t_end)
        simulate(b, ld, KNOT, **kw)
        t_n, w_n, r = best_time(lambda b=b, ld=ld: simulate(b, ld, t_end, **kw), args.repeat)
        assert r.success, r.message
        times.append(t_n)
        walls.append(w_n)
        print(f"  N = {n:5d}: {t_n * 1e3:10.2f} ms ({w_n * 1e3:.2f})  "
              f"{t_n / r.n_steps / n * 1e9:6.1f} ns per link and step")
    slope = np.polyfit(np.log(sizes), np.log(times), 1)[0]
    slope_w = np.polyfit(np.log(sizes), np.log(walls), 1)[0]
    print(f"  fitted growth exponent (time ~ N^p): p = {slope:.3f} on CPU time, {slope_w:.3f} on "
          f"wall time (target <= 1.1)")


if __name__ == "__main__":
    main()
