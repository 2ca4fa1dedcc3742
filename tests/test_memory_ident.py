"""The memory diagnostic and the path fit of memory laws (joints.identify.memory), on
synthetic records whose force is known along the path."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from joints.errors import InputError
from tests.closeness import JENKINS_PATH_AGREE, MEMORY_SYNTH_REL, MEMORY_SYNTH_SHAPE_REL

FS = 2000.0
MASS = 2.0


def _path(duration=6.0, f0=5.0, amp=2e-3, multisine=False):
    """x(t) with a slowly breathing amplitude (successive loops cross each other's states)."""
    t = np.arange(0.0, duration, 1.0 / FS)
    if multisine:
        parts = [(amp, f0, 0.0), (0.4 * amp, 3.1 * f0, 1.0), (0.15 * amp, 7.3 * f0, 2.0)]
    else:
        parts = [(amp, f0, 0.0)]
    env = 0.55 + 0.45 * np.sin(2 * np.pi * t / 2.123)
    denv = 0.45 * 2 * np.pi / 2.123 * np.cos(2 * np.pi * t / 2.123)
    d2env = -0.45 * (2 * np.pi / 2.123) ** 2 * np.sin(2 * np.pi * t / 2.123)
    x = v = a = 0.0
    for A, f, ph in parts:
        w = 2 * np.pi * f
        s, c = np.sin(w * t + ph), np.cos(w * t + ph)
        x = x + A * env * s
        v = v + A * (denv * s + env * w * c)
        a = a + A * (d2env * s + 2 * denv * w * c - env * w * w * s)
    return t, x, v, a


def _record(kind, seed=0, noise=0.005, **kw):
    from joints.identify.memory import maxwell_state, play
    from joints.io.record import Record

    t, x, v, a = _path(multisine=kind == "maxwell", **kw)
    f = 9000.0 * x
    if kind == "jenkins":
        f = f + 1.5e4 * play(x, 4.0 / 1.5e4)
    elif kind == "maxwell":
        f = f + 4000.0 * maxwell_state(t, x, 0.01)
    elif kind in ("iwan", "bouc_wen"):
        from joints.identify.memory import path_force

        f = f + path_force(_law(kind), t, x)
    elif kind == "memoryless":
        f = f + 3.0 * np.clip(v / 0.02, -1, 1) + 2e8 * x**3
    F = MASS * a + f
    rng = np.random.default_rng(seed)

    def noisy(y):
        return y + noise * np.std(y) * rng.standard_normal(y.size)

    return Record(t, noisy(F), noisy(x), noisy(v), noisy(a), source=f"synthetic {kind}")


# -- the path states against the laws' own state update ----------------------------------------
def _integrate_law(law, t, x_fun, v_fun, sub=4):
    """The law's own state_rate integrated by RK4 along x(t), states clipped to its limits."""
    z = law.initial_state()
    lim = law.slip_limits()
    out = [float(law.force_state(x_fun(t[0]), v_fun(t[0]), z))]
    for a, b in zip(t[:-1], t[1:], strict=True):
        h = (b - a) / sub
        for j in range(sub):
            s = a + j * h
            k1 = law.state_rate(x_fun(s), v_fun(s), z)
            k2 = law.state_rate(x_fun(s + h / 2), v_fun(s + h / 2), z + h / 2 * k1)
            k3 = law.state_rate(x_fun(s + h / 2), v_fun(s + h / 2), z + h / 2 * k2)
            k4 = law.state_rate(x_fun(s + h), v_fun(s + h), z + h * k3)
            z = np.clip(z + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4), -lim, lim)
        out.append(float(law.force_state(x_fun(b), v_fun(b), z)))
    return np.array(out)


IWAN = {"fs": 4.0, "kt": 1.5e4, "chi": -0.5, "beta": 0.1}
BOUC_WEN = {"alpha": 1.5e4, "beta": 1.0, "gamma": 2e3, "delta": 1e3, "nu": 1.0}


