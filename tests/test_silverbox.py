"""Silverbox (real measurements): the workflow names the cubic stiffness and predicts the levels."""

import json

import numpy as np
import pytest

import cases.silverbox as sb
from cases.cli import main
from tests.closeness import SILVERBOX_NRMS_MAX


def test_level_record_derivatives_are_exact_for_a_periodic_signal():
    # a periodic band-limited y: spectral derivatives are exact to rounding
    n = sb.N_PERIOD
    t = np.arange(n) / sb.FS
    f1, f2 = 7 * sb.FS / n, 150 * sb.FS / n     # whole periods in the record
    y = 0.2 * np.sin(2 * np.pi * f1 * t) + 0.05 * np.cos(2 * np.pi * f2 * t)
    v = 0.2 * 2 * np.pi * f1 * np.cos(2 * np.pi * f1 * t) \
        - 0.05 * 2 * np.pi * f2 * np.sin(2 * np.pi * f2 * t)
    lv = sb.Level(1, np.cos(2 * np.pi * f1 * t), y, 0.0, 0.0, "synthetic")
    rec = sb.level_record(lv, upsample=1)
    assert np.max(np.abs(rec.v - v)) < 1e-9 * np.max(np.abs(v))
    up = sb.level_record(lv, upsample=4)
    assert up.n == 4 * n and np.allclose(up.x[::4], y, atol=1e-12)
    assert np.allclose(up.v[::4], v, rtol=0, atol=1e-9 * np.max(np.abs(v)))


def test_levels_load_as_averaged_periods():
    levels = sb.load_levels()
    assert sorted(levels) == list(sb.LEVELS)
    rms = [float(np.std(levels[L].u)) for L in sb.LEVELS]
    # SOURCE.md: input RMS 5.3, 19.3, 48.3, 96.8, 145.2 mV
    assert np.allclose(rms, [5.3e-3, 19.3e-3, 48.3e-3, 96.8e-3, 145.2e-3], rtol=0.01)
    assert all(levels[L].y.size == sb.N_PERIOD for L in sb.LEVELS)


def test_case_silverbox_quick(tmp_path, capsys):
    out = tmp_path / "sb"
    assert main(["case", "silverbox", "--quick", "-o", str(out), "--json"]) == 0
    s = json.loads(capsys.readouterr().out)
    assert s["named"][0] == "cubic"
    row = s["levels"][0]
    assert row["level_mV"] == 50 and not row["used_for_fitting"]
    assert row["nrms_after"] < SILVERBOX_NRMS_MAX < row["nrms_before"]
    # force-state fit then refinement at 150 mV: the refinement lowers its own objective and
    # the simulated error of the level it was fitted on (periodic steady state)
    ref = s["refined"][0]
    assert ref["levels_fitted_mV"] == [150]
    assert ref["refined"]["objective"][1] <= ref["refined"]["objective"][0]
    assert ref["nrmse_after"]["150"] < ref["nrmse_before"]["150"] < 0.02
    # with the saturating dampers the model fitted on 150 mV holds the 5 mV level's dynamics
    # (the error other than its mean) far better than the discovered terms alone
    sat = s["refined"][1]
    assert sat["label"] == "with saturating damping" and sat["levels_fitted_mV"] == [150]
    assert sat["terms"][-2:] == ["saturating_damping", "saturating_damping"]
    assert sat["nrmse_after"]["150"] < ref["nrmse_after"]["150"]
    assert sat["ac_after"]["5"] < 0.5 * ref["ac_after"]["5"]
    for r in s["refined"]:
        for L, v in r["nrmse_after"].items():
            assert abs(v ** 2 - r["dc_after"][L] ** 2 - r["ac_after"][L] ** 2) < 1e-9
    # the evidence: refined alone, the 150 mV level asks for more damping than the 5 mV one
    # (many standard errors apart), and the model's equivalent damping follows
    d5, d150 = s["damping_by_level"]
    assert (d5["level_mV"], d150["level_mV"]) == (5, 150)
    assert d150["c"] - d5["c"] > 10 * np.hypot(d5["c_std"], d150["c_std"])
    assert d150["c_eq_model"] - d5["c_eq_model"] > 0.5 * (d150["c"] - d5["c"])
    assert "nrmse_refined.png" in s["figures"] and "damping_levels.png" in s["figures"]
    for f in s["figures"]:
        assert (out / f).stat().st_size > 1000
    assert (out / "report.md").read_text().count("![") == len(s["figures"])


