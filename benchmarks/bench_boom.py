"""Benchmark of the boom's time integration (a script, not a test): ``python benchmarks/bench_boom.py``.

Default: ``simulate`` against the limit and against what a Python user would write, on a
chain of N links, each linear + cubic + regularised Coulomb (microslip), fixed base, a sine
on the tip and one on the middle node, t_end = 5 s at h = 5e-4 s, an output every 5 ms, for
N = 3, 10, 100, 1000.  Printed from one run, each time the minimum over repeats (CPU time;
the contenders interleaved, one call of each per round):

* ``simulate`` (compiled, default settings: energy balance on), the whole call,
* its core alone (``compiled.run`` on a built model, energy on),
* the limit: ``benchmarks/boom_limit.c``, the plainest fused-loop C of the same chain (one
  loop over the links per RK4 stage, no checks, no dispatch, no energy), compiled by the
  product's toolchain with the core's own flags (``compiled.CFLAGS``) and called by ctypes,
* a numba ``@njit`` RK4 of the same chain, when numba is installed (``pip install numba``,
  or the ``bench`` extra),
* their ratios, and whether the final states are bit-identical;

then the whole ``forcestate simulate`` command at N = 1000 (start-up and CSV writing
included) against the limit as a program (integration and the same CSV by ``fprintf`` at
``%.17g``; the product formats its numbers by its own C formatter, the same text), and the
cold compile time of the core (a fresh cache) beside the warm timings.

``--vs-lsoda``: the compiled and reference paths against ``solve_ivp`` (LSODA) at equal
accuracy on a 10-joint boom with table and surface joints, and the growth exponent in N.

``--instructions``: the core's ``fs_run`` (with and without the energy balance) and the
limit's ``limit_run`` as programs of their own (the same chain, load and step, built with
the core's flags), counted by valgrind's callgrind (instructions executed inside those two
functions only): a measure that a shared, noisy host does not disturb, with the final states
compared bit for bit.  Needs valgrind.
"""

from __future__ import annotations

import argparse
import ctypes
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from scipy.integrate import solve_ivp

from joints.laws.surface import Surface
from joints.laws.table import Table
from joints.laws.terms import Coulomb, Cubic, Deadband, Linear, QuadraticDamping
from structure.boom import Boom, Link
from structure.native import core_sources, toolchain
from structure.simulate import compiled
from structure.simulate.integrate import _plan, simulate
from structure.simulate.loads import Sampled, Sine, combine
from structure.simulate.pack import pack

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


def lsoda_main(args: argparse.Namespace) -> None:
    """The compiled and reference paths against LSODA at equal accuracy, and the growth in N."""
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


# -- the limit ----------------------------------------------------------------------------
LIMIT_C = Path(__file__).with_name("boom_limit.c")
CHAIN = dict(k=2.0e4, c=2.0, k3=1.0e8, fc=3.0, v_slip=0.02)   # every link of the chain
T_END, H, OUT = 5.0, 5e-4, 5e-3                                 # [s]
_D = ctypes.POINTER(ctypes.c_double)


def chain_of(n: int) -> Boom:
    """n links, each linear + cubic + regularised Coulomb; masses 1, 1.5, 2 kg in turn."""
    law = Surface((Linear(k=CHAIN["k"], c=CHAIN["c"]), Cubic(k3=CHAIN["k3"]),
                   Coulomb(fc=CHAIN["fc"], v_slip=CHAIN["v_slip"])))
    return Boom(tuple(1.0 + 0.5 * ((j * 7) % 3) for j in range(n)), tuple(Link(law) for _ in range(n)))