def _law(name):
    from joints.laws.memory import BoucWen, Iwan, Jenkins, Maxwell

    return {"jenkins": lambda: Jenkins(k=1.5e4, fs=4.0), "maxwell": lambda: Maxwell(k=4000.0, c=40.0),
            "iwan": lambda: Iwan(**IWAN), "bouc_wen": lambda: BoucWen(**BOUC_WEN)}[name]()


@pytest.mark.parametrize("name", ["jenkins", "maxwell", "iwan", "bouc_wen"])
def test_path_force_is_the_law_integrated_along_the_path(name):
    from joints.identify.memory import path_force

    law = _law(name)
    w = 2 * np.pi * 5.0
    t = np.arange(0.0, 0.25, 1.0 / FS)

    def xf(s):
        return 1e-3 * np.sin(w * s) * (1 + 0.5 * np.sin(w * s / 3))

    def vf(s):
        return 1e-3 * (w * np.cos(w * s) * (1 + 0.5 * np.sin(w * s / 3))
                       + np.sin(w * s) * 0.5 * w / 3 * np.cos(w * s / 3))

    if name == "maxwell":   # a linear law: a short stretch and 2 sub-steps are plenty
        t = t[: t.size // 2]
    ref = _integrate_law(law, t, xf, vf, sub=2 if name == "maxwell" else 4)
    got = path_force(law, t, xf(t))
    scale = float(np.max(np.abs(ref)))
    # the path between samples is taken linear (exact for Jenkins and each Iwan element
    # wherever x is monotone between samples; Maxwell: the state of x linear in time, O(h^2)
    # from the true path; Bouc-Wen: one RK4 step in x per sample, the reference in time)
    tol = 2e-3 if name == "maxwell" else JENKINS_PATH_AGREE
    assert np.max(np.abs(got - ref)) < tol * scale


def test_plays_are_the_plain_play_recursion():
    """The prefix scan of clamps is the play recursion itself (to rounding), for many widths
    at once, on a noisy path with many small reversals."""
    from joints.identify.memory import plays

    rng = np.random.default_rng(0)
    t = np.arange(0.0, 1.0, 1.0 / FS)
    x = 1e-3 * np.sin(2 * np.pi * 5 * t) * np.sin(np.pi * t) + 1e-5 * rng.standard_normal(t.size)
    widths = np.array([0.0, 1e-6, 3e-5, 2e-4, 9e-4, 5e-3])
    got = plays(x, widths)
    for j, d in enumerate(widths):
        p, ref = 0.0, [0.0]
        for step in np.diff(x):
            p = min(max(p + step, -d), d)
            ref.append(p)
        assert np.max(np.abs(got[:, j] - np.array(ref))) < 1e-15


# -- the diagnostic -----------------------------------------------------------------------------
@pytest.mark.parametrize("kind,expect", [("memoryless", "none"), ("jenkins", "hysteresis"),
                                         ("maxwell", "relaxation")])
def test_diagnostic_names_the_memory(kind, expect):
    from joints.identify.fsmap import net_force
    from joints.identify.memory import memory_diagnostic

    rec = _record(kind)
    f = net_force(rec.force, rec.a, MASS)
    base = None
    if kind == "memoryless":
        from joints.identify.fit import fit_surface

        base = fit_surface(rec.x, rec.v, f, ["linear", "coulomb", "cubic"]).surface.force(rec.x, rec.v)
    d = memory_diagnostic(rec.t, rec.x, rec.v, f, baseline=base)
    assert d.kind == expect, d.lines()
    assert d.single_valued == (kind == "memoryless"), d.lines()
    assert (d.warning == "") == (kind == "memoryless")
    js = json.loads(json.dumps(d.to_dict()))
    assert {"single_valued", "scatter_ratio", "hysteresis_share", "relaxation_share", "kind",
            "rate", "loops", "warning"} <= set(js)


def test_diagnostic_refuses_a_baseline_of_another_length():
    from joints.errors import InputError
    from joints.identify.fsmap import net_force
    from joints.identify.memory import memory_diagnostic

    rec = _record("memoryless")
    f = net_force(rec.force, rec.a, MASS)
    with pytest.raises(InputError, match=rf"baseline.*\({rec.n},\)"):
        memory_diagnostic(rec.t, rec.x, rec.v, f, baseline=f[:-1])


@pytest.mark.parametrize("m", [1, 2, 5, 1000, 4097])
def test_the_window_in_place_is_numpys_hanning(m):
    """motion_band forms its Hann window block by block in the FFT buffer: numpy's numbers,
    bit for bit (blocks of 64 here, so that several meet)."""
    from joints.identify.memory import _hann_in_place

    y = np.random.default_rng(m).normal(size=m)
    want = y * np.hanning(m)
    _hann_in_place(y, block=64)
    np.testing.assert_array_equal(y, want)


@pytest.mark.parametrize("kind", ["memoryless", "jenkins", "maxwell"])
def test_diagnostic_on_a_decimated_long_record_says_the_same(kind, monkeypatch):
    """Beyond its sample budget the test takes every k-th sample, no coarser than 50 samples
    per period of the displacement's highest frequency: the verdict, the scatter ratio (within
    10 %: fewer samples per cell) and the shares (within 0.05 with memory, 0.1 without) are
    the whole record's."""
    from joints.identify import memory
    from joints.identify.fsmap import net_force

    rec = _record(kind, duration=60.0)   # 120,000 samples; tested on 30,000 below
    f = net_force(rec.force, rec.a, MASS)
    base = None
    if kind == "memoryless":
        from joints.identify.fit import fit_surface

        base = fit_surface(rec.x, rec.v, f, ["linear", "coulomb", "cubic"]).surface.force(rec.x, rec.v)
    whole = memory.memory_diagnostic(rec.t, rec.x, rec.v, f, baseline=base)
    monkeypatch.setattr(memory, "MAX_SAMPLES", rec.n // 4)
    part = memory.memory_diagnostic(rec.t, rec.x, rec.v, f, baseline=base)
    assert whole.stride == 1 and part.n_samples == rec.n
    if kind == "maxwell":   # a multisine up to 36.5 Hz at 2 kHz: 50 samples a period forbid it
        assert part.stride == 1
    else:                   # a 5 Hz drive: the budget asks for 4, 50 a period allow 7
        assert part.stride == 4 and f"1 sample in 4 of {rec.n:,}" in part.lines()[0]
    assert (part.kind, part.single_valued) == (whole.kind, whole.single_valued), part.lines()
    assert part.scatter_ratio == pytest.approx(whole.scatter_ratio, rel=0.10)
    # without memory the residual is noise and kink: the narrowest play operators follow the
    # noise on x, which a sparser path pushes less (measured: hysteresis 0.086 whole, 0.034
    # decimated; relaxation 0.47 and 0.40), so they agree to 0.1 only
    tol = 0.1 if kind == "memoryless" else 0.05
    assert part.hysteresis_share == pytest.approx(whole.hysteresis_share, abs=tol)
    assert part.relaxation_share == pytest.approx(whole.relaxation_share, abs=tol)


def test_diagnostic_rate_across_drives():
    """Two records of a Jenkins joint at drive frequencies 5 and 12 Hz: the play operators
    fitted on one predict the other (rate-independent)."""
    from joints.identify.fsmap import net_force
    from joints.identify.memory import memory_diagnostic

    r1, r2 = _record("jenkins", 1), _record("jenkins", 2, f0=12.0, amp=1.2e-3)
    f1, f2 = (net_force(r.force, r.a, MASS) for r in (r1, r2))
    d = memory_diagnostic(r1.t, r1.x, r1.v, f1, others=[(r2.t, r2.x, r2.v, f2)])
    assert d.cross_record is not None and d.rate == "rate-independent", d.lines()
    assert len(d.loops) == 2 and d.loops[1].frequency == pytest.approx(12.0, rel=0.05)


# -- the path fit -------------------------------------------------------------------------------
@pytest.mark.parametrize("mass_given", [True, False])
@pytest.mark.parametrize("law", ["jenkins", "maxwell"])
def test_fit_memory_recovers_the_law(law, mass_given):
    from joints.identify.fsmap import net_force
    from joints.identify.memory import fit_memory

    rec = _record(law, 3)
    if mass_given:
        mf = fit_memory(rec.t, rec.x, rec.v, net_force(rec.force, rec.a, MASS), law, mass=MASS)
        assert mf.mass is None
    else:
        mf = fit_memory(rec.t, rec.x, rec.v, rec.force, law, a=rec.a)
        assert mf.mass == pytest.approx(MASS, rel=MEMORY_SYNTH_REL)
    lin, term = mf.surface.terms
    assert lin.k == pytest.approx(9000.0, rel=MEMORY_SYNTH_REL)
    truth = {"k": 1.5e4, "fs": 4.0} if law == "jenkins" else {"k": 4000.0, "c": 40.0}
    for p, val in truth.items():
        assert getattr(term, p) == pytest.approx(val, rel=MEMORY_SYNTH_REL), (p, term)
    # the map's starting values point the right way: stiffer just after the reversals
    assert mf.start["k_reversal"] > mf.start["k_far"]


@pytest.mark.parametrize("law", ["jenkins", "maxwell"])
def test_compare_memory_picks_the_law(law):
    from joints.identify.fsmap import net_force
    from joints.identify.memory import compare_memory

    rec = _record(law, 4, duration=3.0)
    f = net_force(rec.force, rec.a, MASS)
    lin = np.column_stack([rec.x, rec.v])
    coef, *_ = np.linalg.lstsq(lin, f, rcond=None)
    base = float(np.sqrt(np.mean((f - lin @ coef) ** 2)))
    ch = compare_memory(rec.t, rec.x, rec.v, f, base, mass=MASS)
    assert ch.winner == law, ch.explanation
    assert ch.scores[law] < 0.5 * base


@pytest.mark.parametrize("law", ["iwan", "bouc_wen"])
def test_fit_memory_recovers_iwan_and_bouc_wen(law):
    """Iwan and Bouc-Wen beside a linear spring, along a path whose loops reach macroslip /
    saturation at the envelope's peaks and stay in microslip at its troughs: the law's
    parameters within MEMORY_SYNTH_SHAPE_REL (chi and beta of Iwan, gamma and delta of
    Bouc-Wen are shape parameters, known to a few per cent from 0.5 % noise), the slopes
    kt / alpha and the force scale fs within MEMORY_SYNTH_REL x 2, and standard errors given."""
    from joints.identify.fsmap import net_force
    from joints.identify.memory import fit_memory

    rec = _record(law, 3)
    mf = fit_memory(rec.t, rec.x, rec.v, net_force(rec.force, rec.a, MASS), law, mass=MASS)
    lin, term = mf.surface.terms
    assert term.type == law
    assert lin.k == pytest.approx(9000.0, rel=MEMORY_SYNTH_REL)
    truth = IWAN if law == "iwan" else BOUC_WEN
    scale = ("fs", "kt") if law == "iwan" else ("alpha",)
    for p, val in truth.items():
        tol = 2 * MEMORY_SYNTH_REL if p in scale else MEMORY_SYNTH_SHAPE_REL
        assert getattr(term, p) == pytest.approx(val, rel=tol), (p, term)
    free = [p for p in term.PARAMS if not (law == "bouc_wen" and p == "beta")]
    assert all(term.std[p] > 0 for p in free), term.std
    assert law != "bouc_wen" or term.std["beta"] == 0.0     # the normalisation, not fitted


def test_compare_memory_simpler_law_wins_unless_the_richer_is_clearly_better():
    """With every hysteresis law a candidate, a Jenkins record keeps jenkins (an Iwan or
    Bouc-Wen law may match it, not beat it by RICHER_MARGIN) and an Iwan record gets iwan."""
    from joints.identify.fsmap import net_force
    from joints.identify.memory import compare_memory

    for law in ("jenkins", "iwan"):
        rec = _record(law, 4, duration=3.0)
        f = net_force(rec.force, rec.a, MASS)
        lin = np.column_stack([rec.x, rec.v])
        coef, *_ = np.linalg.lstsq(lin, f, rcond=None)
        base = float(np.sqrt(np.mean((f - lin @ coef) ** 2)))
        ch = compare_memory(rec.t, rec.x, rec.v, f, base, mass=MASS, kind="hysteresis")
        assert set(ch.scores) == {"memoryless", "jenkins", "maxwell", "iwan", "bouc_wen"}
        assert ch.winner == law, ch.explanation


def test_given_memory_law_and_its_errors():
    from joints.identify.memory import given_memory_law

    assert given_memory_law(["linear", "jenkins"]) == ("jenkins", ["linear"])
    assert given_memory_law(["linear", "coulomb"]) == (None, ["linear", "coulomb"])
    assert given_memory_law(["linear", "iwan"]) == ("iwan", ["linear"])
    assert given_memory_law(["linear", "bouc_wen"]) == ("bouc_wen", ["linear"])
    for bad in (["linear", "iwan", "bouc_wen"], ["linear", "jenkins", "maxwell"],
                ["coulomb", "maxwell"]):
        with pytest.raises(InputError, match="memory law"):
            given_memory_law(bad)


# -- the pipeline and the CLI -------------------------------------------------------------------
def test_identify_warns_and_fits_a_given_memory_law():
    from joints.identify.pipeline import identify

    ident = identify(_record("jenkins", 5), mass=MASS, terms=["linear", "jenkins"], drift=False)
    assert [t.type for t in ident.fit.surface.terms] == ["linear", "jenkins"]
    j = ident.fit.surface.terms[1]
    assert j.k == pytest.approx(1.5e4, rel=MEMORY_SYNTH_REL)
    assert j.fs == pytest.approx(4.0, rel=MEMORY_SYNTH_REL)
    assert any("not single-valued" in w for w in ident.warnings)
    s = ident.summary()
    assert s["memory"]["kind"] == "hysteresis" and s["memory"]["single_valued"] is False
    json.dumps(s, allow_nan=False)


def test_identify_memoryless_record_is_single_valued():
    from joints.identify.pipeline import identify

    ident = identify(_record("memoryless", 6), mass=MASS, terms=["linear", "coulomb", "cubic"],
                     drift=False)
    assert ident.memory is not None and ident.memory.single_valued, ident.memory.lines()
    assert not any("single-valued" in w for w in ident.warnings)


def test_cli_identify_prints_and_reports_memory(tmp_path, capsys):
    from cases.cli.__main__ import main
    from joints.io.jointfile import load_joint
    from joints.io.recordio import save_record

    save_record(_record("maxwell", 7, duration=3.0), tmp_path / "rec.npz")
    code = main(["identify", str(tmp_path / "rec.npz"), "--mass", "2", "--terms",
                 "linear,maxwell", "--no-drift", "-o", str(tmp_path / "joint.json")])
    out = capsys.readouterr()
    assert code == 0
    assert "memory: map single-valued: NO" in out.out and "kind relaxation" in out.out
    assert "not single-valued" in out.err
    joint = load_joint(tmp_path / "joint.json")
    assert [t.type for t in joint.surface.terms] == ["linear", "maxwell"]
    assert math.isclose(joint.surface.terms[1].c, 40.0, rel_tol=MEMORY_SYNTH_REL)
    code = main(["identify", str(tmp_path / "rec.npz"), "--mass", "2", "--terms",
                 "linear,jenkins,iwan", "-o", str(tmp_path / "j2.json")])
    err = capsys.readouterr().err
    assert code == 2 and "memory law" in err and not (tmp_path / "j2.json").exists()


@pytest.mark.slow
def test_cli_identify_auto_picks_a_memory_law(tmp_path, capsys):
    """--terms auto on a record with relaxation: the JSON names it and the joint holds it."""
    from cases.cli.__main__ import main
    from joints.io.jointfile import load_joint
    from joints.io.recordio import save_record

    save_record(_record("maxwell", 8), tmp_path / "rec.npz")
    code = main(["identify", str(tmp_path / "rec.npz"), "--mass", "2", "--terms", "auto",
                 "--no-drift", "-o", str(tmp_path / "joint.json"), "--json"])
    out = capsys.readouterr()
    assert code == 0
    js = json.loads(out.out)
    assert js["memory"]["kind"] == "relaxation" and js["memory"]["choice"]["winner"] == "maxwell"
    joint = load_joint(tmp_path / "joint.json")
    assert [t.type for t in joint.surface.terms] == ["linear", "maxwell"]
