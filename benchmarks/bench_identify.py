"""Benchmark: identification at scale -- the calibrated pipeline, term selection, the kernels.

Three parts, each printing times (minimum over ``--repeat`` runs), peak memory and ratios:

``pipeline``
    A calibrated ``forcestate identify REC.npz --mass 2 --calibration CAL.npz --cal-mass 1
    --terms auto`` of the README's cubic rig record scaled up (:func:`rig_record`: the rig's
    cubic spring and flexure driven through a ramped 5 Hz sine and measured through the
    README's paper-like instruments, seed 1) at each of ``--sizes`` samples.  Each run is a
    fresh process; it prints the time of every stage, the peak resident memory
    (``resource.getrusage``) above the memory the process held after its imports, per
    sample, and the growth exponent of the total time between the smallest and largest size.
``auto``
    :func:`joints.identify.select.select_terms` (the ``--terms auto`` step) on a 40,960-sample
    multisine record over five periods (:func:`multisine_record`), on the prepared
    pipeline record at 10^6 samples, and on the paper study's records (first drive of each
    experiment, full settings); its choice and the time.  With ``--before`` a checkout, each
    case runs in fresh processes of both checkouts on the same prepared arrays, interleaved,
    and the ratio of their least CPU times is printed with whether they chose alike.
``kernels``
    ``force_state_map`` against ``numpy.histogram2d``, ``fit_surface`` and NPZ load on a
    synthetic record held in memory (``--n`` samples).

Usage::

    python benchmarks/bench_identify.py pipeline [--sizes 100000,1000000,10000000] [--repeat 3]
    python benchmarks/bench_identify.py auto [--repeat 3] [--before OTHER_CHECKOUT]
    python benchmarks/bench_identify.py kernels [--n 10000000] [--repeat 3]

Records are built once and cached in ``--cache`` (default ``/tmp/forcestate-bench``).  Run
with one thread for the one-core figure: ``OMP_NUM_THREADS=1 OPENBLAS_NUM_THREADS=1``
(``pipeline`` sets them for its child processes).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path and sys.argv[1:2] not in (["_child"], ["_auto_child"]):
    # a child imports the checkout it is given (PYTHONPATH)
    sys.path.insert(0, str(ROOT))

def _auto_child(arrays: str) -> None:
    """``select_terms`` of the checkout on ``PYTHONPATH`` on prepared arrays; prints JSON."""
    try:
        from joints.identify.select import select_terms
    except ImportError:   # a checkout from before the layout by role
        from joints.select import select_terms  # type: ignore[no-redef]
    d = np.load(arrays)
    c0 = time.process_time()
    sel = select_terms(d["x"], d["v"], d["f"])
    print("@@" + json.dumps({"cpu": time.process_time() - c0, "terms": list(sel.terms),
                             "rms": sel.path[-1].rms}))


if __name__ == "__main__" and sys.argv[1:2] == ["_auto_child"]:
    # before any import of joints: the child must take the checkout on its PYTHONPATH alone
    # (an older checkout lacks joints.io, which would then come from an installed copy)
    _auto_child(sys.argv[2])
    raise SystemExit(0)

from joints.io.record import Record  # noqa: E402

FS = 5000.0
#: the README's rig record: the cubic wire on the flexure, 2 kg, a 5 Hz drive
MASS = 2.0
K3 = 4.0e8
#: displacement amplitude of the README record's response [m]
X_PEAK = 3.5e-3


def best(fn: Callable[[], object], repeat: int) -> tuple[float, object]:
    """Fastest of ``repeat`` runs [s], and the last result."""
    times = []
    out = None
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t0)
    return min(times), out


def load_note() -> str:
    """The machine's load averages (the machine is shared)."""
    try:
        return "load average " + " ".join(f"{x:.2f}" for x in os.getloadavg())
    except OSError:
        return "load average unknown"


# -- records ---------------------------------------------------------------------------------


