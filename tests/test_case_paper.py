"""The study ``forcestate case paper`` in its quick setting: outputs, and values vs truth."""

import json
import math
import re
import shlex
import subprocess
import sys

import pytest

from cases.cli import main
from joints.io.jointfile import load_joint
from joints.laws.terms import Coulomb, Cubic, Deadband, Linear
from tests.closeness import (
    IDENT_C_REL,
    IDENT_FC_REL,
    IDENT_GAP_REL,
    IDENT_K3_REL,
    IDENT_K_REL,
    IDENT_KCONTACT_REL,
    LIN_SECANT_CLOSED_REL,
    PAPER_BAND_REL,
    PAPER_EARTH_SPACE_REL,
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


def _terms(out, name):
    law = load_joint(out / name).surface
    return law, {type(t): [u for u in law.terms if type(u) is type(t)] for t in law.terms}


def test_every_identified_joint_is_written_as_a_joint_file_with_surface_and_table(study):
    out, s = study
    files = {j["file"] for j in s["joint_files"]}
    assert files == {e["joint_file"] for e in s["experiments"]} and len(files) == 5
    for e in s["experiments"]:
        assert e["joint_file"] == f"joints/{e['experiment']}_{e['drive_hz']:g}hz.json"
        joint = load_joint(out / e["joint_file"])
        assert joint.surface is not None and joint.table is not None
        assert joint.meta["experiment"] == e["experiment"]
        assert joint.meta["drive_hz"] == e["drive_hz"]
        # the file holds the very surface the summary reports
        k = next(t.k for t in joint.surface.terms if isinstance(t, Linear))
        assert k == e["identified"]["linear.k"]["value"]
        assert joint.surface.valid is not None and joint.table.valid.any()


def test_fig13_figures_exist_and_are_embedded(study):
    out, s = study
    es = s["earth_vs_space"]
    assert {"cubic", "friction"} <= set(es["joints"])
    report = (out / "report.md").read_text()
    for key, j in es["joints"].items():
        assert j["figure"] == f"fig13_{key}.png"
        assert (out / j["figure"]).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
        assert f"]({j['figure']})" in report
        assert j["command"] in report


def test_the_preload_is_the_stated_weight_and_every_earth_state_is_in_the_tested_range(study):
    out, s = study
    st = s["earth_vs_space"]["setting"]
    assert st["preload"] == st["mass"] * st["g"] and st["load"] == st["preload"] * (1 - st["offload"])
    for j in s["earth_vs_space"]["joints"].values():
        (xlo, xhi), _ = load_joint(out / j["file"]).surface.valid
        e = j["earth"]
        assert e["state"]["load"] == st["load"]
        assert xlo < e["state"]["band"][0] <= e["x0"] <= e["state"]["band"][1] < xhi
        assert e["tangent"]["in_range"] and e["secant"]["in_range"]
        assert e["secant"]["amplitude"] == st["amplitude"]
        assert e["secant"]["frequency"] == j["drive_hz"]


def test_cubic_joint_stiffens_at_1g_by_3_k3_x0_squared(study):
    out, s = study
    j = s["earth_vs_space"]["joints"]["cubic"]
    law, terms = _terms(out, j["file"])
    k3 = terms[Cubic][0].k3
    xe, xs = j["earth"]["x0"], j["space"]["x0"]
    assert xe > 0 and abs(xs) < 1e-9
    dk = j["earth"]["tangent"]["k"] - j["space"]["tangent"]["k"]
    assert dk == pytest.approx(3 * k3 * (xe**2 - xs**2), rel=PAPER_EARTH_SPACE_REL)
    assert j["difference"]["tangent"]["k"] == pytest.approx(dk, rel=PAPER_EARTH_SPACE_REL)
    # the weight is carried at the Earth state: f(x0, 0) = P
    assert float(law.force(xe, 0.0)) == pytest.approx(s["earth_vs_space"]["setting"]["load"],
                                                      rel=PAPER_BAND_REL)
    # secant about a state of a cubic: k_eq - k_tangent = (3/4) k3 A^2 in both states
    A = j["earth"]["secant"]["amplitude"]
    for state in ("earth", "space"):
        extra = j[state]["secant"]["k"] - j[state]["tangent"]["k"]
        assert extra == pytest.approx(0.75 * k3 * A**2, rel=LIN_SECANT_CLOSED_REL)


def test_friction_joint_rests_in_a_band_and_has_the_same_slopes_at_1g(study):
    out, s = study
    j = s["earth_vs_space"]["joints"]["friction"]
    _, terms = _terms(out, j["file"])
    k = terms[Linear][0].k
    F = sum(t.fc for t in terms[Coulomb])
    P = s["earth_vs_space"]["setting"]["load"]
    st = j["earth"]["state"]
    lo, hi = st["band"]
    assert lo == pytest.approx((P - F) / k, rel=PAPER_BAND_REL)
    assert hi == pytest.approx((P + F) / k, rel=PAPER_BAND_REL)
    assert j["earth"]["x0"] == pytest.approx(P / k, rel=PAPER_BAND_REL)
    assert st["friction"] == pytest.approx(F, rel=PAPER_BAND_REL)
    assert "anywhere in" in st["message"]  # microslip: the ideal band is said, not hidden
    # a spring plus friction is the same law at every x: gravity changes no slope
    for part in ("tangent", "secant"):
        for key in ("k", "c"):
            assert j["earth"][part][key] == pytest.approx(j["space"][part][key],
                                                          rel=PAPER_EARTH_SPACE_REL)


def test_bumper_joint_at_1g_rests_on_a_bumper(study):
    out, s = study
    j = s["earth_vs_space"]["joints"]["bumpers"]
    _, terms = _terms(out, j["file"])
    db, lin = terms[Deadband][0], terms[Linear][0]
    assert j["earth"]["x0"] > db.gap
    assert j["earth"]["tangent"]["k"] == pytest.approx(lin.k + db.k, rel=PAPER_EARTH_SPACE_REL)
    assert j["space"]["tangent"]["k"] == pytest.approx(lin.k, rel=PAPER_EARTH_SPACE_REL)


def test_report_commands_print_the_studys_numbers(study, capsys, monkeypatch):
    out, s = study
    monkeypatch.chdir(out)
    for j in s["earth_vs_space"]["joints"].values():
        argv = shlex.split(j["command"])
        assert argv[0] == "forcestate"
        capsys.readouterr()
        assert main([*argv[1:], "--json"]) == 0
        d = json.loads(capsys.readouterr().out)
        for state in ("earth", "space"):
            assert d[state]["x0"] == j[state]["x0"]
            for part in ("tangent", "secant"):
                for key in ("k", "c"):
                    assert d[state][part][key] == j[state][part][key]


def test_cli_linearize_on_the_studys_cubic_joint_prints_the_contract(study):
    out, s = study
    j = s["earth_vs_space"]["joints"]["cubic"]
    P = s["earth_vs_space"]["setting"]["preload"]
    proc = subprocess.run([sys.executable, "-m", "cases.cli", "linearize", str(out / j["file"]),
                           "--preload", repr(P), "--json"], capture_output=True, text=True,
                          timeout=120)
    assert proc.returncode == 0, proc.stderr
    d = json.loads(proc.stdout)
    for state in ("earth", "space"):
        assert {"x0", "tangent", "secant"} <= set(d[state])
        assert {"k", "c"} <= set(d[state]["tangent"])
        assert d[state]["secant"] is None  # no amplitude given
        assert math.isfinite(d[state]["tangent"]["k"])
    assert d["earth"]["x0"] == j["earth"]["x0"]
    assert d["earth"]["tangent"]["k"] > d["space"]["tangent"]["k"]
