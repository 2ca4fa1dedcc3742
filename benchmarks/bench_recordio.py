"""Benchmark: loading records (CSV and NPZ) and the derived-channel operations.

Times, against baselines measured in the same run:

* ``load_record`` on a CSV of ``--csv-rows`` rows (t, force, x, v, a at 17 significant
  digits) beside ``np.loadtxt`` alone (the C parser it uses), ``np.fromstring`` on the whole
  body (the "read the text in one go" alternative) and ``np.genfromtxt``;
* ``load_record`` on an NPZ of ``--npz-samples`` samples beside a bare ``np.load`` of the same
  arrays (the validation's overhead), and beside one identification-sized operation
  (``differentiate`` of x) to show loading is not the bottleneck;
* ``save_record`` CSV and NPZ;
* ``differentiate``, ``integrate``, ``remove_drift`` on the NPZ-sized record.

Usage::

    python benchmarks/bench_recordio.py [--csv-rows 1000000] [--npz-samples 10000000]
"""

from __future__ import annotations

import argparse
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

from joints.io.record import Record
from joints.io.recordio import load_record, save_record
from joints.measure.channels import differentiate, integrate, remove_drift


def best(fn: Callable[[], object], repeat: int) -> tuple[float, object]:
    """Fastest of ``repeat`` runs [s], and the last result."""
    times, out = [], None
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
    x = 3e-3 * np.sin(w * t)
    v = 3e-3 * w * np.cos(w * t)
    a = -w ** 2 * x + 0.02 + 1e-4 * t
    f = 2.0 * a + 9553.0 * x + 1.2 * v
    noise = lambda s: rng.normal(0.0, 0.005 * s.std(), n)  # noqa: E731
    return Record(t, f + noise(f), x + noise(x), v + noise(v), a + noise(a))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--csv-rows", type=int, default=1_000_000)
    ap.add_argument("--npz-samples", type=int, default=10_000_000)
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    rep = args.repeat
    with tempfile.TemporaryDirectory() as d:
        # ------------------------------------------------------------------ CSV
        rec = record(args.csv_rows)
        p = Path(d) / "rig.csv"
        t_save, _ = best(lambda: save_record(rec, p), 1)
        print(f"CSV: {args.csv_rows:,} rows x 5 columns, {p.stat().st_size / 1e6:.0f} MB")
        print(f"  save_record CSV                  {t_save:8.3f} s")
        t_load, back = best(lambda: load_record(p), rep)
        assert np.array_equal(back.x, rec.x), "CSV round trip is not exact"

        def body() -> str:
            text = p.read_text()
            lines = text.split("\n", 3)  # two comment lines and the header
            return lines[3]

        t_txt, _ = best(lambda: np.loadtxt(p, delimiter=",", comments="#", skiprows=3), rep)
        t_fs, _ = best(lambda: np.fromstring(body().replace("\n", ","), sep=","), rep)
        t_gen, _ = best(lambda: np.genfromtxt(p, delimiter=",", comments="#", skip_header=3), 1)
        print(f"  load_record CSV                  {t_load:8.3f} s")
        print(f"  np.loadtxt alone                 {t_txt:8.3f} s   ratio load_record/loadtxt "
              f"= {t_load / t_txt:.2f}")
        print(f"  np.fromstring of the whole body  {t_fs:8.3f} s   ratio load_record/fromstring"
              f" = {t_load / t_fs:.2f}")
        print(f"  np.genfromtxt                    {t_gen:8.3f} s   ratio load_record/genfromtxt"
              f" = {t_load / t_gen:.2f}")
        # ------------------------------------------------------------------ NPZ
        rec = record(args.npz_samples)
        p = Path(d) / "rig.npz"
        t_save, _ = best(lambda: save_record(rec, p), 1)
        t_load, back = best(lambda: load_record(p), rep)

        def raw() -> dict[str, np.ndarray]:
            with np.load(p) as z:
                return {k: z[k] for k in ("t", "force", "x", "v", "a")}

        t_raw, _ = best(raw, rep)
        t_diff, _ = best(lambda: differentiate(back.x, back.dt), 1)
        print(f"NPZ: {args.npz_samples:,} samples x 5 channels, {p.stat().st_size / 1e6:.0f} MB")
        print(f"  save_record NPZ                  {t_save:8.3f} s")
        print(f"  load_record NPZ (validated)      {t_load:8.3f} s")
        print(f"  np.load alone                    {t_raw:8.3f} s   ratio load_record/np.load "
              f"= {t_load / t_raw:.2f}")
        print(f"  differentiate x (Savitzky-Golay) {t_diff:8.3f} s   ratio load/differentiate "
              f"= {t_load / t_diff:.2f}")
        t_int, _ = best(lambda: integrate(back.a, back.dt, f_low=1.25), 1)
        t_drift, _ = best(lambda: remove_drift(back), 1)
        print(f"  integrate a (spectral)           {t_int:8.3f} s")
        print(f"  remove_drift                     {t_drift:8.3f} s")


if __name__ == "__main__":
    main()
