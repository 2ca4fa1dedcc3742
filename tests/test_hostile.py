# ruff: noqa: E501
"""Hostile inputs over every verb: exit 2, one line on stderr, no traceback, nothing written.

Each case runs in-process through ``cases.cli.main`` in a folder holding good inputs
(a rig record, a joint file, a boom file, a force file); the folder is snapshotted (names,
sizes, modification times, contents' hashes) before and after, and must be unchanged.
A FIFO and Ctrl-C need a real process and run as subprocesses.
"""

from __future__ import annotations

import hashlib
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from cases.cli import main

ROOT = Path(__file__).resolve().parents[1]

JOINT = {"format": "forcestate/joint", "version": 1,
         "surface": {"terms": [{"type": "linear", "k": 1000.0, "c": 2.0}]}}

BOOM = """[boom]
base = "fixed"
[[boom.node]]
mass = 1.0
k = 1000.0
c = 1.0
[[boom.node]]
mass = 0.5
joint = "joint.json"
[gravity]
g = 9.81
"""


def _record_text(n: int = 400, fs: float = 200.0) -> str:
    t = np.arange(n) / fs
    x = 1e-3 * np.sin(2 * np.pi * 3 * t)
    v = 1e-3 * 2 * np.pi * 3 * np.cos(2 * np.pi * 3 * t)
    a = -(2 * np.pi * 3) ** 2 * x
    f = 2.0 * a + 1000.0 * x + 2.0 * v
    rows = "\n".join(f"{a_:.17g},{b:.17g},{c:.17g},{d:.17g},{e:.17g}"
                     for a_, b, c, d, e in zip(t, f, x, v, a, strict=True))
    return "t,force,x,v,a\n" + rows + "\n"


@pytest.fixture
def work(tmp_path, monkeypatch):
    (tmp_path / "rig.csv").write_text(_record_text())
    (tmp_path / "joint.json").write_text(json.dumps(JOINT))
    (tmp_path / "boom.toml").write_text(BOOM)
    (tmp_path / "forces.csv").write_text("t,force[2]\n0,0\n0.5,1\n1,0\n")
    monkeypatch.chdir(tmp_path)
    return tmp_path


def _snapshot(root: Path) -> dict[str, tuple[int, str]]:
    out = {}
    for p in sorted(root.rglob("*")):
        if p.is_symlink():
            out[str(p.relative_to(root))] = (-1, os.readlink(p))
        elif p.is_file() and p.stat().st_size > (64 << 20):  # a sparse giant: size and time
            out[str(p.relative_to(root))] = (p.stat().st_size, str(p.stat().st_mtime_ns))
        elif p.is_file():
            out[str(p.relative_to(root))] = (p.stat().st_size,
                                             hashlib.sha256(p.read_bytes()).hexdigest())
        elif p.is_dir():
            out[str(p.relative_to(root)) + "/"] = (0, "")
    return out


def _big_int_json(d: int = 400) -> str:
    return json.dumps(JOINT).replace("1000.0", "1" * d)


def _nested(depth: int = 100_000) -> str:
    return "[" * depth + "]" * depth


def _w(name: str, text: str | bytes):
    def setup(root: Path) -> None:
        p = root / name
        p.parent.mkdir(parents=True, exist_ok=True)
        if isinstance(text, bytes):
            p.write_bytes(text)
        else:
            p.write_text(text)
    return setup


def _sparse(name: str, size: int = 2 << 30):
    def setup(root: Path) -> None:
        with open(root / name, "wb") as fh:
            fh.truncate(size)
    return setup


def _link(name: str, target: str):
    def setup(root: Path) -> None:
        os.symlink(root / target, root / name)
    return setup


def _both(*fns):
    def setup(root: Path) -> None:
        for f in fns:
            f(root)
    return setup


def _joint_with(**changes) -> str:
    d = json.loads(json.dumps(JOINT))
    d.update(changes)
    return json.dumps(d)


def _table(x, v, force, **extra) -> str:
    return json.dumps({"format": "forcestate/joint", "version": 1,
                       "table": {"x": x, "v": v, "force": force, **extra}})


R = _record_text()
HDR, BODY = R.split("\n", 1)
ID = ["identify", "rig.csv", "-o", "out.json"]
SIM = ["simulate", "boom.toml", "-o", "resp.csv"]
LIN = ["linearize", "joint.json"]
DIS = ["discover", "joint.json", "rig.csv", "--mass", "2", "-o", "rep"]