def rig_record(n: int, seed: int = 2) -> Record:
    """The README's cubic rig record, ``n`` samples at 5 kHz, measured like the README's.

    The motion is prescribed (a Hann-ramped 5 Hz sine of the README response's amplitude,
    so that any length is built in seconds); the force is the rig's own law,
    ``F = M a + f_rig(x, v)``; every channel goes through ``paper_instruments(seed=1)``
    (delays, gains, anti-alias filters, accelerometer drift, 0.5 % noise).
    """
    from joints.measure.instruments import measure_all, paper_instruments
    from joints.rig import CubicSpring, Rig

    rig = Rig().attach(CubicSpring(k3=K3))
    surf = rig.surface
    w = 2 * np.pi * 5.0
    tr = 4.123606797749979  # the README drive's ramp period [s]
    q = np.pi / tr

    def x(u: np.ndarray) -> np.ndarray:
        return X_PEAK * np.sin(q * u) ** 2 * np.sin(w * u)

    def v(u: np.ndarray) -> np.ndarray:
        return X_PEAK * (q * np.sin(2 * q * u) * np.sin(w * u)
                         + w * np.sin(q * u) ** 2 * np.cos(w * u))

    def a(u: np.ndarray) -> np.ndarray:
        return X_PEAK * (2 * q * q * np.cos(2 * q * u) * np.sin(w * u)
                         + 2 * q * w * np.sin(2 * q * u) * np.cos(w * u)
                         - w * w * np.sin(q * u) ** 2 * np.sin(w * u))

    def force(u: np.ndarray) -> np.ndarray:
        return MASS * a(u) + surf.force(x(u), v(u))

    inst = paper_instruments(seed=1)
    t = np.arange(n) / FS
    m = measure_all(inst, {"force": force, "x": x, "v": v, "a": a}, t, seed)
    return Record(t, m["force"].y, m["x"].y, m["v"].y, m["a"].y, source="bench-rig")


def calibration_record() -> Record:
    """The README's proof-mass calibration record (20 s, seed 3)."""
    from joints.measure.instruments import paper_instruments
    from joints.rig import calibration_run

    return calibration_run(paper_instruments(seed=1), fs=FS, duration=20.0, seed=3).record


def multisine_record(periods: int = 5, per_period: int = 8192, seed: int = 5) -> Record:
    """A rig record under a random-phase multisine, ``periods`` periods of ``per_period``
    samples (40,960 by default, as public benchmarks ship them): the cubic wire plus
    friction on the flexure, measured through ``paper_instruments(seed=1)``."""
    from joints.measure.instruments import paper_instruments
    from joints.rig import CubicSpring, Friction, Rig, run_rig
    from joints.rig.drives import Multisine

    fs = 2500.0
    f0 = fs / per_period
    lines = np.arange(2, 200)  # 0.6 - 60 Hz
    rng = np.random.default_rng(seed)
    amp = 40.0 / math.sqrt(lines.size / 2)
    exc = Multisine(tuple([amp] * lines.size), tuple(float(f0 * k) for k in lines),
                    tuple(float(p) for p in rng.uniform(0, 2 * np.pi, lines.size)))
    rig = Rig().attach(CubicSpring(k3=K3), Friction(fc=3.0, v_slip=0.02))
    run = run_rig(rig, exc, paper_instruments(seed=1), fs=fs, duration=periods * per_period / fs,
                  seed=seed)
    return run.record


def cached(path: Path, build: Callable[[], Record]) -> Path:
    from joints.io.recordio import save_record

    if not path.exists():
        t0 = time.perf_counter()
        save_record(build(), path)
        print(f"  built {path.name} in {time.perf_counter() - t0:.1f} s", flush=True)
    return path


# -- pipeline --------------------------------------------------------------------------------

#: the stages timed in the child: (module, attribute, label)
STAGES = (
    ("joints.io.recordio", "load_record", "load NPZ"),
    ("joints.measure.calibration", "calibrate", "calibrate"),
    ("joints.measure.sync", "refine_x_delay", "refine x delay"),
    ("joints.measure.calibration", "apply_calibration_owned", "apply calibration"),
    ("joints.measure.channels", "remove_drift", "remove drift"),
    ("joints.identify.pipeline", "select_terms", "select terms (auto)"),
    ("joints.identify.pipeline", "measured_noise", "measured noise"),
    ("joints.identify.pipeline", "fit_surface", "fit surface"),
    ("joints.identify.pipeline", "force_state_map", "force-state map"),
    ("joints.identify.pipeline", "fit_map", "fit cell means"),
    ("joints.identify.pipeline", "_raw_floors", "noise floors"),
    ("joints.identify.memory", "memory_diagnostic", "memory diagnostic"),
    ("joints.io.jointfile", "save_joint", "save joint"),
)


