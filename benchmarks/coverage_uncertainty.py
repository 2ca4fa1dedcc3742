"""Coverage of the propagated intervals over seeded rig identifications (cases.uncertainty.coverage).

For each seed the three joints of the boom study are identified afresh on the virtual rig
and the 90 % intervals of the first two flexible modal frequencies (1 g and orbit) are
propagated from the fits' covariance (delta method for every seed, Monte Carlo for every
``--mc-every``-th).  The results are appended per seed to a JSON-lines file (an
interrupted run resumes where it stopped); the assessment -- coverage of the true
frequencies and the intervals' width against the scatter of the estimates over the seeds
-- is printed at the end, or alone with ``--assess``.

Usage::

    python benchmarks/coverage_uncertainty.py --seeds 200 --out coverage.jsonl [--workers 2]
    python benchmarks/coverage_uncertainty.py --assess --out coverage.jsonl
"""

from __future__ import annotations

import argparse
import json
import time
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import asdict
from pathlib import Path

from cases.uncertainty.coverage import SeedResult, assess, run_seed, truth


def _one(seed: int, quick: bool, mc_draws: int, cutoff: float, deconvolve: bool) -> dict:
    return asdict(run_seed(seed, quick=quick, mc_draws=mc_draws, cutoff=cutoff,
                           deconvolve=deconvolve))


def _load(path: Path) -> list[SeedResult]:
    out = []
    if path.exists():
        for line in path.read_text().splitlines():
            d = json.loads(line)
            params = d.get("params")
            out.append(SeedResult(d["seed"], d["estimate"],
                                  {k: tuple(v) for k, v in d["delta"].items()},
                                  None if d["mc"] is None else {k: tuple(v) for k, v in d["mc"].items()},
                                  None if params is None else
                                  {j: {n: tuple(v) for n, v in ps.items()} for j, ps in params.items()}))
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=200)
    ap.add_argument("--out", type=Path, default=Path("coverage.jsonl"))
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--mc-draws", type=int, default=100)
    ap.add_argument("--mc-every", type=int, default=2, help="Monte Carlo on every n-th seed")
    ap.add_argument("--full", action="store_true", help="the study's full records (4 s), not 1 s")
    ap.add_argument("--cutoff", type=float, default=1000.0,
                    help="anti-alias filter of the instruments [Hz] (the study's: 1000)")
    ap.add_argument("--keep-filter", dest="remove_filter", action="store_false",
                    help="leave the anti-alias filter in the records (the study declares it "
                         "and removes it before the fits: see cases.uncertainty.coverage)")
    ap.add_argument("--assess", action="store_true", help="only assess the file")
    args = ap.parse_args()
    if not args.assess:
        done = {r.seed for r in _load(args.out)}
        todo = [s for s in range(args.seeds) if s not in done]
        t0 = time.perf_counter()
        with ProcessPoolExecutor(args.workers) as ex, open(args.out, "a") as fh:
            futs = [ex.submit(_one, s, not args.full,
                              args.mc_draws if s % args.mc_every == 0 else 0, args.cutoff,
                              args.remove_filter)
                    for s in todo]
            for i, f in enumerate(as_completed(futs), start=1):
                fh.write(json.dumps(f.result()) + "\n")
                fh.flush()
                if i % 10 == 0:
                    print(f"{i}/{len(todo)} seeds in {time.perf_counter() - t0:.0f} s", flush=True)
    res = assess(_load(args.out), truth())
    print(json.dumps(res, indent=1))


if __name__ == "__main__":
    main()