# (id, setup or None, argv)
CASES = [
    # --- identify: arguments
    ("id-grid-1", None, ID + ["--grid", "1"]),
    ("id-grid-huge", None, ID + ["--grid", "100000"]),
    ("id-grid-text", None, ID + ["--grid", "many"]),
    ("id-grid-3d", None, ID + ["--grid", "4x4x4"]),
    ("id-grid-more-cells-than-samples", None, ID + ["--grid", "100x100"]),
    ("id-mass-neg", None, ID + ["--mass", "-1"]),
    ("id-mass-nan", None, ID + ["--mass", "nan"]),
    ("id-mass-inf", None, ID + ["--mass", "inf"]),
    ("id-mass-text", None, ID + ["--mass", "heavy"]),
    ("id-terms-unknown", None, ID + ["--terms", "magic"]),
    ("id-terms-empty", None, ID + ["--terms", ","]),
    ("id-cal-no-mass", None, ID + ["--calibration", "rig.csv"]),
    ("id-calmass-no-cal", None, ID + ["--cal-mass", "1"]),
    ("id-min-count-0", None, ID + ["--min-count", "0"]),
    ("id-fs-neg", None, ID + ["--fs", "-5"]),
    ("id-fs-with-t", None, ID + ["--fs", "100"]),
    ("id-columns-bad", None, ID + ["--columns", "force"]),
    ("id-columns-missing-col", None, ID + ["--columns", "force=F9"]),
    ("id-columns-not-channel", None, ID + ["--columns", "zz=force"]),
    ("id-columns-twice", None, ID + ["--columns", "x=force,x=v"]),
    ("id-link-no-boom", None, ID + ["--link", "1"]),
    ("id-boom-link-range", None, ID + ["--boom", "boom.toml", "--link", "7"]),
    # --- identify: outputs that would destroy inputs or be folders
    ("id-out-is-input", None, ["identify", "rig.csv", "-o", "rig.csv"]),
    ("id-out-symlink-to-input", _link("ln.json", "rig.csv"), ["identify", "rig.csv", "-o", "ln.json"]),
    ("id-out-is-cal", None, ID[:2] + ["--calibration", "joint.json", "--cal-mass", "1",
                                      "-o", "joint.json"]),
    ("id-out-dir", _w("d/keep.txt", "x"), ["identify", "rig.csv", "-o", "d"]),
    ("id-plot-is-file", None, ID + ["--plot", "joint.json"]),
    ("id-plot-over-input", _w("figs/surface.png", "x"),
     ["identify", "figs/surface.png", "-o", "o.json", "--plot", "figs"]),
    # --- records: files
    ("rec-missing", None, ["identify", "none.csv", "-o", "o.json"]),
    ("rec-dir", _w("r.csv/x", "1"), ["identify", "r.csv", "-o", "o.json"]),
    ("rec-ext", _w("r.xyz", R), ["identify", "r.xyz", "-o", "o.json"]),
    ("rec-dev-zero", None, ["identify", "/dev/zero", "-o", "o.json"]),
    ("rec-dev-zero-csv-link", lambda r: os.symlink("/dev/zero", r / "z.csv"),
     ["identify", "z.csv", "-o", "o.json"]),
    ("rec-sparse-nul-2gib", _sparse("nul.csv"), ["identify", "nul.csv", "-o", "o.json"]),
    ("rec-nul-small", _w("n.csv", b"\x00" * 1000), ["identify", "n.csv", "-o", "o.json"]),
    ("rec-empty", _w("e.csv", ""), ["identify", "e.csv", "-o", "o.json"]),
    ("rec-only-comments", _w("c.csv", "# x\n# y\n"), ["identify", "c.csv", "-o", "o.json"]),
    ("rec-header-only", _w("h.csv", HDR + "\n"), ["identify", "h.csv", "-o", "o.json"]),
    ("rec-numbers-header", _w("nh.csv", BODY), ["identify", "nh.csv", "-o", "o.json"]),
    ("rec-dup-col", _w("d.csv", "t,force,x,x\n" + "1,2,3,4\n" * 6), ["identify", "d.csv", "-o", "o.json"]),
    ("rec-empty-name", _w("en.csv", "t,,x\n" + "1,2,3\n" * 6), ["identify", "en.csv", "-o", "o.json"]),
    ("rec-no-force", _w("nf.csv", "t,x\n" + "".join(f"{i},{i}\n" for i in range(9))),
     ["identify", "nf.csv", "-o", "o.json"]),
    ("rec-no-motion", _w("nm.csv", "t,force\n" + "".join(f"{i},{i}\n" for i in range(9))),
     ["identify", "nm.csv", "-o", "o.json"]),
    ("rec-boom-columns", _w("b.csv", "t,force[1],x[1]\n" + "".join(f"{i},1,2\n" for i in range(9))),
     ["identify", "b.csv", "-o", "o.json"]),
    ("rec-text-cell", _w("tc.csv", R.replace("\n0.01", "\nabc", 1)), ["identify", "tc.csv", "-o", "o.json"]),
    ("rec-nan", _w("nan.csv", HDR + "\n" + BODY.replace(BODY.split(",")[1], "nan", 1)),
     ["identify", "nan.csv", "-o", "o.json"]),
    ("rec-inf", _w("inf.csv", HDR + "\n" + BODY.replace(BODY.split(",")[1], "inf", 1)),
     ["identify", "inf.csv", "-o", "o.json"]),
    ("rec-ragged", _w("rg.csv", R + "1,2\n"), ["identify", "rg.csv", "-o", "o.json"]),
    ("rec-time-back", _w("tb.csv", "t,force,x\n0,1,1\n1,1,1\n2,1,1\n1.5,1,1\n3,1,1\n4,1,1\n"),
     ["identify", "tb.csv", "-o", "o.json"]),
    ("rec-too-short", _w("ts.csv", "t,force,x\n0,1,1\n1,1,1\n"), ["identify", "ts.csv", "-o", "o.json"]),
    ("rec-scaled-1e300", _w("big.csv", "t,force,x,v,a\n" + "".join(
        f"{i * 0.01},{1e300 * np.sin(i)},{1e-3 * np.sin(i)},{np.cos(i)},{np.sin(i)}\n"
        for i in range(50))), ["identify", "big.csv", "-o", "o.json"]),
    ("rec-latin1", _w("l1.csv", b"t,force,x\xe9\n1,2,3\n"), ["identify", "l1.csv", "-o", "o.json"]),
    ("rec-npz-garbage", _w("g.npz", b"PK\x03\x04garbage"), ["identify", "g.npz", "-o", "o.json"]),
    ("rec-mat-garbage", _w("g.mat", b"MATLAB 5.0 garbage" * 10), ["identify", "g.mat", "-o", "o.json"]),
    ("rec-uff-garbage", _w("g.uff", "    -1\n    58\nnonsense\n"), ["identify", "g.uff", "-o", "o.json"]),
    # --- joint files
    ("joint-missing", None, ["linearize", "none.json"]),
    ("joint-not-json", _w("j.json", "{nope"), ["linearize", "j.json"]),
    ("joint-nested", _w("j.json", _nested()), ["linearize", "j.json"]),
    ("joint-big-int", _w("j.json", _big_int_json()), ["linearize", "j.json"]),
    ("joint-1e999", _w("j.json", json.dumps(JOINT).replace("1000.0", "1e999")), ["linearize", "j.json"]),
    ("joint-NaN", _w("j.json", json.dumps(JOINT).replace("1000.0", "NaN")), ["linearize", "j.json"]),
    ("joint-array", _w("j.json", "[1, 2]"), ["linearize", "j.json"]),
    ("joint-format", _w("j.json", _joint_with(format="other")), ["linearize", "j.json"]),
    ("joint-version", _w("j.json", _joint_with(version=9)), ["linearize", "j.json"]),
    ("joint-no-law", _w("j.json", '{"format": "forcestate/joint", "version": 1}'), ["linearize", "j.json"]),
    ("joint-term-unknown", _w("j.json", json.dumps(JOINT).replace('"linear"', '"magic"')), ["linearize", "j.json"]),
    ("joint-mass-neg", _w("j.json", _joint_with(test_mass={"value": -1})), ["linearize", "j.json"]),
    ("joint-table-x-range-one", _w("j.json", _table([0, 1], [0, 1], [[0, 0], [0, 0]], x_range=[0.5])),
     ["linearize", "j.json"]),
    ("joint-table-one-centre", _w("j.json", _table([0], [0, 1], [[0, 0]])), ["linearize", "j.json"]),
    ("joint-table-shape", _w("j.json", _table([0, 1], [0, 1], [[0, 0, 0]])), ["linearize", "j.json"]),
    ("joint-table-text", _w("j.json", _table([0, "a"], [0, 1], [[0, 0], [0, 0]])), ["linearize", "j.json"]),
    ("joint-fifo-like-dir", _w("jd.json/x", "1"), ["linearize", "jd.json"]),
    ("joint-dev-zero", None, ["linearize", "/dev/zero"]),
    ("joint-sparse", _sparse("big.json"), ["linearize", "big.json"]),
    # --- linearize arguments
    ("lin-x0-preload", None, LIN + ["--x0", "0", "--preload", "1"]),
    ("lin-offload-alone", None, LIN + ["--offload", "0.5"]),
    ("lin-offload-range", None, LIN + ["--preload", "1", "--offload", "2"]),
    ("lin-amp-no-freq", None, LIN + ["--amplitude", "1e-3"]),
    ("lin-freq-alone", None, LIN + ["--frequency", "5"]),
    ("lin-sweep-huge", None, LIN + ["--frequency", "5", "--sweep", "1e-4:1e-3:1000000000"]),
    ("lin-sweep-bad", None, LIN + ["--frequency", "5", "--sweep", "1:2"]),
    ("lin-sweep-order", None, LIN + ["--frequency", "5", "--sweep", "2:1:5"]),
    ("lin-x0-inf", None, LIN + ["--x0", "inf"]),
    ("lin-amp-neg", None, LIN + ["--amplitude", "-1", "--frequency", "5"]),
    ("lin-plot-is-file", None, LIN + ["--plot", "rig.csv"]),
    ("lin-plot-over-input", _w("p/linearize.png", "x"), ["linearize", "p/linearize.png", "--plot", "p"]),
    # --- boom files
    ("boom-missing", None, ["modes", "none.toml"]),
    ("boom-not-toml", _w("b.toml", "[boom\n"), ["modes", "b.toml"]),
    ("boom-binary", _w("b.toml", b"\x00\x01\x02"), ["modes", "b.toml"]),
    ("boom-dev-zero", None, ["modes", "/dev/zero"]),
    ("boom-big-int", _w("b.toml", BOOM.replace("mass = 1.0", "mass = " + "9" * 400)), ["modes", "b.toml"]),
    ("boom-mass-1e308-k", _w("b.toml", BOOM.replace("k = 1000.0", "k = 1e400")), ["modes", "b.toml"]),
    ("boom-no-nodes", _w("b.toml", '[boom]\nbase = "fixed"\n'), ["modes", "b.toml"]),
    ("boom-base-bad", _w("b.toml", BOOM.replace('"fixed"', '"floating"')), ["modes", "b.toml"]),
    ("boom-gravity-not-table", _w("b.toml", BOOM.replace("[gravity]\ng = 9.81", "gravity = 3")),
     ["modes", "b.toml"]),
    ("boom-joint-missing", _w("b.toml", BOOM.replace("joint.json", "nope.json")), ["modes", "b.toml"]),
    ("boom-joint-dev-zero", _w("b.toml", BOOM.replace("joint.json", "/dev/zero")), ["modes", "b.toml"]),
    ("boom-unknown-key", _w("b.toml", BOOM + "[other]\n"), ["modes", "b.toml"]),
    ("modes-amp-zero", None, ["modes", "boom.toml", "--amplitude", "0"]),
    ("eo-amp-text", None, ["earth-orbit", "boom.toml", "--amplitude", "big"]),
    ("eo-boom-dir", _w("bd.toml/x", "1"), ["earth-orbit", "bd.toml"]),
    # --- simulate
    ("sim-no-t-end", None, SIM),
    ("sim-t-end-neg", None, SIM + ["--t-end", "-1"]),
    ("sim-t-end-inf", None, SIM + ["--t-end", "inf"]),
    ("sim-t-end-huge", None, SIM + ["--t-end", "1e7"]),
    ("sim-dt-tiny", None, SIM + ["--t-end", "1", "--dt", "1e-12"]),
    ("sim-oi-tiny", None, SIM + ["--t-end", "1", "--output-interval", "1e-13"]),
    ("sim-oi-gt-tend", None, SIM + ["--t-end", "0.1", "--output-interval", "1"]),
    ("sim-rtol-neg", None, SIM + ["--t-end", "1", "--rtol", "-1"]),
    ("sim-x0-count", None, SIM + ["--t-end", "0.1", "--x0", "1,2,3"]),
    ("sim-x0-text", None, SIM + ["--t-end", "0.1", "--x0", "a,b"]),
    ("sim-start-no-input", None, SIM + ["--t-end", "0.1", "--start-from-input"]),
    ("sim-exc-kind", None, SIM + ["--t-end", "1", "--excitation", "laser:node=1"]),
    ("sim-exc-missing", None, SIM + ["--t-end", "1", "--excitation", "sine:node=1"]),
    ("sim-exc-node-inf", None, SIM + ["--t-end", "1", "--excitation", "sine:node=inf,amp=1,freq=1"]),
    ("sim-exc-node-absent", None, SIM + ["--t-end", "1", "--excitation", "sine:node=9,amp=1,freq=1"]),
    ("sim-exc-node-frac", None, SIM + ["--t-end", "1", "--excitation", "sine:node=1.5,amp=1,freq=1"]),
    ("sim-exc-seed-inf", None, SIM + ["--t-end", "1", "--excitation", "random:node=1,rms=1,fmax=10,seed=inf"]),
    ("sim-exc-seed-neg", None, SIM + ["--t-end", "1", "--excitation", "random:node=1,rms=1,fmax=10,seed=-1"]),
    ("sim-exc-fmax-huge", None, SIM + ["--t-end", "1", "--excitation", "random:node=1,rms=1,fmax=1e12,seed=1"]),
    ("sim-exc-freq-nan", None, SIM + ["--t-end", "1", "--excitation", "sine:node=1,amp=1,freq=nan"]),
    ("sim-exc-not-kv", None, SIM + ["--t-end", "1", "--excitation", "sine:node"]),
    ("sim-exc-unknown-key", None, SIM + ["--t-end", "1", "--excitation", "sine:node=1,amp=1,freq=1,x=2"]),
    ("sim-out-is-boom", None, ["simulate", "boom.toml", "--t-end", "0.1", "-o", "boom.toml"]),
    ("sim-out-is-input", None, ["simulate", "boom.toml", "--input", "forces.csv", "-o", "forces.csv"]),
    ("sim-out-is-joint", None, ["simulate", "boom.toml", "--t-end", "0.1", "-o", "joint.json"]),
    ("sim-out-symlink-boom", _link("r.csv", "boom.toml"), ["simulate", "boom.toml", "--t-end", "0.1", "-o", "r.csv"]),
    ("sim-out-dir", _w("od/x", "1"), ["simulate", "boom.toml", "--t-end", "0.1", "-o", "od"]),
    ("sim-plot-is-file", None, SIM + ["--t-end", "0.1", "--plot", "rig.csv"]),
    ("sim-input-short", None, ["simulate", "boom.toml", "--input", "forces.csv", "--t-end", "5", "-o", "r.csv"]),
    ("sim-input-missing", None, ["simulate", "boom.toml", "--input", "nope.csv", "-o", "r.csv"]),
    ("sim-input-dev-zero", None, ["simulate", "boom.toml", "--input", "/dev/zero", "-o", "r.csv"]),
    ("sim-input-no-t", _w("f.csv", "time,force[1]\n0,1\n1,1\n"), ["simulate", "boom.toml", "--input", "f.csv", "-o", "r.csv"]),
    ("sim-input-unknown-col", _w("f.csv", "t,push\n0,1\n1,1\n"), ["simulate", "boom.toml", "--input", "f.csv", "-o", "r.csv"]),
    ("sim-input-inf", _w("f.csv", "t,force[1]\n0,inf\n1,1\n"), ["simulate", "boom.toml", "--input", "f.csv", "-o", "r.csv"]),
    ("sim-input-one-row", _w("f.csv", "t,force[1]\n0,1\n"), ["simulate", "boom.toml", "--input", "f.csv", "-o", "r.csv"]),
    ("sim-input-node-base", _w("f.csv", "t,force[0]\n0,1\n1,1\n"), ["simulate", "boom.toml", "--input", "f.csv", "-o", "r.csv"]),
    ("sim-earth-no-g", _w("b0.toml", BOOM.replace("[gravity]\ng = 9.81\n", "")),
     ["simulate", "b0.toml", "--t-end", "0.1", "--state", "earth", "-o", "r.csv"]),
    # --- discover
    ("dis-mass-neg", None, ["discover", "joint.json", "rig.csv", "--mass", "-5", "-o", "rep"]),
    ("dis-windows-huge", None, DIS + ["--windows", "100000"]),
    ("dis-windows-0", None, DIS + ["--windows", "0"]),
    ("dis-gain", None, DIS + ["--min-gap-gain", "1.5"]),
    ("dis-model-ext", _w("m.txt", "x"), ["discover", "m.txt", "rig.csv", "-o", "rep"]),
    ("dis-out-file", None, ["discover", "joint.json", "rig.csv", "--mass", "2", "-o", "rig.csv"]),
    ("dis-out-holds-model", _w("rep/joint.json", json.dumps(JOINT)),
     ["discover", "rep/joint.json", "rig.csv", "--mass", "2", "-o", "rep"]),
    ("dis-out-holds-joint-of-boom", None, ["discover", "boom.toml", "rig.csv", "-o", "."]),
    ("dis-no-test-mass", None, ["discover", "joint.json", "rig.csv", "-o", "rep"]),
    ("dis-mass-tiny-diverges", None, ["discover", "joint.json", "rig.csv", "--mass", "1e-30", "-o", "rep"]),
    ("dis-effect-unknown", None, DIS + ["--effects", "magic"]),
    # --- case and the dispatcher
    ("case-unknown", None, ["case", "nonesuch"]),
    ("verb-unknown", None, ["nonesuch"]),
    ("flag-unknown", None, ["modes", "boom.toml", "--colour"]),
]
CASES = [c for c in CASES if c is not None]


