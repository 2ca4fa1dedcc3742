"""Check that a change left the product's numbers bit-identical.

Runs every study (``forcestate case NAME --quick``, all seeded) and the README walk-through
(the cubic rig record identified with a calibration, and the friction record discovered),
and saves their machine-readable outputs; a second call compares two such runs number by
number and prints every difference with its relative size.

Usage::

    python benchmarks/check_identical.py save DIR        # run everything, keep the outputs
    python benchmarks/check_identical.py compare A B     # A, B: folders written by save

``compare`` exits 1 when any number differs; it prints the largest relative change of each
file so that a change meant to move numbers can say which moved and by how much.
"""

from __future__ import annotations

import json
import math
import os
import re
import subprocess
import sys
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
#: the command line of the tree this script sits in, whatever is installed
CLI = [sys.executable, "-m", "cases.cli"]
ENV = {**os.environ, "PYTHONPATH": str(ROOT)}
#: outputs that are not results: timings, and FMU tokens (a hash of the C sources)
VOLATILE = re.compile(r"^(elapsed(_s)?|seconds|export_seconds|token)$")
STUDIES = ("paper", "boom", "cosim", "discover", "silverbox")
#: outputs compared: each study's summary, and the joint files of the walk-through
WALK_FILES = ("cubic.json", "disc/joint.json", "disc/report.json")


def _walkthrough_records(out: Path) -> None:
    """The README's rig records (same seeds as the README)."""
    code = f"""
import os
import re
os.chdir({str(out)!r})
try:
    from joints.rig.drives import RampedSine
    from joints.measure.instruments import paper_instruments
    from joints.io.recordio import save_record
except ImportError:  # the layout before the move by role
    from joints.excitation import RampedSine
    from joints.instruments import paper_instruments
    from joints.recordio import save_record
from joints.rig import CubicSpring, Friction, Rig, calibration_run, run_rig
inst = paper_instruments(seed=1)
rig = Rig().attach(CubicSpring(k3=4.0e8))
run = run_rig(rig, RampedSine(amplitude=30.0, frequency=5.0), inst, fs=5000.0, duration=30.0, seed=2)
save_record(run.record, "cubic.csv")
save_record(calibration_run(inst, fs=5000.0, duration=20.0, seed=3).record, "cal.csv")
inst = paper_instruments(seed=1, max_delay=0.0, gain_error=0.0)
rig = Rig().attach(CubicSpring(k3=4.0e8), Friction(fc=3.0, v_slip=0.02))
run = run_rig(rig, RampedSine(amplitude=30.0, frequency=5.0), inst, fs=5000.0, duration=30.0, seed=4)
save_record(run.record, "cubic_friction.csv")
"""
    subprocess.run([sys.executable, "-c", code], check=True, env=ENV)


def save(out: Path) -> None:
    """Run the studies and the walk-through into ``out``."""
    out.mkdir(parents=True, exist_ok=True)
    for name in STUDIES:
        print(f"study {name} ...", flush=True)
        subprocess.run([*CLI, "case", name, "--quick", "-o", str(out / name)], check=True,
                       stdout=subprocess.DEVNULL, env=ENV)
    print("walk-through ...", flush=True)
    _walkthrough_records(out)
    subprocess.run([*CLI, "identify", "cubic.csv", "--mass", "2.0", "--calibration", "cal.csv",
                    "--cal-mass", "1.0", "--terms", "auto", "-o", "cubic.json"], cwd=out, check=True,
                   stdout=subprocess.DEVNULL, env=ENV)
    subprocess.run([*CLI, "discover", "cubic.json", "cubic_friction.csv", "--mass", "2.0",
                    "-o", "disc"], cwd=out, check=True, stdout=subprocess.DEVNULL)


def _diff(a: Any, b: Any, path: str, out: list[tuple[str, float, str]]) -> None:
    if isinstance(a, dict) and isinstance(b, dict):
        for key in sorted(set(a) | set(b)):
            if key not in a or key not in b:
                out.append((f"{path}.{key}", math.inf, "present on one side only"))
            else:
                _diff(a[key], b[key], f"{path}.{key}", out)
    elif isinstance(a, list) and isinstance(b, list):
        if len(a) != len(b):
            out.append((path, math.inf, f"length {len(a)} vs {len(b)}"))
        for i, (x, y) in enumerate(zip(a, b, strict=False)):
            _diff(x, y, f"{path}[{i}]", out)
    elif isinstance(a, (int, float)) and isinstance(b, (int, float)) and not isinstance(a, bool):
        if a != b and not (a != a and b != b):
            rel = abs(a - b) / max(abs(a), abs(b), 1e-300)
            out.append((path, rel, f"{a!r} -> {b!r}"))
    elif a != b:
        out.append((path, math.inf, f"{a!r} -> {b!r}"[:160]))


def compare(a: Path, b: Path) -> int:
    """Compare two saved runs; 0 when every number is identical."""
    files = [f"{s}/summary.json" for s in STUDIES] + list(WALK_FILES)
    bad = 0
    for rel in files:
        pa, pb = a / rel, b / rel
        if not pa.exists() or not pb.exists():
            print(f"{rel}: missing in {'A' if not pa.exists() else 'B'}")
            bad += 1
            continue
        diffs: list[tuple[str, float, str]] = []
        _diff(json.loads(pa.read_text()), json.loads(pb.read_text()), "", diffs)
        # report.json names its own output files and times nothing, so paths are the only text
        # that may legitimately differ between two folders
        diffs = [d for d in diffs if not (isinstance(d[2], str) and str(a) in d[2])]
        # wall-clock times differ run to run, and an FMU's token hashes its C sources
        diffs = [d for d in diffs if not VOLATILE.search(d[0].rsplit(".", 1)[-1])]
        if not diffs:
            print(f"{rel}: identical")
            continue
        bad += 1
        worst = max(d[1] for d in diffs)
        print(f"{rel}: {len(diffs)} differences, largest relative {worst:.3g}")
        for path, rel_err, what in sorted(diffs, key=lambda d: -d[1])[:12]:
            print(f"    {path}: {what} (rel {rel_err:.3g})")
    return 1 if bad else 0


def main(argv: list[str]) -> int:
    """Command line: ``save DIR`` or ``compare A B``."""
    if len(argv) == 2 and argv[0] == "save":
        save(Path(argv[1]).resolve())
        return 0
    if len(argv) == 3 and argv[0] == "compare":
        return compare(Path(argv[1]), Path(argv[2]))
    print(__doc__, file=sys.stderr)
    return 2


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