def _child(rec: str, cal: str, out: str) -> None:
    """One calibrated ``identify --terms auto`` with stage timers; prints JSON."""
    import importlib
    import resource

    import cases.cli.identify as cli  # noqa: F401  (imports counted before the baseline)
    import joints.identify.pipeline  # noqa: F401
    import joints.measure.calibration  # noqa: F401
    import joints.measure.channels  # noqa: F401
    import joints.measure.sync  # noqa: F401
    from cases.cli import main as cli_main

    times: dict[str, float] = {}
    cpu: dict[str, float] = {}
    depth = [0]

    def timed(fn: Callable[..., Any], label: str) -> Callable[..., Any]:
        def wrapper(*a: Any, **k: Any) -> Any:
            depth[0] += 1
            t0, c0 = time.perf_counter(), time.process_time()
            try:
                return fn(*a, **k)
            finally:
                depth[0] -= 1
                if depth[0] == 0:
                    times[label] = times.get(label, 0.0) + time.perf_counter() - t0
                    cpu[label] = cpu.get(label, 0.0) + time.process_time() - c0
        return wrapper

    for mod, attr, label in STAGES:
        m = importlib.import_module(mod)
        setattr(m, attr, timed(getattr(m, attr), label))
    base = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024
    t0, c0 = time.perf_counter(), time.process_time()
    code = cli_main(["identify", rec, "--mass", str(MASS), "--calibration", cal, "--cal-mass",
                     "1.0", "--terms", "auto", "-o", out])
    total, total_cpu = time.perf_counter() - t0, time.process_time() - c0
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024
    terms = [t["type"] for t in json.loads(Path(out).read_text())["surface"]["terms"]]
    print("@@" + json.dumps({"code": code, "total": total, "times": times, "base": base,
                             "total_cpu": total_cpu, "cpu": cpu,
                             "peak": peak, "terms": terms}))


