"""Simulation-error refinement (structure.refine): exact recovery, rig records, CLI."""

import json
import math

import numpy as np
import pytest

from cases.cli import main
from joints.errors import InputError
from joints.io.jointfile import Joint, TestMass, load_joint, save_joint
from joints.io.record import Record
from joints.io.recordio import save_record
from joints.laws.surface import Surface
from joints.laws.terms import Coulomb, Cubic, Linear
from structure.discover.compare import rig_boom
from structure.refine import params as P
from structure.refine.fit import refine
from structure.refine.segments import split, upsample
from structure.refine.stats import correlation_time, nrmse
from structure.simulate.integrate import simulate
from structure.simulate.loads import Sampled
from tests.closeness import (
    REFINE_EXACT_REL,
    REFINE_RIG_C_REL,
    REFINE_RIG_K3_REL,
    REFINE_RIG_NEARER,
)

FS = 500.0


def _record(law, mass, n=3000, seed=0, noise=0.0):
    """A record simulated from ``law`` by RK4 with 8 steps per sample (linear force)."""
    rng = np.random.default_rng(seed)
    t = np.arange(n) / FS
    f = sum(a * np.sin(2 * np.pi * fr * t + ph) for a, fr, ph in
            zip(rng.uniform(2, 6, 6), (2.0, 5.0, 9.0, 13.0, 21.0, 34.0), rng.uniform(0, 6, 6), strict=True))
    r = simulate(rig_boom(law, mass), Sampled(t, f[:, None], (1,)), float(t[-1]),
                 dt=1 / (8 * FS), output_interval=1 / FS, energy=False)
    x, v = r.x[:, 0], r.v[:, 0]
    if noise:
        x = x + rng.normal(0, noise * np.std(x), n)
    return Record(t, f, x, v)


TRUE = Surface((Linear(k=6000.0, c=4.0), Cubic(k3=2e8)))


def test_exact_recovery_with_mass_and_states():
    rec = _record(TRUE, 1.5)
    start = Surface((Linear(k=6400.0, c=3.0), Cubic(k3=1.6e8)))
    ref = refine(start, 1.4, rec, estimate_mass=True, n_segments=5, substeps=8, interp="linear")
    truth = np.array([6000.0, 4.0, 2e8, 1.5])
    assert ref.names == ("linear.k", "linear.c", "cubic.k3", "test_mass")
    assert np.max(np.abs(ref.values / truth - 1)) < REFINE_EXACT_REL
    assert ref.objective_end < 1e-6 * ref.objective_start
    assert ref.segments_after.nrmse_x < ref.segments_before.nrmse_x
    assert ref.free_after.nrmse_x < 1e-5 < ref.free_before.nrmse_x
    assert ref.segments_after.nrmse_v is not None   # v measured: fitted and reported
    assert ref.law.terms[0].std["k"] >= 0 and ref.mass_std >= 0


def test_refinement_never_raises_its_objective_and_covers_the_truth():
    # noisy record from the truth, starting there: the objective can only go down, and the
    # truth lies within a few reported standard errors
    rec = _record(TRUE, 1.5, seed=3, noise=0.01).replace(v=None)
    ref = refine(TRUE, 1.5, rec, estimate_mass=True, n_segments=4, substeps=8, interp="linear")
    assert ref.objective_end <= ref.objective_start
    assert ref.segments_after.nrmse_v is None       # v derived: only x fitted
    z = (ref.values - np.array([6000.0, 4.0, 2e8, 1.5])) / ref.std
    assert np.all(np.abs(z) < 5), z
    assert ref.correlation_time >= 1.0