def test_battery_is_large_and_distinct():
    ids = [c[0] for c in CASES]
    assert len(ids) == len(set(ids))
    assert len(ids) >= 100


@pytest.mark.parametrize(("setup", "argv"), [c[1:] for c in CASES], ids=[c[0] for c in CASES])
def test_hostile_input_is_one_line_exit_2_and_writes_nothing(work, capsys, setup, argv):
    if setup is not None:
        setup(work)
    before = _snapshot(work)
    tic = time.perf_counter()
    try:
        code = main(argv)
    except SystemExit as exc:  # argparse usage errors
        code = exc.code
    elapsed = time.perf_counter() - tic
    err = capsys.readouterr().err
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert code == 2, err
    assert len(lines) == 1, err
    assert "Traceback" not in err and "internal error" not in err
    assert elapsed < 30.0
    assert _snapshot(work) == before


# --- regressions of the friendlier items and of the cases a process is needed for ---------


def _cli(*argv, timeout=60, **kw):
    env = dict(os.environ, PYTHONPATH=str(ROOT), MPLBACKEND="Agg")
    return subprocess.run([sys.executable, "-m", "cases.cli", *argv], capture_output=True,
                          text=True, timeout=timeout, env=env, **kw)


def test_fifo_record_is_refused_without_hanging(work):
    os.mkfifo(work / "pipe.csv")
    r = _cli("identify", str(work / "pipe.csv"), "-o", str(work / "o.json"), timeout=30)
    assert r.returncode == 2 and "FIFO" in r.stderr and len(r.stderr.splitlines()) == 1
    assert not (work / "o.json").exists()


