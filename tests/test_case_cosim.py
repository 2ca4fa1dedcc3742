"""The study ``forcestate case cosim`` in its quick setting."""

import json
import re

import pytest
from closeness import (
    CASE_COSIM_FMI3_HELD_REL,
    CASE_COSIM_H1_REL,
    CASE_COSIM_ME_REL,
    COSIM_MIN_ORDER,
    FMU_CS_REL,
)

from cases.cli import main

# the study exports, validates and co-simulates four FMUs: about 6 s in the quick setting
pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def study(tmp_path_factory):
    out = tmp_path_factory.mktemp("cosim")
    assert main(["case", "cosim", "--quick", "-o", str(out), "--json"]) == 0
    return out


def test_outputs_exist_and_the_report_embeds_every_figure(study):
    s = json.loads((study / "summary.json").read_text())
    assert s["study"] == "cosim" and s["quick"] is True
    for name in s["figures"]:
        assert (study / name).stat().st_size > 2000
    report = (study / "report.md").read_text()
    assert sorted(set(re.findall(r"!\[[^\]]*\]\(([^)]+)\)", report))) == sorted(s["figures"])
    for fmu in ("fmi2_cs.fmu", "fmi3_cs.fmu", "fmi2_me.fmu", "fmi2_cs_table.fmu"):
        assert (study / fmu).stat().st_size > 10000
        assert f"| {fmu} |" in report


def test_exports_validate_and_export_only_fmi(study):
    s = json.loads((study / "summary.json").read_text())
    assert s["validation_problems"] == 0
    for e in s["exports"].values():
        assert e["problems"] == [] and e["non_fmi_symbols"] == []
        assert e["exported_functions"] >= 40
    assert s["exports"]["fmi2_me"]["event_indicators"] > 0  # friction and bumper edges


def test_open_loop_agrees_with_the_in_process_simulation(study):
    runs = json.loads((study / "summary.json").read_text())["open_loop"]["runs"]
    assert runs["fmi2_cs"]["rel_diff"] < FMU_CS_REL
    assert runs["fmi2_cs_table"]["rel_diff"] < FMU_CS_REL
    assert runs["fmi2_me"]["rel_diff"] < CASE_COSIM_ME_REL  # RK4 across friction kinks
    # FMI 3.0 holds the sampled impulse: off by the step's order, yet close
    assert FMU_CS_REL < runs["fmi3_cs"]["rel_diff"] < CASE_COSIM_FMI3_HELD_REL


def test_co_simulation_converges_to_the_monolithic_closed_loop(study):
    cl = json.loads((study / "summary.json").read_text())["closed_loop"]
    errs = cl["rel_errors"]
    assert all(b > a for a, b in zip(errs[:-1], errs[1:], strict=True))  # grows with the step
    assert cl["observed_order"] > COSIM_MIN_ORDER
    assert errs[0] < CASE_COSIM_H1_REL
    assert cl["fmi3_vs_fmi2_max_abs"] == 0.0  # both hold the exchanged force alike
