"""The study ``forcestate case boom`` in its quick setting."""

import json
import re

import numpy as np
import pytest
from closeness import IDENT_GAP_REL, IDENT_K3_REL, IDENT_KCONTACT_REL, MODES_REL

from cases.cli import main
from structure.boomfile import load_boom
from structure.modes import boom_modes


@pytest.fixture(scope="module")
def study(tmp_path_factory):
    out = tmp_path_factory.mktemp("boom")
    assert main(["case", "boom", "--quick", "-o", str(out), "--json"]) == 0
    return out


def test_outputs_exist_and_report_embeds_them(study):
    s = json.loads((study / "summary.json").read_text())
    assert s["study"] == "boom" and s["quick"] is True
    for name in s["figures"]:
        assert (study / name).stat().st_size > 2000
    report = (study / "report.md").read_text()
    embedded = re.findall(r"!\[[^\]]*\]\(([^)]+)\)", report)
    assert sorted(set(embedded)) == sorted(s["figures"])
    assert "| mode | f 1 g [Hz] | f orbit [Hz] |" in report


def test_boom_is_built_from_the_identified_joints(study):
    s = json.loads((study / "summary.json").read_text())
    boom = load_boom(study / "boom.toml")
    assert [lk.kind for lk in boom.links] == ["joint", "linear", "joint", "linear", "joint"]
    assert boom.base == "free" and boom.base_mass == s["boom"]["base_mass"]
    j = s["joints"]
    assert j["cubic"]["identified"]["cubic.k3"] == pytest.approx(j["cubic"]["true"]["cubic.k3"],
                                                                  rel=IDENT_K3_REL)
    fb = j["friction_bumpers"]
    assert fb["identified"]["deadband.gap"] == pytest.approx(fb["true"]["deadband.gap"], rel=IDENT_GAP_REL)
    assert fb["identified"]["deadband.k"] == pytest.approx(fb["true"]["deadband.k"], rel=IDENT_KCONTACT_REL)
    # the boom's cubic link is the identified surface, read back from its joint file
    assert boom.links[0].law.terms[1].k3 == j["cubic"]["identified"]["cubic.k3"]
    assert isinstance(load_boom(study / "boom_table.toml").links[0].law.force_grid, np.ndarray)


def test_summary_numbers_follow_from_the_boom(study):
    s = json.loads((study / "summary.json").read_text())
    boom = load_boom(study / "boom.toml")
    tan = s["earth_orbit"]["tangent"]
    for state in ("earth", "orbit"):
        want = [m.frequency for m in boom_modes(boom, state).modes]
        got = [m["frequency"] for m in tan["modes"][state]]
        assert got == pytest.approx(want, rel=MODES_REL, abs=1e-12)
    loads = [lk["earth"]["load"] for lk in tan["links"]]
    assert loads == pytest.approx(np.cumsum(s["boom"]["node_masses"][::-1])[::-1] * s["boom"]["g"],
                                  rel=1e-14)
    # the cubic joint stiffens under its 1 g load; the bumper joint is pressed into contact
    assert tan["links"][0]["earth"]["k"] > 2 * tan["links"][0]["orbit"]["k"]
    assert tan["links"][4]["earth"]["x0"] > s["joints"]["friction_bumpers"]["identified"]["deadband.gap"]
    # off-loading everything is orbit
    sw = s["offload_sweep"]
    assert sw["offload"][-1] == 1.0
    assert sw["frequencies"][-1] == pytest.approx(sw["orbit"], rel=MODES_REL)
    for state in ("earth", "orbit"):
        r = s["response"][state]
        assert r["success"] and r["energy"]["closure"] < 1e-6


def test_forced_response_in_both_states_is_checked_by_time_integration(study):
    h = json.loads((study / "summary.json").read_text())["harmonic_balance"]
    assert {"frf_earth_orbit.png", "backbone_earth_orbit.png"} <= set(
        json.loads((study / "summary.json").read_text())["figures"])
    assert len(h["forces"]) >= 2
    for state in ("earth", "orbit"):
        st = h["states"][state]
        peaks = []
        for c in st["curves"]:
            assert c["success"] and c["checks"]
            peaks.append(c["peak"]["amplitude"])
            for k in c["checks"]:
                # the steady state repeats and agrees with harmonic balance (3 harmonics in
                # the quick setting: the truncation, not the integration, sets this)
                assert k["converged"] and k["difference_of_peak"] < 5e-3
        # more force, more motion
        assert peaks == sorted(peaks)
        bb = st["backbone"]
        assert bb["success"]
        # the backbone starts at the tangent mode
        assert bb["frequency"][0] == pytest.approx(st["tangent_f1"], rel=5e-3)
    # in 1 g the cubic joint is stiffened by its load: the first mode sits higher than in orbit
    assert h["states"]["earth"]["tangent_f1"] > h["states"]["orbit"]["tangent_f1"]
