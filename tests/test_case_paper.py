"""The study ``forcestate case paper`` in its quick setting: outputs, and values vs truth."""

import json
import re

import pytest

from cases.cli import main
from tests.closeness import (
    IDENT_C_REL,
    IDENT_FC_REL,
    IDENT_GAP_REL,
    IDENT_K3_REL,
    IDENT_K_REL,
    IDENT_KCONTACT_REL,
    PAPER_ERROR_CLOSED_FORM_RATIO,
)

TARGET = {"linear.k": IDENT_K_REL, "linear.c": IDENT_C_REL, "coulomb#1.fc": IDENT_FC_REL,
          "cubic.k3": IDENT_K3_REL, "deadband.gap": IDENT_GAP_REL,
          "deadband.k": IDENT_KCONTACT_REL}


@pytest.fixture(scope="module")
def study(tmp_path_factory):
    out = tmp_path_factory.mktemp("paper")
    assert main(["case", "paper", "--quick", "-o", str(out)]) == 0
    return out, json.loads((out / "summary.json").read_text())


def test_outputs_exist_and_the_report_embeds_every_figure(study):
    out, s = study
    assert s["study"] == "paper" and s["quick"] is True
    assert s["figures"], "no figures"
    for name in s["figures"]:
        assert (out / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    report = (out / "report.md").read_text()
    embedded = re.findall(r"!\[[^\]]*\]\(([^)]+)\)", report)
    assert sorted(set(embedded)) == sorted(s["figures"])
    for heading in ("Table 1 analogue", "Table 2 analogue", "Table 3 analogue",
                    "Error analysis", "Calibration of the instrument chain"):
        assert heading in report


def test_every_experiment_is_identified_near_the_truth(study):
    _, s = study
    keys = {e["experiment"] for e in s["experiments"]}
    assert keys == {"spring", "damper", "friction", "cubic", "bumpers"}
    checked = 0
    for e in s["experiments"]:
        for key, p in e["identified"].items():
            if key in TARGET and p["truth"] != 0:
                assert abs(p["value"] - p["truth"]) <= TARGET[key] * abs(p["truth"]), (
                    e["experiment"], key, p)
                checked += 1
    assert checked >= 12
    assert s["acceptance"] and s["acceptance_met"]


def test_calibration_recovers_the_channel_delays(study):
    _, s = study
    for ch, c in s["calibration"]["channels"].items():
        # the foundation issue: delays up to 0.5 ms, corrected; 10 us is a 0.2 % error of k
        # at 5 Hz turned into damping, well inside every target
        assert abs(c["delay_estimated"] - c["delay_true"]) < 10e-6, ch


def test_error_grows_above_resonance_as_the_closed_form_says(study):
    _, s = study
    ea = s["error_analysis"]
    r, med, cf = ea["ratios"], ea["median"], ea["closed_form"]
    assert r[0] < 1 < r[-1] and med[-1] > 4 * med[0]
    for m, c in zip(med, cf, strict=True):
        assert 1 / PAPER_ERROR_CLOSED_FORM_RATIO < m / c < PAPER_ERROR_CLOSED_FORM_RATIO


def test_tables_carry_truth_beside_each_value(study):
    _, s = study
    t2 = s["tables"]["table2"]
    fit = [r for r in t2 if r["technique"].startswith("FMAP")]
    assert fit and all(r["truth_c"] > 0 and r["c_std"] > 0 for r in fit)
    assert any(r["technique"].startswith("FMAP") for r in s["tables"]["table3"])
