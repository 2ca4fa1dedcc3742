"""Benchmark: force-state mapping and surface fitting of a 10^7-sample record.

Times, on one record held in memory (a ramped 5 Hz sine at 5 kHz, 2000 s, with noise):

* ``force_state_map`` (count, mean and spread per cell of a 20 x 20 grid) beside
  ``numpy.histogram2d`` doing the same job (three weighted calls: count, sum, sum of squares)
  and beside a single ``histogram2d`` call (counts only);
* ``fit_surface`` for linear terms, and for linear + Coulomb (one nonlinear parameter);
* loading the record from NPZ (``joints.io.recordio.load_record``).

Ratios are against baselines measured in the same run.  Usage::

    python benchmarks/bench_identify.py [--n 10000000] [--repeat 3]

Run it with one thread for the one-core figure: ``OMP_NUM_THREADS=1 OPENBLAS_NUM_THREADS=1``.
"""

from __future__ import annotations

import argparse
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

from joints.identify.fit import fit_surface
from joints.identify.fsmap import force_state_map, net_force
from joints.io.record import Record
from joints.io.recordio import load_record, save_record


def best(fn: Callable[[], object], repeat: int) -> tuple[float, object]:
    """Fastest of ``repeat`` runs [s], and the last result."""
    times = []
    out = None
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t0)
    return min(times), out


def record(n: int, seed: int = 0) -> Record:
    rng = np.random.default_rng(seed)
    fs = 5000.0
    t = np.arange(n) / fs
    w = 2 * np.pi * 5.0
    env = np.abs(np.sin(np.pi * t / 20.0))  # ramps up and down every 20 s: the paper's spiral
    x = 3e-3 * env * np.sin(w * t)
    v = 3e-3 * env * w * np.cos(w * t)
    a = -w**2 * x
    f = 2.0 * a + 9553.0 * x + 1.2 * v + 4.0 * np.sign(v)
    noise = lambda s: rng.normal(0.0, 0.005 * s.std(), n)  # noqa: E731 - 0.5 % of each RMS
    return Record(t, f + noise(f), x + noise(x), v + noise(v), a + noise(a))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=10_000_000)
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    n, rep = args.n, args.repeat
    rec = record(n)
    fn = net_force(rec.force, rec.a, 2.0)
    x, v = rec.x, rec.v
    print(f"record: {n:,} samples")

    t_map, m = best(lambda: force_state_map(x, v, fn), rep)

    def hist3() -> tuple[np.ndarray, ...]:
        r = [[x.min(), x.max()], [v.min(), v.max()]]
        c, *_ = np.histogram2d(x, v, bins=20, range=r)
        s, *_ = np.histogram2d(x, v, bins=20, range=r, weights=fn)
        s2, *_ = np.histogram2d(x, v, bins=20, range=r, weights=fn * fn)
        return c, s, s2

    t_h3, (c, s, _) = best(hist3, rep)
    t_h1, _ = best(lambda: np.histogram2d(x, v, bins=20), rep)
    assert np.array_equal(c, m.count), "histogram2d and force_state_map disagree on counts"
    print(f"force_state_map (count, mean, std)   {t_map:8.3f} s")
    print(f"histogram2d x3 (count, sum, sum sq)  {t_h3:8.3f} s   ratio map/hist x3 = "
          f"{t_map / t_h3:.2f}")
    print(f"histogram2d x1 (count only)          {t_h1:8.3f} s   ratio map/hist x1 = "
          f"{t_map / t_h1:.2f}")

    t_lin, fit = best(lambda: fit_surface(x, v, fn, ["linear"]), rep)
    print(f"fit_surface linear                   {t_lin:8.3f} s   k = {fit.params['linear.k'][0]:.2f}")
    t_lc, fit = best(lambda: fit_surface(x, v, fn, ["linear", "coulomb"]), rep)
    print(f"fit_surface linear + coulomb         {t_lc:8.3f} s   fc = "
          f"{fit.params['coulomb.fc'][0]:.4f}")
    print(f"map + linear fit                     {t_map + t_lin:8.3f} s   (target < 3 s)")
    print(f"map + linear + coulomb fit           {t_map + t_lc:8.3f} s   (target < 3 s)")

    with tempfile.TemporaryDirectory() as d:
        p = Path(d) / "rig.npz"
        t0 = time.perf_counter()
        save_record(rec, p)
        t_save = time.perf_counter() - t0
        t_load, back = best(lambda: load_record(p), rep)
        assert back.n == n
        print(f"save_record NPZ                      {t_save:8.3f} s   "
              f"({p.stat().st_size / 1e6:.0f} MB)")
        print(f"load_record NPZ                      {t_load:8.3f} s   ratio load/map = "
              f"{t_load / t_map:.2f}")


if __name__ == "__main__":
    main()