def _run_child(rec: Path, cal: Path, tree: Path = ROOT) -> dict[str, Any]:
    env = {**os.environ, "PYTHONPATH": str(tree), "OMP_NUM_THREADS": "1",
           "OPENBLAS_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}
    with tempfile.TemporaryDirectory() as d:
        p = subprocess.run([sys.executable, __file__, "_child", str(rec), str(cal),
                            str(Path(d) / "j.json")], capture_output=True, text=True, env=env,
                           check=False)
    lines = [ln for ln in p.stdout.splitlines() if ln.startswith("@@")]
    if p.returncode != 0 or not lines:
        raise RuntimeError(f"child failed ({p.returncode}): {p.stderr[-2000:]}")
    return json.loads(lines[-1][2:])


def pipeline(sizes: list[int], repeat: int, cache: Path, tree: Path = ROOT) -> None:
    cache.mkdir(parents=True, exist_ok=True)
    cal = cached(cache / "cal.npz", calibration_record)
    rows = []
    for n in sizes:
        rec = cached(cache / f"rig_{n}.npz", lambda n=n: rig_record(n))
        runs = [_run_child(rec, cal, tree) for _ in range(repeat)]
        tot = min(r["total"] for r in runs)
        tot_cpu = min(r["total_cpu"] for r in runs)
        stages = {k: min(r["times"].get(k, 0.0) for r in runs) for k in runs[0]["times"]}
        cpus = {k: min(r["cpu"].get(k, 0.0) for r in runs) for k in runs[0]["cpu"]}
        peak = min(r["peak"] - r["base"] for r in runs)
        absolute = min(r["peak"] for r in runs)
        rows.append((n, tot, peak, tot_cpu))
        print(f"\nidentify --terms auto, calibrated, {n:,} samples ({load_note()}); "
              f"terms {' + '.join(runs[0]['terms'])}")
        print(f"  {'stage':24s} {'wall':>8s}    {'cpu':>8s}    share of cpu")
        for k, v in sorted(stages.items(), key=lambda kv: -cpus[kv[0]]):
            print(f"  {k:24s} {v:8.3f} s  {cpus[k]:8.3f} s  {100 * cpus[k] / tot_cpu:5.1f} %")
        print(f"  {'total (CLI call)':24s} {tot:8.3f} s  {tot_cpu:8.3f} s   "
              f"{1e9 * tot / n:7.1f} ns/sample (wall)")
        print(f"  peak memory above imports {peak / 1e6:8.1f} MB = {peak / n:6.1f} B/sample "
              f"(process peak {absolute / 1e6:.0f} MB = {absolute / n:.1f} B/sample; "
              f"target <= 100)")
    if len(rows) > 1:
        (n0, t0, _, c0), (n1, t1, _, c1) = rows[0], rows[-1]
        print(f"\ngrowth {n0:,} -> {n1:,}: wall x{t1 / t0:.1f}, cpu x{c1 / c0:.1f} for "
              f"x{n1 / n0:.0f} samples, exponent wall {math.log(t1 / t0) / math.log(n1 / n0):.3f}"
              f", cpu {math.log(c1 / c0) / math.log(n1 / n0):.3f} (target <= 1.05)")


# -- term selection ----------------------------------------------------------------------------


def _prepared(rec: Record, cal: Record) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    from joints.identify.fsmap import net_force
    from joints.identify.pipeline import prepare
    from joints.measure.calibration import calibrate

    r, _ = prepare(rec, calibrate(cal, 1.0))
    return r.require("x"), r.require("v"), net_force(r.force, r.require("a"), MASS)


def _paper_records(cache: Path) -> list[tuple[str, Path, Path]]:
    """The paper study's records: the first drive of each experiment, full settings."""
    from cases.paper import PROOF_MASS, Settings, _drive
    from cases.paper.experiments import experiments
    from joints.measure.instruments import paper_instruments
    from joints.rig import calibration_run, run_rig

    s = Settings.of(False)
    out = []
    inst = paper_instruments(seed=1)
    cal = cached(cache / "paper_cal.npz", lambda: calibration_run(
        inst, fs=s.fs, duration=s.cal_duration, seed=3, proof_mass=PROOF_MASS).record)
    for i, exp in enumerate(experiments(True)):
        d = exp.drives[0]
        p = cached(cache / f"paper_{exp.key}.npz", lambda exp=exp, d=d, i=i: run_rig(
            exp.rig, _drive(d, s), inst, s.fs, s.duration, 10 + i).record)
        out.append((exp.key, p, cal))
    return out


def _auto_in(tree: Path, arrays: Path) -> dict[str, Any]:
    env = {**os.environ, "PYTHONPATH": str(tree), "OMP_NUM_THREADS": "1",
           "OPENBLAS_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}
    p = subprocess.run([sys.executable, __file__, "_auto_child", str(arrays)],
                       capture_output=True, text=True, env=env, check=False)
    lines = [ln for ln in p.stdout.splitlines() if ln.startswith("@@")]
    if p.returncode != 0 or not lines:
        raise RuntimeError(f"child in {tree} failed ({p.returncode}): {p.stderr[-2000:]}")
    return json.loads(lines[-1][2:])


def auto(repeat: int, cache: Path, before: Path | None = None) -> None:
    """Time ``select_terms`` on each case; with ``before``, against that checkout's, both in
    fresh processes on the same prepared arrays, interleaved, the least CPU time of each."""
    from joints.identify.select import select_terms
    from joints.io.recordio import load_record

    cache.mkdir(parents=True, exist_ok=True)
    cal = load_record(cached(cache / "cal.npz", calibration_record))
    cases = [("multisine 5 periods", load_record(cached(cache / "multisine.npz",
                                                        multisine_record)), cal, None)]
    big = load_record(cached(cache / "rig_1000000.npz", lambda: rig_record(1_000_000)))
    cases.append(("rig record 10^6", big, cal, None))
    for key, p, c in _paper_records(cache):
        cases.append((f"paper {key}", load_record(p), load_record(c), None))
    print(f"select_terms (--terms auto), {load_note()}"
          + ("" if before is None else f"; before = {before}, one thread, CPU time"))
    for name, rec, c, _ in cases:
        x, v, f = _prepared(rec, c)
        if before is None:
            t, sel = best(lambda x=x, v=v, f=f: select_terms(x, v, f), repeat)
            assert sel is not None
            print(f"  {name:22s} {x.size:>9,d} samples {t:8.3f} s  -> {' + '.join(sel.terms)}  "
                  f"(held-out rms {sel.path[-1].rms:.6g} N)")
            continue
        with tempfile.TemporaryDirectory() as d:
            arrays = Path(d) / "xvf.npz"
            np.savez(arrays, x=x, v=v, f=f)
            runs: dict[str, list[dict[str, Any]]] = {"before": [], "now": []}
            for _ in range(repeat):
                runs["before"].append(_auto_in(before, arrays))
                runs["now"].append(_auto_in(ROOT, arrays))
        tb = min(r["cpu"] for r in runs["before"])
        tn = min(r["cpu"] for r in runs["now"])
        same = runs["before"][0]["terms"] == runs["now"][0]["terms"]
        print(f"  {name:22s} {x.size:>9,d} samples  before {tb:7.3f} s  now {tn:7.3f} s  "
              f"ratio {tb / tn:5.2f}  {'same choice' if same else 'DIFFERENT choice'}: "
              f"{' + '.join(runs['now'][0]['terms'])}")


# -- kernels ---------------------------------------------------------------------------------


def synthetic_record(n: int, seed: int = 0) -> Record:
    """A ramped 5 Hz sine at 5 kHz with linear + Coulomb force and 0.5 % noise."""
    rng = np.random.default_rng(seed)
    t = np.arange(n) / FS
    w = 2 * np.pi * 5.0
    env = np.abs(np.sin(np.pi * t / 20.0))  # ramps up and down every 20 s: the paper's spiral
    x = 3e-3 * env * np.sin(w * t)
    v = 3e-3 * env * w * np.cos(w * t)
    a = -w**2 * x
    f = 2.0 * a + 9553.0 * x + 1.2 * v + 4.0 * np.sign(v)
    noise = lambda s: rng.normal(0.0, 0.005 * s.std(), n)  # noqa: E731 - 0.5 % of each RMS
    return Record(t, f + noise(f), x + noise(x), v + noise(v), a + noise(a))


def kernels(n: int, rep: int) -> None:
    from joints.identify.fit import fit_surface
    from joints.identify.fsmap import force_state_map, net_force
    from joints.io.recordio import load_record, save_record

    rec = synthetic_record(n)
    fn = net_force(rec.force, rec.a, 2.0)
    x, v = rec.x, rec.v
    print(f"record: {n:,} samples, {load_note()}")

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


def main() -> None:
    if len(sys.argv) > 1 and sys.argv[1] == "_child":
        _child(*sys.argv[2:5])
        return
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("part", choices=("pipeline", "auto", "kernels"))
    ap.add_argument("--sizes", default="100000,1000000,10000000",
                    help="pipeline: record lengths, comma separated")
    ap.add_argument("--n", type=int, default=10_000_000, help="kernels: record length")
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--cache", default=str(Path(tempfile.gettempdir()) / "forcestate-bench"))
    ap.add_argument("--tree", default=str(ROOT),
                    help="pipeline: the checkout whose code is measured (default: this one), "
                         "for a before/after comparison")
    ap.add_argument("--before", default=None,
                    help="auto: a checkout to time against, in the same run (ratio before/now)")
    args = ap.parse_args()
    cache = Path(args.cache)
    if args.part == "pipeline":
        pipeline([int(float(s)) for s in args.sizes.split(",")], args.repeat, cache,
                 Path(args.tree))
        print(f"(code measured: {args.tree})")
    elif args.part == "auto":
        auto(args.repeat, cache, None if args.before is None else Path(args.before))
    else:
        kernels(args.n, args.repeat)


if __name__ == "__main__":
    main()
