"""The FMU under hostile call sequences (double free, foreign and crafted states, huge and
non-finite steps and values), also under valgrind; and the export / cosim verbs on inputs
that must not be destroyed or leave anything behind."""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
import time
import zipfile
from pathlib import Path

import numpy as np
import pytest

from export.build import fmi_headers_dir
from export.package import export_fmu
from joints.laws.surface import Surface
from joints.laws.terms import Coulomb, Linear
from structure.boom import Boom, Link

HERE = Path(__file__).resolve().parent
CLI = (sys.executable, "-m", "cases.cli")


def _boom(k: float) -> Boom:
    return Boom((1.0, 0.5), (Link(Surface((Linear(k=k, c=1.5), Coulomb(fc=2.0, v_slip=0.01)))),
                             Link(Surface((Linear(k=2500.0, c=0.8),)), kind="linear")))


@pytest.fixture(scope="module")
def pair(tmp_path_factory):
    """``pair(fmi) -> (dirA, mdA, dirB, mdB)``: two extracted FMUs of equal sizes."""
    from fmpy import read_model_description

    root = tmp_path_factory.mktemp("hostile")
    made: dict[int, tuple] = {}

    def get(fmi: int):
        if fmi not in made:
            out = []
            for name, k in (("a", 4000.0), ("b", 4100.0)):
                fmu = export_fmu(_boom(k), root / f"{name}{fmi}.fmu", fmi=fmi, step=1e-4).path
                with zipfile.ZipFile(fmu) as zf:
                    zf.extractall(root / f"{name}{fmi}")
                out += [root / f"{name}{fmi}", read_model_description(str(fmu))]
            made[fmi] = tuple(out)
        return made[fmi]
    return get


def _harness(tmp: Path, fmi: int) -> Path:
    exe = tmp / f"hostile{fmi}"
    subprocess.run(["cc", "-g", "-O0", "-std=c99", "-Wall", f"-DFMI={fmi}", "-I",
                    str(fmi_headers_dir()), "-o", str(exe), str(HERE / "fmu_hostile.c"), "-ldl",
                    "-lm"], check=True, capture_output=True)
    return exe


def _args(pair, fmi: int) -> list[str]:
    da, ma, db, mb = pair(fmi)
    plat = "linux64" if fmi == 2 else "x86_64-linux"
    vr = {v.name: v.valueReference for v in ma.modelVariables}
    return [str(da / "binaries" / plat / "boom.so"), ma.guid,
            str(db / "binaries" / plat / "boom.so"), mb.guid,
            str(vr["x[1]"]), str(vr["force[1]"]), str(vr["mass[1]"]),
            str(vr["link[1].coulomb.fc"]), "4"]


@pytest.mark.parametrize("fmi", [2, 3])
def test_hostile_call_sequences_are_refused_and_the_host_survives(pair, tmp_path, fmi):
    assert pair(fmi)[1].guid != pair(fmi)[3].guid
    proc = subprocess.run([str(_harness(tmp_path, fmi)), *_args(pair, fmi)],
                          capture_output=True, text=True, timeout=60)
    failed = [ln for ln in proc.stdout.splitlines() if ln.startswith("FAIL")]
    assert proc.returncode == 0 and not failed, proc.stdout + proc.stderr
    assert proc.stdout.count("\nok ") >= 50


