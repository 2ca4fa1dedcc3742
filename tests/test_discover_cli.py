"""``forcestate discover``: report.json, the updated model, figures, one-line errors."""

import json

import numpy as np
import pytest

from cases.cli import main
from joints.io.jointfile import Joint, TestMass, load_joint, save_joint
from joints.io.recordio import save_record
from joints.laws.surface import Surface
from joints.laws.terms import Coulomb, Linear
from joints.measure.instruments import Channel, Instruments
from joints.rig import Flexure, Friction, Rig, paper_flexure, run_rig
from joints.rig.drives import RampedSine
from structure.boom import Boom, Link
from structure.boomfile import load_boom
from structure.discover.compare import virtual_test
from structure.simulate.loads import Sampled
from tests.closeness import DISCOVER_PARAM_REL

FLEXURE = Flexure(k=paper_flexure().k, c=3.0)
NOISY = Instruments(**{ch: Channel(noise_rel=0.005) for ch in ("force", "x", "v", "a")})


@pytest.fixture(scope="module")
def rig_files(tmp_path_factory):
    d = tmp_path_factory.mktemp("rig")
    run = run_rig(Rig(elements=(FLEXURE, Friction(fc=4.0, v_slip=0.01))),
                  RampedSine(amplitude=40.0, frequency=15.0, ramp_period=4.0), NOISY,
                  fs=1000.0, duration=8.0, seed=3)
    save_record(run.record.replace(a=None), d / "rig.csv")   # a is derived by the verb
    # with the mass estimated, a measured a: at one drive frequency a ~ -w^2 x, so m and k
    # are told apart only by the free ringing at the ramps, which a derived a blurs
    save_record(run.record, d / "rig_a.csv")
    save_joint(Joint(surface=Surface((FLEXURE.term,))), d / "joint.json")
    save_joint(Joint(surface=Surface((FLEXURE.term,)), test_mass=TestMass(2.05, 0.02)),
               d / "joint_mass.json")
    return d


def test_rig_report_joint_and_figures(rig_files, tmp_path, capsys):
    out = tmp_path / "report"
    code = main(["discover", str(rig_files / "joint.json"), str(rig_files / "rig.csv"),
                 "--mass", "2.0", "-o", str(out), "--json"])
    printed = json.loads(capsys.readouterr().out)
    assert code == 0
    report = json.loads((out / "report.json").read_text())
    assert printed["steps"] == report["steps"]
    step = report["steps"][0]
    assert step["effect"] == "coulomb" and "link" not in step
    assert set(step["params"]) == {"fc", "v_slip"}
    assert step["gap_after"] <= 0.5 * step["gap_before"]
    joint = load_joint(out / "joint.json")
    assert joint.surface.types() == ["linear", "coulomb"]
    for name in report["files"]["figures"]:
        assert (out / name).stat().st_size > 1000
    assert "overlay.png" in report["files"]["figures"]


def test_rig_mass_from_the_joint_file_is_refitted(rig_files, tmp_path, capsys):
    out = tmp_path / "report"
    assert main(["discover", str(rig_files / "joint_mass.json"), str(rig_files / "rig_a.csv"),
                 "-o", str(out)]) == 0
    text = capsys.readouterr().out
    assert "step 1: coulomb" in text
    joint = load_joint(out / "joint.json")
    # refitted (not the 2.05 kg given); its accuracy is test_discover's business
    assert joint.test_mass.value != 2.05
    assert joint.test_mass.value == pytest.approx(2.0, rel=DISCOVER_PARAM_REL)


def test_boom_report_and_updated_files(tmp_path, capsys):
    lin = [Linear(k=2.0e4, c=3.0), Linear(k=1.5e4, c=2.0), Linear(k=1.0e4, c=2.0)]
    save_joint(Joint(surface=Surface((lin[1],))), tmp_path / "j2.json")
    (tmp_path / "boom.toml").write_text(
        '[boom]\nbase = "fixed"\n'
        '[[boom.node]]\nmass = 1.0\nk = 2.0e4\nc = 3.0\n'
        '[[boom.node]]\nmass = 0.8\njoint = "j2.json"\n'
        '[[boom.node]]\nmass = 0.6\nterms = [{type = "linear", k = 1.0e4, c = 2.0}]\n'
        '[gravity]\ng = 0.0\n')
    truth = Boom((1.0, 0.8, 0.6), (Link(Surface((lin[0],))),
                                   Link(Surface((lin[1], Coulomb(fc=3.0, v_slip=0.01)))),
                                   Link(Surface((lin[2],)))))
    t = np.arange(0.0, 8.0005, 1e-3)
    load = Sampled(t, RampedSine(amplitude=30.0, frequency=6.0, ramp_period=4.0).force(t), (3,))
    save_record(virtual_test(truth, load, 8.0, 1000.0, noise_rel=0.005, seed=1),
                tmp_path / "test.csv")
    out = tmp_path / "report"
    assert main(["discover", str(tmp_path / "boom.toml"), str(tmp_path / "test.csv"),
                 "-o", str(out), "--json"]) == 0
    report = json.loads(capsys.readouterr().out)
    assert [(s["effect"], s["link"]) for s in report["steps"]] == [("coulomb", 2)]
    boom = load_boom(out / "boom.toml")
    assert boom.links[1].law.types() == ["linear", "coulomb"]
    assert boom.links[0].law.types() == ["linear"] and boom.links[2].law.types() == ["linear"]
    assert (out / "joints" / "link2.json").exists()
    assert report["files"]["model"] == ["boom.toml", "joints/link2.json"]


@pytest.mark.parametrize("extra, match", [
    ([], "test mass is unknown"),
    (["--mass", "-1"], "must be a number > 0"),
    (["--mass", "2", "--max-steps", "-2"], "--max-steps must be >= 0"),
    (["--mass", "2", "--effects", "gremlin"], "unknown effect"),
])
def test_rig_errors_are_one_line_and_write_nothing(rig_files, tmp_path, capsys, extra, match):
    out = tmp_path / "report"
    code = main(["discover", str(rig_files / "joint.json"), str(rig_files / "rig.csv"),
                 "-o", str(out), *extra])
    assert code == 2
    err = capsys.readouterr().err
    assert match in err and len(err.strip().splitlines()) == 1
    assert not out.exists()


def test_bad_files_are_one_line_errors(rig_files, tmp_path, capsys):
    out = tmp_path / "report"
    for model, rec, match in [(rig_files / "nope.json", rig_files / "rig.csv", "does not exist"),
                              (rig_files / "rig.csv", rig_files / "rig.csv", "MODEL must be"),
                              (rig_files / "joint.json", rig_files / "nope.csv", "nope.csv")]:
        assert main(["discover", str(model), str(rec), "--mass", "2", "-o", str(out)]) == 2
        err = capsys.readouterr().err
        assert match in err and len(err.strip().splitlines()) == 1, err
        assert not out.exists()
