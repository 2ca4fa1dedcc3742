"""``forcestate case discover`` in quick mode: it runs, names what was hidden, and reports."""

import json

import pytest

from cases.cli import main
from tests.closeness import DISCOVER_GAP_RATIO_MAX


@pytest.mark.slow   # ~5 s of CPU (figures are most of it)
def test_case_discover_quick(tmp_path, capsys):
    out = tmp_path / "discover"
    assert main(["case", "discover", "--quick", "-o", str(out), "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary == json.loads((out / "summary.json").read_text())
    rig = {r["name"]: r for r in summary["rig"]}
    assert rig["friction"]["named"] == "coulomb" and rig["friction"]["correct"]
    assert rig["friction"]["gap_ratio"] <= DISCOVER_GAP_RATIO_MAX
    assert rig["nothing hidden"]["added"] == []
    boom = summary["boom"]
    assert boom[0]["added"] == [{"effect": "coulomb", "link": 2}]
    assert boom[0]["gap_ratio"] <= DISCOVER_GAP_RATIO_MAX
    assert boom[-1]["hidden"] is None and boom[-1]["added"] == []
    assert summary["all_correct"]
    report = (out / "report.md").read_text()
    for r in summary["rig"] + summary["boom"]:
        for fig in r["figures"]:
            assert (out / fig).stat().st_size > 1000
            assert f"]({fig})" in report
    assert (out / "gaps.png").exists()