def test_ctrl_c_stops_simulate_within_a_second_and_keeps_outputs(work):
    (work / "resp.csv").write_text("old\n")
    with subprocess.Popen([sys.executable, "-m", "cases.cli", "simulate", "boom.toml",
                           "--t-end", "400", "--dt", "1e-5", "--output-interval", "0.01",
                           "-o", "resp.csv"], cwd=work, stderr=subprocess.PIPE, text=True,
                          env=dict(os.environ, PYTHONPATH=str(ROOT), MPLBACKEND="Agg")) as p:
        time.sleep(8.0)
        assert p.poll() is None, p.stderr.read()
        tic = time.perf_counter()
        p.send_signal(signal.SIGINT)
        p.wait(timeout=10)
        stopped = time.perf_counter() - tic
        err = p.stderr.read()
    assert stopped < 1.0, stopped
    assert p.returncode == 130 and "interrupted" in err
    assert (work / "resp.csv").read_text() == "old\n"
    assert not [q for q in work.iterdir() if q.name.startswith(".forcestate-")]


def test_internal_error_is_exit_3_one_line_and_traceback_only_with_debug(work, capsys, monkeypatch):
    from cases import cli as climod

    def bug(args):
        raise RuntimeError("a bug")
    monkeypatch.setattr(climod, "build_parser", _patched_parser(climod.build_parser, bug))
    code = climod.main(["modes", "boom.toml"])
    err = capsys.readouterr().err
    assert code == 3 and len(err.splitlines()) == 1 and "internal error" in err and "report" in err
    code = climod.main(["--debug", "modes", "boom.toml"])
    err = capsys.readouterr().err
    assert code == 3 and "Traceback" in err


