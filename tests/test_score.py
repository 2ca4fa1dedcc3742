"""Scoring a model against a record (structure.refine.score, forcestate score)."""

import json

import numpy as np
import pytest

from cases.cli import main
from joints.io.jointfile import Joint, TestMass, save_joint
from joints.io.record import BoomRecord, Record
from joints.io.recordio import save_record
from joints.laws.surface import Surface
from joints.laws.terms import Linear
from structure.boom import Boom, Link
from structure.discover.compare import rig_boom
from structure.refine.score import score
from structure.simulate.integrate import simulate
from structure.simulate.loads import Sampled
from tests.closeness import SCORE_SELF_NRMSE

FS = 500.0
LAW = Surface((Linear(k=4000.0, c=6.0),))


def _periodic_record(n_periods=6):
    # a multisine of whole periods (1 s) driving a linear joint, run into its steady state
    n = int(FS)
    t = np.arange(n * n_periods) / FS
    f = 5 * np.sin(2 * np.pi * 3 * t) + 3 * np.cos(2 * np.pi * 11 * t) + 2 * np.sin(2 * np.pi * 40 * t)
    tf = np.arange(n * n_periods * 16 + 1) / (16 * FS)
    ff = 5 * np.sin(2 * np.pi * 3 * tf) + 3 * np.cos(2 * np.pi * 11 * tf) + 2 * np.sin(2 * np.pi * 40 * tf)
    r = simulate(rig_boom(LAW, 1.0), Sampled(tf, ff[:, None], (1,)), float(tf[-1]),
                 dt=1 / (16 * FS), output_interval=1 / FS, energy=False)
    return Record(t, f, r.x[:-1, 0], r.v[:-1, 0])


def test_score_from_start_and_periodic_against_a_known_answer():
    rec = _periodic_record()
    sc = score(rig_boom(LAW, 1.0), rec)
    assert sc.mode == "start" and sc.channel("x").nrmse < SCORE_SELF_NRMSE
    assert sc.channel("v").nrmse < SCORE_SELF_NRMSE
    last = rec.slice(rec.n - int(FS))
    per = score(rig_boom(LAW, 1.0), last.replace(t=last.t - last.t[0]), periodic=1.0)
    assert per.mode == "periodic" and per.periods >= 2 and per.success
    assert per.channel("x").nrmse < SCORE_SELF_NRMSE
    # a 5 % stiffer model: the error is of the size the linear response says
    off = score(rig_boom(Surface((Linear(k=4200.0, c=6.0),)), 1.0), rec, skip=2.0)
    assert off.mode == "skip" and off.t_compared[0] == pytest.approx(2.0)
    assert 0.01 < off.channel("x").nrmse < 0.5
    # NRMSE is rms(error) / rms(measured)
    e = off.x_sim[:, 0] - off.x_meas[:, 0]
    assert off.channel("x").nrmse == pytest.approx(np.sqrt(np.mean(e ** 2))
                                                   / np.sqrt(np.mean(off.x_meas[:, 0] ** 2)))


def test_score_boom_record():
    boom = Boom((1.0, 0.5), (Link(LAW), Link(Surface((Linear(k=2000.0, c=1.0),)))))
    t = np.arange(2000) / FS
    f = np.column_stack([np.zeros_like(t), 4 * np.sin(2 * np.pi * 7 * t)])
    r = simulate(boom, Sampled(t, f, (1, 2)), float(t[-1]), dt=1 / (8 * FS),
                 output_interval=1 / FS, energy=False)
    rec = BoomRecord(t=t, force=f, x=r.x, v=None)
    sc = score(boom, rec)
    assert [c.name for c in sc.channels] == ["x[1]", "x[2]"]
    assert max(c.nrmse for c in sc.channels) < 5e-3   # start v derived from x


def test_cli_score(tmp_path, capsys):
    rec = _periodic_record(3)
    save_record(rec.replace(v=None), tmp_path / "r.csv")
    save_joint(Joint(surface=LAW, test_mass=TestMass(1.0)), tmp_path / "j.json")
    assert main(["score", str(tmp_path / "j.json"), str(tmp_path / "r.csv"), "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert [c["name"] for c in d["channels"]] == ["x"] and d["channels"][0]["nrmse"] < 0.01
    assert main(["score", str(tmp_path / "j.json"), str(tmp_path / "r.csv"), "--periodic",
                 "1"]) == 0
    assert "periodic steady state" in capsys.readouterr().out
    for argv, msg in ((["--periodic", "0.0031"], "whole number"), (["--skip", "99"], "leaves nothing"),
                      (["--periodic", "1", "--skip", "1"], "not both")):
        assert main(["score", str(tmp_path / "j.json"), str(tmp_path / "r.csv"), *argv]) == 2
        err = capsys.readouterr().err
        assert msg in err and err.count("\n") == 1