def chain_load(n: int):
    """20 N at 8 Hz on the tip, 5 N at 13 Hz on the middle node (both when n >= 2)."""
    tip = Sine(node=n, amp=20.0, freq=8.0)
    return combine([tip] + ([Sine(node=n // 2, amp=5.0, freq=13.0)] if n >= 2 and n // 2 != n
                            else []))


def limit_lib() -> ctypes.CDLL:
    """``boom_limit.c`` built by the product's toolchain (cached like the core)."""
    path = toolchain.build_library({LIMIT_C.name: LIMIT_C.read_bytes()}, LIMIT_C.name,
                                   "bench_limit", None, compiled.CFLAGS)
    lib = ctypes.CDLL(str(path))
    lib.limit_run.restype = None
    lib.limit_run.argtypes = [ctypes.c_int, *[_D] * 6, ctypes.c_double, ctypes.c_long,
                              ctypes.c_int, ctypes.POINTER(ctypes.c_int), _D, ctypes.c_long,
                              _D, _D]
    return lib


def _p(a: np.ndarray) -> ctypes._Pointer:
    return a.ctypes.data_as(_D)


def limit_runner(lib: ctypes.CDLL, boom: Boom, plan) -> tuple:
    """A call of the limit on the plan's forces; returns (call, output buffer)."""
    n = boom.n_nodes
    m = np.array(boom.masses)
    par = [np.full(n, CHAIN[name]) for name in ("k", "c", "k3", "fc", "v_slip")]
    drv = np.ascontiguousarray(plan.driven, dtype=np.intc)
    fd = np.ascontiguousarray(plan.f_drv)
    out = np.zeros((plan.n_steps // plan.out_every + 1, 2 * n))

    def call() -> np.ndarray:
        y = plan.state0.copy()
        lib.limit_run(n, _p(m), *map(_p, par), plan.h, plan.n_steps, drv.size,
                      drv.ctypes.data_as(ctypes.POINTER(ctypes.c_int)), _p(fd), plan.out_every,
                      _p(y), _p(out))
        return out

    return call


def numba_runner(boom: Boom, plan):
    """A numba ``@njit`` RK4 of the chain, as a Python user would write it; None without numba."""
    try:
        import numba
    except ImportError:
        return None

    @numba.njit
    def rhs(y, fe, m, k, c, k3, fc, vs, dy):
        n = m.size
        f = np.empty(n)
        for j in range(n):
            d = y[j] - (y[j - 1] if j > 0 else 0.0)
            w = y[n + j] - (y[n + j - 1] if j > 0 else 0.0)
            r = min(1.0, max(-1.0, w / vs[j]))
            f[j] = k[j] * d + c[j] * w + k3[j] * (d * d * d) + fc[j] * r
        for i in range(n):
            a = fe[i] - f[i]
            if i + 1 < n:
                a += f[i + 1]
            dy[i] = y[n + i]
            dy[n + i] = a / m[i]

    @numba.njit
    def run(y, m, k, c, k3, fc, vs, h, n_steps, drv, fdrv, out_every, out):
        n = m.size
        fe0, fe1, fem = np.zeros(n), np.zeros(n), np.zeros(n)
        dy, acc, yt = np.empty(2 * n), np.empty(2 * n), np.empty(2 * n)
        out[0] = y
        for s in range(n_steps):
            for i in range(drv.size):
                fe0[drv[i]], fe1[drv[i]] = fdrv[s, i], fdrv[s + 1, i]
                fem[drv[i]] = 0.5 * (fe0[drv[i]] + fe1[drv[i]])
            rhs(y, fe0, m, k, c, k3, fc, vs, dy)
            acc[:] = y + (h / 6.0) * dy
            yt[:] = y + (0.5 * h) * dy
            rhs(yt, fem, m, k, c, k3, fc, vs, dy)
            acc += (h / 3.0) * dy
            yt[:] = y + (0.5 * h) * dy
            rhs(yt, fem, m, k, c, k3, fc, vs, dy)
            acc += (h / 3.0) * dy
            yt[:] = y + h * dy
            rhs(yt, fe1, m, k, c, k3, fc, vs, dy)
            acc += (h / 6.0) * dy
            y[:] = acc
            if (s + 1) % out_every == 0:
                out[(s + 1) // out_every] = y
        return out

    n = boom.n_nodes
    m = np.array(boom.masses)
    par = [np.full(n, CHAIN[name]) for name in ("k", "c", "k3", "fc", "v_slip")]
    drv = np.ascontiguousarray(plan.driven, dtype=np.int64)
    fd = np.ascontiguousarray(plan.f_drv)
    out = np.zeros((plan.n_steps // plan.out_every + 1, 2 * n))

    def call() -> np.ndarray:
        return run(plan.state0.copy(), m, *par, plan.h, plan.n_steps, drv, fd, plan.out_every, out)

    call()  # compile outside the timings
    return call


def cold_compile_seconds() -> float:
    """Wall time of building the core into a fresh cache [s]."""
    old = os.environ.get("FORCESTATE_CACHE")
    with tempfile.TemporaryDirectory() as tmp:
        os.environ["FORCESTATE_CACHE"] = tmp
        try:
            t0 = time.perf_counter()
            toolchain.build_library(core_sources(), "boom_core.c", "boom_core", None,
                                    compiled.CFLAGS)
            return time.perf_counter() - t0
        finally:
            if old is None:
                del os.environ["FORCESTATE_CACHE"]
            else:
                os.environ["FORCESTATE_CACHE"] = old


LIMIT_MAIN = r"""
#include <stdio.h>
#include <stdlib.h>
#include <math.h>
void limit_run(int n, const double *mass, const double *k, const double *c, const double *k3,
               const double *fc, const double *vs, double h, long n_steps, int n_drv,
               const int *drv, const double *f_drv, long out_every, double *y, double *out);
/* the limit as a program: the chain and load of bench_boom.py, the response CSV written */
int main(int argc, char **argv)
{
    const int n = atoi(argv[1]);
    const double h = atof(argv[2]), t_end = atof(argv[3]), dt_out = atof(argv[4]);
    const long every = lround(dt_out / h), n_out = lround(t_end / dt_out), n_steps = n_out * every;
    const double pi = 3.14159265358979323846;
    double *m = malloc(sizeof(double) * n), *p = malloc(sizeof(double) * 5 * n);
    double *fd = malloc(sizeof(double) * 2 * (n_steps + 1)), *y = calloc(2 * n, sizeof(double));
    double *out = malloc(sizeof(double) * 2 * n * (n_out + 1)), *f = malloc(sizeof(double) * n);
    int drv[2] = {n - 1, n / 2 - 1}, nd = n >= 2 ? 2 : 1, i, j;
    long s;
    FILE *fh = fopen(argv[5], "w");
    for (j = 0; j < n; ++j) {
        m[j] = 1.0 + 0.5 * ((j * 7) % 3);
        p[j] = K; p[n + j] = C; p[2 * n + j] = K3; p[3 * n + j] = FC; p[4 * n + j] = VS;
    }
    for (s = 0; s <= n_steps; ++s) {
        fd[s * nd] = 20.0 * sin(2 * pi * 8.0 * (s * h));
        if (nd == 2) fd[s * nd + 1] = 5.0 * sin(2 * pi * 13.0 * (s * h));
    }
    limit_run(n, m, p, p + n, p + 2 * n, p + 3 * n, p + 4 * n, h, n_steps, nd, drv, fd, every, y,
              out);
    fprintf(fh, "t");
    for (i = 1; i <= n; ++i) fprintf(fh, ",x[%d]", i);
    for (i = 1; i <= n; ++i) fprintf(fh, ",v[%d]", i);
    for (i = 1; i <= n; ++i) fprintf(fh, ",link_force[%d]", i);
    fprintf(fh, "\n");
    for (s = 0; s <= n_out; ++s) {
        const double *x = out + s * 2 * n, *v = x + n;
        for (j = 0; j < n; ++j) {
            const double d = x[j] - (j ? x[j - 1] : 0.0), w = v[j] - (j ? v[j - 1] : 0.0);
            double r = w / VS;
            r = r > 1.0 ? 1.0 : (r < -1.0 ? -1.0 : r);
            f[j] = K * d + C * w + K3 * (d * d * d) + FC * r;
        }
        fprintf(fh, "%.17g", s * every * h);
        for (j = 0; j < 2 * n; ++j) fprintf(fh, ",%.17g", x[j]);
        for (j = 0; j < n; ++j) fprintf(fh, ",%.17g", f[j]);
        fprintf(fh, "\n");
    }
    return fclose(fh) != 0;
}
"""


def _chain_defines() -> list[str]:
    """The chain's parameters and step as C macros (K, C, K3, FC, VS, H)."""
    return [f"-D{k.upper()}={v!r}" for k, v in (("k", CHAIN["k"]), ("c", CHAIN["c"]),
                                                 ("k3", CHAIN["k3"]), ("fc", CHAIN["fc"]),
                                                 ("vs", CHAIN["v_slip"]), ("h", H))]


def limit_program(folder: Path) -> Path:
    """``boom_limit.c`` with a ``main`` that writes the response CSV, built by the toolchain."""
    cc = toolchain.find_compiler()
    if not cc:
        raise toolchain.BuildError("no C compiler found")
    main = folder / "limit_main.c"
    main.write_text(LIMIT_MAIN)
    exe = folder / "boom_limit"
    flags = [f for f in compiled.CFLAGS if f != "-shared"]
    cmd = [cc, *flags, *_chain_defines(), "-o", str(exe), str(main), str(LIMIT_C),
           *toolchain.LIBS]
    subprocess.run(cmd, check=True, capture_output=True)
    return exe


def boom_toml(n: int) -> str:
    """The chain as a boom file."""
    c = CHAIN
    term = (f'terms = [{{type = "linear", k = {c["k"]!r}, c = {c["c"]!r}}}, {{type = "cubic", '
            f'k3 = {c["k3"]!r}}}, {{type = "coulomb", fc = {c["fc"]!r}, v_slip = {c["v_slip"]!r}}}]')
    nodes = "".join(f"[[boom.node]]\nmass = {1.0 + 0.5 * ((j * 7) % 3)!r}\n{term}\n\n"
                    for j in range(n))
    return '[boom]\nbase = "fixed"\n\n' + nodes


def cli_main(n: int, repeat: int) -> None:
    """The whole command against the limit program, both writing the response CSV."""
    with tempfile.TemporaryDirectory() as tmp:
        d = Path(tmp)
        (d / "boom.toml").write_text(boom_toml(n))
        exe = limit_program(d)
        exc = [f"--excitation=sine:node={n},amp=20,freq=8"]
        if n >= 2:
            exc.append(f"--excitation=sine:node={n // 2},amp=5,freq=13")
        cmd = [sys.executable, "-m", "cases.cli", "simulate", str(d / "boom.toml"), *exc,
               "--t-end", repr(T_END), "--dt", repr(H), "--output-interval", repr(OUT),
               "-o", str(d / "product.csv")]
        env = {**os.environ, "PYTHONPATH": str(Path(__file__).resolve().parents[1])}
        lim = [str(exe), str(n), repr(H), repr(T_END), repr(OUT), str(d / "limit.csv")]

        def child_cpu(argv: list[str], **kw) -> tuple[float, float]:
            r0 = os.times()
            w0 = time.perf_counter()
            subprocess.run(argv, check=True, capture_output=True, **kw)
            r1 = os.times()
            return (r1.children_user + r1.children_system - r0.children_user
                    - r0.children_system), time.perf_counter() - w0

        t_p = min(child_cpu(cmd, env=env) for _ in range(repeat))
        t_l = min(child_cpu(lim) for _ in range(repeat))
        a = np.loadtxt(d / "product.csv", delimiter=",", skiprows=1)
        b = np.loadtxt(d / "limit.csv", delimiter=",", skiprows=1)
        same = a.shape == b.shape and np.array_equal(a, b)
        diff = float(np.max(np.abs(a - b))) if a.shape == b.shape else float("nan")
        size = (d / "product.csv").stat().st_size / 1e6
    print(f"whole command at N = {n} ({T_END:g} s, h = {H:g} s, outputs every {OUT * 1e3:g} ms, "
          f"{size:.0f} MB CSV): CPU (wall)")
    print(f"  forcestate simulate : {t_p[0]:8.3f} s ({t_p[1]:.3f})")
    print(f"  limit program       : {t_l[0]:8.3f} s ({t_l[1]:.3f})")
    print(f"  ratio               : {t_p[0] / t_l[0]:8.2f} x (wall {t_p[1] / t_l[1]:.2f} x); "
          f"CSV files {'identical' if same else f'differ by up to {diff:.3g}'}")


def limit_main(args: argparse.Namespace) -> None:
    """simulate, its core, the limit and numba for each N; ratios from one run."""
    lib = limit_lib()
    sizes = [int(s) for s in args.sizes.split(",")]
    print(f"chain: every link linear + cubic + regularised Coulomb, fixed base, t_end = {T_END:g} s, "
          f"h = {H:g} s, outputs every {OUT * 1e3:g} ms; CPU times, min of {args.repeat}")
    print("core: compiled.run on a built model, with the energy balance (e) and without (0)")
    print(f"{'N':>6} {'simulate':>10} {'core e':>10} {'core 0':>10} {'limit':>10} {'numba':>10} "
          f"{'sim/limit':>10} {'e/limit':>8} {'0/limit':>8} {'sim/numba':>10} {'0/numba':>8}"
          "  identical (sim=limit, =numba)")
    for n in sizes:
        boom, load = chain_of(n), chain_load(n)
        kw = dict(dt=H, output_interval=OUT)
        simulate(boom, load, 2 * OUT, **kw)   # load the core outside the timings
        plan = _plan(boom, load, T_END, "orbit", None, None, H, OUT)
        model = compiled.CModel(pack(boom))

        def core(energy: bool, model=model, plan=plan):
            return compiled.run(model, plan.h, plan.n_steps, plan.driven, plan.f_drv,
                                plan.out_every, plan.state0, energy=energy)

        nb = numba_runner(boom, plan)
        runs = {"sim": lambda b=boom, ld=load: simulate(b, ld, T_END, dt=H, output_interval=OUT),
                "e": lambda: core(True), "0": lambda: core(False),
                "limit": limit_runner(lib, boom, plan)}
        if nb is not None:
            runs["numba"] = nb
        # interleaved: each round runs every contender once, so that a host whose speed
        # drifts over seconds slows them alike; the least of each over the rounds
        t = {k: np.inf for k in runs}
        last: dict[str, object] = {}
        for _ in range(args.repeat):
            for k, fn in runs.items():
                c, _, last[k] = best_time(fn, 1)
                t[k] = min(t[k], c)
        r = last["sim"]
        assert r.success and r.method == "compiled", r.message
        t_s, t_c, t_0, t_l = t["sim"], t["e"], t["0"], t["limit"]
        out_l = last["limit"]
        t_n, out_n = t.get("numba", np.nan), last.get("numba")
        final = np.concatenate([r.x[-1], r.v[-1]])
        same_l = np.array_equal(final, out_l[-1])
        same_n = "-" if out_n is None else str(np.array_equal(final, out_n[-1]))
        print(f"{n:6d} {t_s * 1e3:8.2f}ms {t_c * 1e3:8.2f}ms {t_0 * 1e3:8.2f}ms "
              f"{t_l * 1e3:8.2f}ms {t_n * 1e3:8.2f}ms {t_s / t_l:10.2f} {t_c / t_l:8.2f} "
              f"{t_0 / t_l:8.2f} {t_s / t_n:10.2f} {t_0 / t_n:8.2f}  {same_l}, {same_n}")
    if nb is None:
        print("  numba is not installed: pip install numba (or the 'bench' extra) for its column")
    print(f"cold compile of the core (fresh cache): {cold_compile_seconds():.2f} s wall; the "
          "timings above use the warm cache")
    if args.cli:
        cli_main(max(sizes), args.repeat)


CORE_MAIN = r"""
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <math.h>
#include "boom_core.h"
/* the chain and load of bench_boom.py through the core's driver fs_run; argv: n, steps,
 * energy (0/1), output every; prints the final state at %.17g */
int main(int argc, char **argv)
{
    const int n = atoi(argv[1]), en = atoi(argv[3]);
    const long n_steps = atol(argv[2]), every = atol(argv[4]);
    const double h = H, pi = 3.14159265358979323846;
    int nd = n >= 2 ? 2 : 1, drv[2] = {n - 1, n / 2 - 1}, j, code, fail;
    fs_model m;
    double *mass = malloc(sizeof(double) * n), *tp = calloc((size_t)3 * n * FS_NPARAM, 8);
    int *tl = malloc(sizeof(int) * 3 * n), *tt = malloc(sizeof(int) * 3 * n);
    double *fd = malloc(sizeof(double) * nd * (n_steps + 1)), *st, *e, *os, *of, *oe;
    long s, n_out = n_steps / every + 1, done;
    memset(&m, 0, sizeof m);
    for (j = 0; j < n; ++j) {
        mass[j] = 1.0 + 0.5 * ((j * 7) % 3);
        tl[3 * j] = tl[3 * j + 1] = tl[3 * j + 2] = j;
        tt[3 * j] = FS_LINEAR; tt[3 * j + 1] = FS_CUBIC; tt[3 * j + 2] = FS_COULOMB;
        tp[3 * j * FS_NPARAM] = K; tp[3 * j * FS_NPARAM + 1] = C;
        tp[(3 * j + 1) * FS_NPARAM] = K3;
        tp[(3 * j + 2) * FS_NPARAM] = FC; tp[(3 * j + 2) * FS_NPARAM + 1] = VS;
    }
    m.n_nodes = n; m.mass = mass; m.n_terms = 3 * n; m.term_link = tl; m.term_type = tt;
    m.term_param = tp;
    for (s = 0; s <= n_steps; ++s) {
        fd[s * nd] = 20.0 * sin(2 * pi * 8.0 * (s * h));
        if (nd == 2) fd[s * nd + 1] = 5.0 * sin(2 * pi * 13.0 * (s * h));
    }
    st = calloc(fs_n_state(&m), 8); e = calloc(fs_n_energy(&m), 8);
    os = malloc(8 * (size_t)n_out * fs_n_state(&m)); of = malloc(8 * (size_t)n_out * n);
    oe = malloc(8 * (size_t)n_out * fs_n_energy(&m));
    code = fs_run(&m, h, n_steps, nd, drv, fd, every, st, en ? e : NULL, os, of, en ? oe : NULL,
                  &done, &fail);
    if (code) return 1;
    for (j = 0; j < 2 * n; ++j) printf("%.17g\n", st[j]);
    return 0;
}
"""

def counting_programs(folder: Path) -> tuple[Path, Path]:
    """The core's driver as a program (the core's flags, without -shared) and the limit's
    (:func:`limit_program`)."""
    cc = toolchain.find_compiler()
    if not cc:
        raise toolchain.BuildError("no C compiler found")
    for name, text in core_sources().items():
        (folder / name).write_bytes(text)
    (folder / "core_main.c").write_text(CORE_MAIN)
    flags = [f for f in compiled.CFLAGS if f != "-shared"]
    core = folder / "core_count"
    subprocess.run([cc, *flags, *_chain_defines(), f"-I{folder}", "-o", str(core),
                    str(folder / "core_main.c"), str(folder / "boom_core.c"), *toolchain.LIBS],
                   check=True, capture_output=True)
    return core, limit_program(folder)


def callgrind_count(argv: list[str], function: str) -> tuple[int, str]:
    """Instructions executed inside ``function`` (callgrind) and the program's output."""
    r = subprocess.run(["valgrind", "--tool=callgrind", "--callgrind-out-file=/dev/null",
                        f"--toggle-collect={function}", *argv], capture_output=True, text=True,
                       check=True)
    for line in r.stderr.splitlines():
        if "Collected :" in line:
            return int(line.split(":")[-1].strip()), r.stdout
    raise RuntimeError(f"callgrind printed no count for {argv}: {r.stderr[-300:]}")


def instructions_main(args: argparse.Namespace) -> None:
    """Instruction counts of the core (energy on and off) against the limit, per N."""
    import shutil

    if shutil.which("valgrind") is None:
        raise SystemExit("bench_boom.py --instructions: valgrind is not installed "
                         "(apt-get install valgrind)")
    sizes = [int(s) for s in args.sizes.split(",")]
    every = round(OUT / H)
    print(f"chain: every link linear + cubic + regularised Coulomb, fixed base, h = {H:g} s, an "
          f"output every {every} steps; instructions inside fs_run / limit_run (callgrind)")
    print(f"{'N':>6} {'steps':>7} {'core e':>14} {'core 0':>14} {'limit':>14} {'e/limit':>8} "
          f"{'0/limit':>8}  identical (core = limit)")
    with tempfile.TemporaryDirectory() as tmp:
        core, lim = counting_programs(Path(tmp))
        for n in sizes:
            steps = max(1000, (2_000_000 // n) // every * every)   # ~2e6 link-steps each
            argv = [str(n), str(steps), "1", str(every)]
            c_e, out_e = callgrind_count([str(core), *argv], "fs_run")
            c_0, _ = callgrind_count([str(core), *argv[:2], "0", argv[3]], "fs_run")
            csv = Path(tmp) / "limit.csv"
            c_l, _ = callgrind_count([str(lim), str(n), repr(H), repr(steps * H),
                                      repr(every * H), str(csv)], "limit_run")
            # the limit's last row: t, x[1..n], v[1..n], link forces
            last = np.loadtxt(csv, delimiter=",", skiprows=1)[-1, 1:1 + 2 * n]
            same = np.array_equal(np.array(out_e.split(), float), last)
            print(f"{n:6d} {steps:7d} {c_e:14,d} {c_0:14,d} {c_l:14,d} {c_e / c_l:8.2f} "
                  f"{c_0 / c_l:8.2f}  {same}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--vs-lsoda", action="store_true",
                    help="the compiled path against LSODA at equal accuracy instead")
    ap.add_argument("--sizes", default="3,10,100,1000", help="chain lengths N")
    ap.add_argument("--no-cli", dest="cli", action="store_false",
                    help="skip the whole-command timing at the largest N")
    ap.add_argument("--t-end", type=float, default=1.0, help="--vs-lsoda: simulated time [s]")
    ap.add_argument("--dt", type=float, default=2.5e-4,
                    help="--vs-lsoda: fixed step [s] (divides 1 ms)")
    ap.add_argument("--repeat", type=int, default=5, help="best of this many runs")
    ap.add_argument("--instructions", action="store_true",
                    help="instruction counts (callgrind) of the core and the limit instead")
    args = ap.parse_args()
    if args.instructions:
        instructions_main(args)
    elif args.vs_lsoda:
        lsoda_main(args)
    else:
        limit_main(args)


if __name__ == "__main__":
    main()