def test_nonnegative_parameters_stay_feasible_and_zero_ones_are_held():
    law = Surface((Linear(k=6000.0, c=4.0), Coulomb(fc=0.05, v_slip=0.0)))
    p = P.surface_parameters(law, 1.5, False)
    assert p.names == ("linear.k", "linear.c", "coulomb.fc")
    assert p.lower[2] == 0.0 and "coulomb.v_slip (zero, without a scale)" in p.held
    rec = _record(Surface((Linear(k=6000.0, c=4.0),)), 1.5)
    ref = refine(law, 1.5, rec, n_segments=3, substeps=8, interp="linear")
    assert ref.values[2] >= 0.0 and ref.objective_end <= ref.objective_start
    with pytest.raises(InputError, match="unknown parameter"):
        P.surface_parameters(law, 1.5, False, hold=["linear.q"])


def test_table_correction_is_smooth_and_lowers_the_error():
    from joints.identify.fsmap import force_state_map

    rec = _record(TRUE, 1.5)
    a = np.gradient(rec.v, rec.t)
    fmap = force_state_map(rec.x, rec.v, rec.force - 1.5 * a, 12, min_count=1, mass=1.5)
    table = fmap.to_table(extrapolation="linear")
    ref = refine(table, 1.5, rec, n_segments=4, substeps=8, interp="linear", max_nfev=8)
    assert ref.objective_end < ref.objective_start
    assert ref.law.force_grid.shape == table.force_grid.shape
    assert len(ref.names) == P.TABLE_GRID[0] * P.TABLE_GRID[1]


def test_segments_and_upsampling():
    t = np.arange(400) / FS
    f = np.sin(2 * np.pi * 60.0 * t)
    fine = upsample(f, 4, "bandlimited")
    tf = np.arange(fine.size) / (4 * FS)
    mid = slice(300, -300)
    assert np.max(np.abs(fine[mid] - np.sin(2 * np.pi * 60.0 * tf[mid]))) < 1e-4
    seg = split(t, f, f, f, False, n_segments=4, substeps=4)
    assert seg.starts.tolist() == [0, 100, 200, 300] and seg.stops[-1] == 400
    with pytest.raises(InputError, match="not both"):
        split(t, f, f, f, False, n_segments=2, segment_length=0.1)
    with pytest.raises(InputError, match="shorter than"):
        split(t, f, f, f, False, n_segments=100)


def test_stats():
    rng = np.random.default_rng(1)
    assert correlation_time(rng.normal(size=20000)) < 1.1
    smooth = np.convolve(rng.normal(size=20000), np.ones(10) / 10, mode="same")
    assert 6 < correlation_time(smooth) < 14
    x = np.sin(np.linspace(0, 20, 500)) + 2.0
    assert nrmse(x + 0.1, x) == pytest.approx(0.1 / np.sqrt(np.mean(x ** 2)))


def _rig(seed, mass=2.0):
    from joints.measure.instruments import paper_instruments
    from joints.rig import CubicSpring, Flexure, Rig, run_rig
    from joints.rig.drives import BandLimitedRandom

    k = mass * (2 * math.pi * 11.0) ** 2
    c = 2 * 0.02 * math.sqrt(k * mass)
    rig = Rig(mass=mass, elements=(Flexure(k=k, c=c), CubicSpring(k3=4e8)))
    inst = paper_instruments(seed=seed, noise_rel=0.01, max_delay=0.0, gain_error=0.0,
                             accel_drift=None)
    run = run_rig(rig, BandLimitedRandom(rms=5.0, f_lo=1.0, f_hi=70.0, duration=30.0,
                                         seed=5 + seed), inst, fs=250.0, duration=30.0,
                  seed=2 + seed)
    return run.record.replace(v=None, a=None), {"linear.k": k, "linear.c": c,
                                                "cubic.k3": 4e8, "test_mass": mass}


def rig_errors(seed):
    """Largest relative parameter errors of the force-state fit and of its refinement."""
    from joints.identify.pipeline import identify

    rec, truth = _rig(seed)
    ident = identify(rec, terms=["linear", "cubic"])
    ref = refine(ident.fit.surface, ident.mass, ident.record, estimate_mass=True)
    tv = np.array([truth[n] for n in ref.names])
    return np.abs(ref.start / tv - 1), np.abs(ref.values / tv - 1), ref