@pytest.mark.slow   # the whole study: several minutes (eight refinements)
def test_silverbox_acceptance(tmp_path):
    # issue 6: from the linear model at 5 mV the workflow names the cubic stiffness, and the
    # simulated output at every level not used for fitting is within 5 % NRMS; the linear
    # model is off by about 10 % to over 100 % there
    s = sb.run(tmp_path, quick=False)
    assert s["named"][0] == "cubic" and s["names_cubic"]
    held = [row for row in s["levels"] if not row["used_for_fitting"]]
    assert [row["level_mV"] for row in held] == [20, 50, 100]
    for row in held:
        assert row["nrms_after"] <= SILVERBOX_NRMS_MAX, row
        assert row["nrms_before"] >= 0.1, row
    assert s["held_out_within_target"]
    assert max(row["nrms_before"] for row in held) > 1.0
    # issue 10: refined with the saturating dampers on 150 mV alone, the model predicts
    # 20, 50 and 100 mV within 1 % and every level's error other than its mean within 1 %;
    # what 5 mV is left with is the error of the output's mean
    sat = s["refined"][1]
    assert sat["levels_fitted_mV"] == [150] and sat["label"] == "with saturating damping"
    for L in ("20", "50", "100"):
        assert sat["nrmse_after"][L] <= sb.REFINE_TARGET, (L, sat["nrmse_after"])
    for L, v in sat["ac_after"].items():
        assert v <= sb.REFINE_TARGET, (L, sat["ac_after"])
    assert sat["dc_after"]["5"] > 2 * sat["ac_after"]["5"]
    # and better than the discovered terms alone at every level not fitted
    old = s["refined"][0]
    assert all(sat["nrmse_after"][L] < old["nrmse_after"][L] for L in ("5", "20", "50", "100"))


def test_saturating_damper_is_recovered_by_the_force_state_fit():
    # exact data of a linear joint with a saturating damper of negative rate at rest (the
    # Silverbox's shape: damping c + cs at rest, c at speed): the fit finds cs and vs
    from joints.identify.fit import fit_surface

    rng = np.random.default_rng(2)
    x = rng.uniform(-0.2, 0.2, 4000)
    v = rng.uniform(-150.0, 150.0, 4000)
    k, c, cs, vs = 1.0, 2.3e-4, -1.5e-5, 20.0
    f = k * x + c * v + cs * vs * np.tanh(v / vs)
    fit = fit_surface(x, v, f, ["linear", "saturating_damping"])
    got = {p: val for t in fit.surface.terms for p, val in t.params.items()}
    assert abs(got["cs"] / cs - 1) < 0.02 and abs(got["vs"] / vs - 1) < 0.05, got
    assert abs(got["c"] / c - 1) < 1e-3 and abs(got["k"] / k - 1) < 1e-9, got


def test_equivalent_damping_limits():
    # first harmonic of the velocity terms: a linear damper is its own rate; a saturating
    # damper is its rate cs well below vs and the Coulomb value 4 cs vs / (pi V) far above
    from joints.laws.surface import Surface
    from joints.laws.terms import Linear, SaturatingDamping

    law = Surface((Linear(k=1.0, c=2e-4), SaturatingDamping(cs=-1e-5, vs=10.0)))
    assert abs(sb.equivalent_damping(law, 1e-3) - (2e-4 - 1e-5)) < 1e-12
    far = sb.equivalent_damping(law, 1e5)
    assert abs(far - (2e-4 - 4 * 1e-5 * 10.0 / (np.pi * 1e5))) < 1e-3 * 1e-5 * 1e-4
