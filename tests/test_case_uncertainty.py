"""The uncertainty study on its quick setting."""

import json

import pytest

from cases.uncertainty import N_MODES, run


@pytest.fixture(scope="module")
def study(tmp_path_factory):
    out = tmp_path_factory.mktemp("uncertainty")
    return out, run(out, quick=True)


def test_study_writes_its_files(study):
    out, s = study
    for name in s["figures"] + ["summary.json", "report.md", "offload_sweep/results.csv",
                                "offload_sweep/failures.csv", "joints/cubic.json"]:
        assert (out / name).is_file(), name
    assert json.loads((out / "summary.json").read_text())["study"] == "uncertainty"
    assert all(f"]({f})" in (out / "report.md").read_text() for f in s["figures"])
    # the joint files carry their covariance, and every joint parameter is propagated
    cov = json.loads((out / "joints" / "friction_bumpers.json").read_text())["surface"]["covariance"]
    assert len(cov["names"]) == 7 and len(s["parameters"]["names"]) == 3 + 4 + 7


def test_delta_and_monte_carlo_agree_and_the_shifts_are_real(study):
    _, s = study
    d, mc = s["modes"]["delta"]["outputs"], s["modes"]["monte_carlo"]["outputs"]
    for state in ("earth", "orbit"):
        n = f"{state}.mode[1].frequency"
        # 100 draws: the sample std is within ~ 3 x 7 % of the delta method's
        assert mc[n]["std"] == pytest.approx(d[n]["std"], rel=0.3), n
        assert d[n]["q05"] < d[n]["nominal"] < d[n]["q95"]
    for r in range(1, N_MODES + 1):
        q = d[f"shift.mode[{r}]"]
        assert q["q95"] < 0.0  # orbit is softer than 1 g for every mode, beyond the band
    sw = s["offload_sweep"]
    q1 = sw["quantiles"]["mode[1].frequency"]
    assert sw["failed"] == 0 and q1[0][1] > q1[-1][1]  # off-loading lowers mode 1
    # fully off-loaded, the 1 g median is the orbit frequency within the band
    assert d["orbit.mode[1].frequency"]["q05"] < q1[-1][1] < d["orbit.mode[1].frequency"]["q95"]