def _patched_parser(build, fn):
    def patched():
        parser = build()
        for action in parser._subparsers._group_actions:
            action.choices["modes"].set_defaults(func=fn)
        return parser
    return patched


def test_header_with_trailing_comma_and_bom_are_read(work):
    from joints.io.recordio import load_record
    from structure.simulate.loads import load_forces_csv

    text = _record_text()
    lines = text.splitlines()
    (work / "tc.csv").write_text("\n".join([lines[0] + ","] + [ln + "," for ln in lines[1:]]) + "\n")
    a, b = load_record(work / "tc.csv"), load_record(work / "rig.csv")
    assert np.array_equal(a.force, b.force)
    (work / "bom.csv").write_bytes("\ufefft,force[1]\n0,1\n1,2\n".encode())
    assert load_forces_csv(work / "bom.csv").nodes == (1,)


def test_fs_and_columns_make_a_record(work):
    from joints.io.recordio import load_record, parse_columns

    (work / "nt.csv").write_text("F,disp\n" + "".join(f"{i},{i * 2}\n" for i in range(10)))
    r = load_record(work / "nt.csv", fs=100.0, columns=parse_columns("force=F,x=disp"))
    assert np.allclose(r.t, np.arange(10) / 100.0) and r.x[3] == 6.0


def test_boom_without_gravity_is_g_0_and_says_so(work, capsys):
    from structure.boomfile import gravity_note, load_boom

    (work / "b0.toml").write_text(BOOM.replace("[gravity]\ng = 9.81\n", ""))
    assert load_boom(work / "b0.toml").g == 0.0
    assert "no [gravity]" in gravity_note(work / "b0.toml")
    assert main(["modes", "b0.toml"]) == 0
    assert "no [gravity]" in capsys.readouterr().err