@pytest.mark.slow   # ~30 s a seed on a shared machine
@pytest.mark.parametrize("seed", [1, 2, 3])
def test_rig_at_3p5x_bandwidth_ends_nearer_the_truth(seed):
    # only t, force, x at fs 250 Hz with force content to 70 Hz and 1 % noise, the mass
    # estimated: the force-state fit is biased by the derivatives, the refinement is not
    before, after, ref = rig_errors(seed)
    assert ref.objective_end <= ref.objective_start
    assert after.max() <= before.max()
    assert after.max() < REFINE_RIG_NEARER * before.max(), (before, after)
    assert after[1] < REFINE_RIG_C_REL and after[2] < REFINE_RIG_K3_REL


def _files(tmp_path):
    rec = _record(TRUE, 1.5, seed=4, noise=0.002)
    save_record(rec.replace(a=None), tmp_path / "rec.csv")
    start = Surface((Linear(k=6300.0, c=3.5), Cubic(k3=1.8e8)))
    save_joint(Joint(surface=start, test_mass=TestMass(1.45, 0.01)), tmp_path / "j.json")
    return tmp_path / "j.json", tmp_path / "rec.csv"


def test_cli_refine(tmp_path, capsys):
    j, r = _files(tmp_path)
    out = tmp_path / "j2.json"
    assert main(["refine", str(j), str(r), "-o", str(out), "--segments", "4", "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert d["joint_file"] == str(out) and d["mass"]["estimated"]
    assert d["objective_end"] <= d["objective_start"]
    assert d["segments"]["after"]["nrmse_x"] < d["segments"]["before"]["nrmse_x"]
    got = load_joint(out)
    assert got.surface.terms[0].k == pytest.approx(6000.0, rel=1e-3)
    assert got.test_mass.value == pytest.approx(1.5, rel=3e-3)   # 0.2 % noise on x
    assert "covariance" in got.meta["refine"]
    assert main(["refine", str(j), str(r), "-o", str(out), "--mass", "1.5"]) == 0
    assert "whole record from its measured start" in capsys.readouterr().out


@pytest.mark.parametrize("argv, msg", [
    (["--segments", "0"], "--segments"),
    (["--segments", "2", "--segment-length", "1"], "not both"),
    (["--mass", "-1"], "--mass"),
])
def test_cli_refine_bad_input(tmp_path, capsys, argv, msg):
    j, r = _files(tmp_path)
    out = tmp_path / "o.json"
    assert main(["refine", str(j), str(r), "-o", str(out), *argv]) == 2
    err = capsys.readouterr().err
    assert msg in err and err.count("\n") == 1 and not out.exists()


def test_cli_refine_refuses_an_input_as_output(tmp_path, capsys):
    j, r = _files(tmp_path)
    before = j.read_text()
    assert main(["refine", str(j), str(r), "-o", str(j)]) == 2
    assert "is an input" in capsys.readouterr().err and j.read_text() == before


@pytest.mark.slow   # a rig record identified and refined through the CLI, ~20 s
def test_cli_identify_refine(tmp_path, capsys):
    rec, _ = _rig(1)
    save_record(rec, tmp_path / "rig.csv")
    out = tmp_path / "j.json"
    assert main(["identify", str(tmp_path / "rig.csv"), "--terms", "linear,cubic", "--refine",
                 "-o", str(out), "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert d["refine"]["objective_end"] <= d["refine"]["objective_start"]
    got = load_joint(out)
    k = {p["name"]: p["value"] for p in d["refine"]["parameters"]}["linear.k"]
    assert got.surface.terms[0].k == k and got.table is not None
    assert main(["identify", str(tmp_path / "rig.csv"), "--segments", "3", "-o",
                 str(out)]) == 2
