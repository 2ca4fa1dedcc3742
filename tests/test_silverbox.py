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
    assert "nrmse_refined.png" in s["figures"]
    for f in s["figures"]:
        assert (out / f).stat().st_size > 1000
    assert (out / "report.md").read_text().count("![") == len(s["figures"])


@pytest.mark.slow   # the whole study, ~10 s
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