def test_simulate_steps_land_on_t_end_and_take_a_records_force(work, capsys):
    assert main(["simulate", "boom.toml", "--t-end", "1", "-o", "r.csv", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["t_end"] == pytest.approx(1.0, abs=1e-12)
    # a single-joint record drives node 1, its last time is the default t_end
    assert main(["simulate", "boom.toml", "--input", "rig.csv", "-o", "r2.csv", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    t_last = float(_record_text().strip().splitlines()[-1].split(",")[0])
    assert out["t_end"] == pytest.approx(t_last, rel=1e-12)
    # a t_end with ten digits, a fraction of a sample past the last time, is accepted
    assert main(["simulate", "boom.toml", "--input", "rig.csv", "--t-end", f"{t_last + 1e-4:.10g}",
                 "-o", "r3.csv"]) == 0
    capsys.readouterr()
    # a one-node boom starts from the record's first sample of x, v
    (work / "one.toml").write_text('[boom]\nbase = "fixed"\n[[boom.node]]\nmass = 2.0\n'
                                   'k = 1000.0\nc = 2.0\n')
    assert main(["simulate", "one.toml", "--input", "rig.csv", "--start-from-input",
                 "-o", "r4.csv"]) == 0
    row = (work / "r4.csv").read_text().splitlines()[1].split(",")
    first = _record_text().splitlines()[1].split(",")
    assert float(row[1]) == float(first[2]) and float(row[2]) == float(first[3])


def test_tangent_of_a_huge_cubic_at_zero_is_its_linear_part():
    from joints.laws.surface import Surface
    from joints.laws.terms import Cubic, Linear
    from joints.linearize.linearization import tangent

    lin = tangent(Surface((Linear(k=5.0, c=0.0), Cubic(k3=1e308))), 0.0, 0.0)
    assert lin.k == 5.0


def test_linear_table_without_std_gives_no_damping_warnings(work, capsys):
    x = np.linspace(-1e-3, 1e-3, 100)
    v = np.linspace(-0.1, 0.1, 100)
    f = (1e4 * x[:, None] + 2.0 * v[None, :]).tolist()
    (work / "t.json").write_text(_table(x.tolist(), v.tolist(), f))
    assert main(["linearize", "t.json"]) == 0
    assert "df/dv" not in capsys.readouterr().err


def test_unstable_boom_is_named_unstable(work, capsys):
    (work / "neg.toml").write_text(BOOM.replace('joint = "joint.json"',
                                                'terms = [{type = "linear", k = -500.0, c = 0.1}]'))
    assert main(["modes", "neg.toml"]) == 0
    out = capsys.readouterr().out
    assert "UNSTABLE" in out and "negative stiffness" in out and "inf" not in out
    # earth-orbit names it in both states, on stderr and in its JSON
    assert main(["earth-orbit", "neg.toml"]) == 0
    err = capsys.readouterr().err
    assert "earth: mode" in err and "UNSTABLE" in err and "negative stiffness" in err
    assert main(["earth-orbit", "neg.toml", "--json"]) == 0
    import json

    d = json.loads(capsys.readouterr().out)
    assert any("UNSTABLE" in w for w in d["warnings"])


def test_identify_then_plot_writes_everything_and_an_existing_folder_keeps_its_files(work, capsys):
    (work / "figs").mkdir()
    (work / "figs" / "mine.txt").write_text("keep")
    assert main(["identify", "rig.csv", "--mass", "2", "-o", "j2.json", "--plot", "figs"]) == 0
    names = sorted(p.name for p in (work / "figs").iterdir())
    assert names == ["mine.txt", "projection.png", "residual.png", "surface.png"]
    assert not [q for q in work.iterdir() if q.name.startswith(".forcestate-")]


def test_hdf5_and_tdms_records_name_their_extra_when_missing(work, capsys):
    import importlib.util

    for suffix, module, extra in ((".h5", "h5py", "hdf5"), (".tdms", "nptdms", "tdms")):
        (work / f"r{suffix}").write_bytes(b"\x89HDF\r\n\x1a\n" if suffix == ".h5" else b"TDSm")
        code = main(["identify", f"r{suffix}", "-o", "o.json"])
        err = capsys.readouterr().err
        assert code == 2 and len(err.splitlines()) == 1
        if importlib.util.find_spec(module) is None:
            assert f"forcestate[{extra}]" in err



def test_ctrl_c_stops_discover_within_a_second_and_keeps_the_report_folder(work):
    (work / "big.csv").write_text(_record_text(40000, 1000.0))
    (work / "rep").mkdir()
    (work / "rep" / "report.json").write_text('{"old": true}\n')
    before = _snapshot(work / "rep")
    with subprocess.Popen([sys.executable, "-m", "cases.cli", "discover", "joint.json", "big.csv",
                           "--mass", "2", "-o", "rep"], cwd=work, stderr=subprocess.PIPE,
                          stdout=subprocess.DEVNULL, text=True,
                          env=dict(os.environ, PYTHONPATH=str(ROOT), MPLBACKEND="Agg")) as p:
        time.sleep(5.0)
        assert p.poll() is None, p.stderr.read()
        tic = time.perf_counter()
        p.send_signal(signal.SIGINT)
        p.wait(timeout=10)
        stopped = time.perf_counter() - tic
        err = p.stderr.read()
    assert stopped < 1.0, stopped
    assert p.returncode == 130 and "interrupted" in err
    assert _snapshot(work / "rep") == before
    assert not [q for q in work.iterdir() if q.name.startswith(".forcestate-")]


def test_discover_report_never_holds_inf_or_nan():
    from cases.cli.discover import _finite

    out = _finite({"gap": {"overall": float("inf"), "x": 0.5}, "steps": [{"k": float("nan")}]})
    assert out["gap"] == {"overall": None, "x": 0.5} and out["steps"] == [{"k": None}]
    assert len(out["non_finite"]) == 2 and "gap.overall" in out["non_finite"][0]
    json.dumps(out, allow_nan=False)