@pytest.mark.skipif(shutil.which("valgrind") is None, reason="valgrind is not installed")
@pytest.mark.parametrize("fmi", [2, 3])
def test_hostile_call_sequences_are_valgrind_clean(pair, tmp_path, fmi):
    proc = subprocess.run(["valgrind", "--leak-check=full", "--show-leak-kinds=definite",
                           "--errors-for-leak-kinds=definite", "--error-exitcode=99",
                           str(_harness(tmp_path, fmi)), *_args(pair, fmi)],
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stdout[-1500:] + proc.stderr[-3000:]
    assert "ERROR SUMMARY: 0 errors" in proc.stderr
    assert "definitely lost: 0 bytes" in proc.stderr or "no leaks are possible" in proc.stderr


def test_fmpy_double_free_and_foreign_state(pair):
    """Through fmpy as a host would: a second freeInstance and another FMU's state."""
    from fmpy.fmi1 import FMICallException
    from fmpy.fmi2 import FMU2Slave

    da, ma, db, mb = pair(2)
    a = FMU2Slave(guid=ma.guid, unzipDirectory=str(da), modelIdentifier="boom")
    b = FMU2Slave(guid=mb.guid, unzipDirectory=str(db), modelIdentifier="boom")
    for f in (a, b):
        f.instantiate()
        f.setupExperiment(startTime=0.0)
        f.enterInitializationMode()
        f.exitInitializationMode()
    sb = b.getFMUstate()
    with pytest.raises(FMICallException):
        a.setFMUstate(sb)
    b.freeFMUstate(sb)
    a.doStep(0.0, 1e-3)
    with pytest.raises(FMICallException):
        a.doStep(1e-3, 1e20)
    a.doStep(1e-3, 1e-3)
    comp = a.component
    a.fmi2FreeInstance(comp)
    a.fmi2FreeInstance(comp)  # would abort the process with a double free
    a.freeLibrary()
    b.terminate()
    b.freeInstance()


# -- the command line --------------------------------------------------------------------------
OSC = """\
[boom]
base = "fixed"
[[boom.node]]
mass = 1.0
{link}
[gravity]
g = 0.0
"""


def run(argv: list[str], cwd: Path | None = None, timeout: float = 60.0):
    env = {**os.environ, "PYTHONPATH": str(HERE.parent)}
    return subprocess.run([*CLI, *argv], capture_output=True, text=True, env=env, cwd=cwd,
                          timeout=timeout)


def one_line_exit_2(proc, *needles: str) -> str:
    assert proc.returncode == 2, (proc.returncode, proc.stderr)
    err = proc.stderr.strip()
    assert len(err.splitlines()) == 1 and "Traceback" not in proc.stderr, proc.stderr
    for n in needles:
        assert n in err, err
    return err


def snapshot(folder: Path) -> dict[str, bytes]:
    return {str(p.relative_to(folder)): (p.read_bytes() if p.is_file() else b"<dir>")
            for p in sorted(folder.rglob("*"))}


@pytest.fixture(scope="module")
def osc(tmp_path_factory):
    """A 1 kg, 1 N/m oscillator: boom file, its joint file, and its FMU."""
    from joints.io.jointfile import Joint, save_joint

    d = tmp_path_factory.mktemp("osc")
    save_joint(Joint(surface=Surface((Linear(k=1.0, c=0.0),))), d / "j.json")
    (d / "osc.toml").write_text(OSC.format(link='joint = "j.json"'))
    proc = run(["export", str(d / "osc.toml"), "-o", str(d / "osc.fmu"), "--step", "1e-2"])
    assert proc.returncode == 0, proc.stderr
    t = np.linspace(0.0, 2.0, 21)
    np.savetxt(d / "f.csv", np.column_stack([t, np.ones_like(t)]), delimiter=",",
               header="t,force[1]", comments="")
    return d


def test_cosim_refuses_a_step_that_cannot_be_substepped(osc, tmp_path):
    before = snapshot(tmp_path)
    proc = run(["cosim", str(osc / "osc.fmu"), "--t-end", "1e20", "--step", "1e20",
                "-o", str(tmp_path / "r.csv")])
    one_line_exit_2(proc, "1e+20", "sub-steps")
    assert snapshot(tmp_path) == before


@pytest.mark.parametrize("target", ["fmu", "link", "input"])
def test_cosim_output_naming_an_input_is_refused(osc, tmp_path, target):
    os.symlink(osc / "osc.fmu", tmp_path / "link.fmu")
    dst = {"fmu": osc / "osc.fmu", "link": tmp_path / "link.fmu", "input": osc / "f.csv"}[target]
    before = snapshot(osc)
    proc = run(["cosim", str(osc / "osc.fmu"), "--input", str(osc / "f.csv"), "--t-end", "1",
                "--step", "0.1", "-o", str(dst)])
    one_line_exit_2(proc, "-o")
    assert snapshot(osc) == before


@pytest.mark.parametrize("target", ["boom", "joint", "link"])
def test_export_output_naming_an_input_is_refused(osc, tmp_path, target):
    # the output must end in .fmu: inputs named *.fmu
    d = tmp_path / "in"
    d.mkdir()
    shutil.copy(osc / "j.json", d / "j.fmu")
    (d / "b.fmu").write_text(OSC.format(link='joint = "j.fmu"'))
    os.symlink(d / "b.fmu", tmp_path / "l.fmu")
    dst = {"boom": d / "b.fmu", "joint": d / "j.fmu", "link": tmp_path / "l.fmu"}[target]
    before = snapshot(tmp_path)
    proc = run(["export", str(d / "b.fmu"), "-o", str(dst)])
    one_line_exit_2(proc, "-o")
    assert snapshot(tmp_path) == before


def test_export_with_a_failing_compiler_leaves_nothing(osc, tmp_path):
    cache = tmp_path / "cache"
    bad_cc = tmp_path / "badcc"
    bad_cc.write_text("#!/bin/sh\necho 'error: this compiler always fails' >&2\nexit 1\n")
    bad_cc.chmod(0o755)
    out = tmp_path / "out"
    out.mkdir()
    env_tmp = tmp_path / "tmp"
    env_tmp.mkdir()
    env = {**os.environ, "PYTHONPATH": str(HERE.parent), "CC": str(bad_cc),
           "FORCESTATE_CACHE": str(cache), "TMPDIR": str(env_tmp)}
    proc = subprocess.run([*CLI, "export", str(osc / "osc.toml"), "-o", str(out / "n" / "x.fmu"),
                           "--step", "1e-2"], capture_output=True, text=True, env=env)
    one_line_exit_2(proc, "compiler")
    assert not cache.exists() or snapshot(cache) == {}
    assert snapshot(out) == {} and snapshot(env_tmp) == {}


def test_cosim_removes_its_extraction_folder_on_error(osc, tmp_path):
    env_tmp = tmp_path / "tmp"
    env_tmp.mkdir()
    env = {**os.environ, "PYTHONPATH": str(HERE.parent), "TMPDIR": str(env_tmp)}
    for extra in (["--set", "mass[1]=-1"], ["--set", "nosuch=1"], []):
        proc = subprocess.run([*CLI, "cosim", str(osc / "osc.fmu"), "--t-end", "0.5",
                               "--step", "0.1", "-o", str(tmp_path / "r.csv"), *extra],
                              capture_output=True, text=True, env=env)
        assert proc.returncode == (0 if not extra else 2), proc.stderr
        assert snapshot(env_tmp) == {}, extra


@pytest.mark.parametrize("damage", ["no-library", "other-platform"])
def test_fmu_without_its_library_is_one_clear_line(osc, tmp_path, damage):
    src = osc / "osc.fmu"
    dst = tmp_path / "d.fmu"
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(dst, "w") as zout:
        for item in zin.infolist():
            if item.filename.startswith("binaries/"):
                if damage == "other-platform":
                    zout.writestr(item.filename.replace("linux64", "win64")
                                  .replace(".so", ".dll"), zin.read(item))
                continue
            zout.writestr(item, zin.read(item))
    env_tmp = tmp_path / "tmp"
    env_tmp.mkdir()
    env = {**os.environ, "PYTHONPATH": str(HERE.parent), "TMPDIR": str(env_tmp)}
    proc = subprocess.run([*CLI, "cosim", str(dst), "--t-end", "0.5", "--step", "0.1",
                           "-o", str(tmp_path / "r.csv")], capture_output=True, text=True,
                          env=env)
    one_line_exit_2(proc, "binaries/linux64/osc.so")
    assert not (tmp_path / "r.csv").exists() and snapshot(env_tmp) == {}


def test_cosim_stops_within_a_second_of_ctrl_c_and_keeps_outputs(osc, tmp_path):
    out = tmp_path / "r.csv"
    out.write_text("precious\n")
    env_tmp = tmp_path / "tmp"
    env_tmp.mkdir()
    env = {**os.environ, "PYTHONPATH": str(HERE.parent), "TMPDIR": str(env_tmp)}
    # 1e9 s of a 1e-2 s step in communication steps of 1e6 s: 1e8 sub-steps each, minutes
    proc = subprocess.Popen([*CLI, "cosim", str(osc / "osc.fmu"), "--t-end", "1e9",
                             "--step", "1e6", "-o", str(out)], env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 30
    while not any(env_tmp.iterdir()) and time.monotonic() < deadline:
        time.sleep(0.05)  # the run has started when its extraction folder exists
    time.sleep(1.0)
    assert proc.poll() is None
    t0 = time.monotonic()
    proc.send_signal(signal.SIGINT)
    try:
        _, err = proc.communicate(timeout=10)
    finally:
        proc.kill()
    waited = time.monotonic() - t0
    assert waited < 1.0, waited
    assert proc.returncode == 130 and "Traceback" not in err, err
    assert out.read_text() == "precious\n"
    assert snapshot(env_tmp) == {}


@pytest.mark.parametrize("fmi", [2, 3])
def test_a_chunked_long_step_gives_the_result_of_one_dostep(pair, fmi, monkeypatch):
    """Long communication steps are passed as several doStep calls (for Ctrl-C); the FMU
    cuts each into the sub-steps of the whole step and ramped inputs restart at their value,
    so the response is that of one doStep to round-off."""
    import export.cosim as cs
    from structure.simulate.loads import Sampled

    fmu = Path(str(pair(fmi)[0]) + ".fmu")
    t = np.linspace(0.0, 2.0, 5)
    load = Sampled(t, (20 * np.sin(3 * t))[:, None], (2,))
    rec = ["boom.x[1]", "boom.x[2]", "boom.v[2]"]

    def go(chunk: int):
        monkeypatch.setattr(cs, "CHUNK_START", chunk)
        monkeypatch.setattr(cs, "CHUNK_SECONDS", 1e-9)  # keep the chunks small
        r = cs.cosimulate([cs.FmuComponent(fmu, "boom")], [], 2.0, 0.5, load=load,
                          load_target="boom", ramp=True, record=rec)
        assert r.success, r.message
        return r.values

    whole, pieces = go(10**8), go(777)  # 5000 sub-steps per communication step
    scale = np.max(np.abs(whole), axis=0)
    assert np.all(scale > 0)
    # round-off of the restarted ramp and time sums only (far below any physical tolerance)
    np.testing.assert_allclose(pieces, whole, rtol=0, atol=1e-11 * scale.max())
