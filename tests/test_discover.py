"""The discrepancy workflow on virtual-rig records with one effect hidden (issue 6)."""

import numpy as np
import pytest

from joints.errors import InputError
from joints.io.jointfile import Joint, TestMass
from joints.laws.surface import Surface
from joints.laws.terms import QuadraticDamping
from joints.measure.instruments import Channel, Instruments
from joints.rig import AirDashpot, Bumpers, CubicSpring, Flexure, Friction, Rig, paper_flexure, run_rig
from joints.rig.drives import BandLimitedRandom, RampedSine
from structure.discover.compare import compare, rig_boom
from structure.discover.loop import discover, discover_joint
from tests.closeness import (
    DISCOVER_GAP_RATIO_MAX,
    DISCOVER_JENKINS_REL,
    DISCOVER_MAXWELL_K_REL,
    DISCOVER_MEMORY_GAP_RATIO_MAX,
    DISCOVER_PARAM_REL,
)

# the paper's 2 kg, 11 Hz article with a little flexure damping (an undamped article
# integrates the force noise without bound, so no model could follow it for 16 s)
FLEXURE = Flexure(k=paper_flexure().k, c=3.0)
NOISY = Instruments(**{ch: Channel(noise_rel=0.005) for ch in ("force", "x", "v", "a")})
# driven above resonance like the paper's 20 Hz runs: no jump between coexisting
# responses, so the true model follows the record (checked below)
DRIVE = RampedSine(amplitude=40.0, frequency=15.0, ramp_period=4.0)

HIDDEN = {
    "coulomb": Friction(fc=4.0, v_slip=0.01),
    "cubic": CubicSpring(k3=4e8),
    "deadband": Bumpers(gap=1.5e-3, k=4e4, c=5.0),
    "quadratic_damping": QuadraticDamping(c2=40.0),
}


def rig_record(element, seed=3, excitation=DRIVE):
    rig = Rig(elements=(FLEXURE,) + ((element,) if element is not None else ()))
    return run_rig(rig, excitation, NOISY, fs=1000.0, duration=16.0, seed=seed)


def model():
    return rig_boom(Surface((FLEXURE.term,)), 2.0)


@pytest.mark.parametrize("hidden", sorted(HIDDEN))
def test_rig_names_the_hidden_effect_and_halves_the_gap(hidden):
    run = rig_record(HIDDEN[hidden])
    # the scenario is fair: the true model follows the record
    truth_gap = compare(rig_boom(run.truth.surface, run.truth.mass), run.record).gap.overall
    d = discover(model(), run.record)
    first = d.steps[0]
    assert first.accepted and first.effect == hidden, d.message
    assert first.gap_after.overall <= DISCOVER_GAP_RATIO_MAX * first.gap_before.overall
    assert d.last.gap.overall <= 2.0 * truth_gap + 0.01
    assert [s.effect for s in d.accepted] == [hidden], d.message
    true_term = next(t for t in run.truth.surface.terms if t.type == hidden)
    got = d.boom.links[0].law.terms[-1]
    assert got.type == hidden and got.std, "refitted with standard errors"
    for name, val in true_term.params.items():
        if name in ("v_slip", "c") and hidden in ("coulomb", "deadband"):
            continue   # the microslip width and the contact damping are weakly determined
        assert got.params[name] == pytest.approx(val, rel=DISCOVER_PARAM_REL), name
    # the report: one step, effect and params as in the joint file, gaps before and after
    rep = d.to_dict()
    assert rep["steps"][0]["effect"] == hidden and "link" not in rep["steps"][0]
    assert rep["steps"][0]["gap_after"] <= DISCOVER_GAP_RATIO_MAX * rep["steps"][0]["gap_before"]
    assert set(rep["steps"][0]["params"]) == set(true_term.params)


def test_rig_without_a_hidden_effect_adds_nothing():
    run = rig_record(None, seed=5)
    d = discover(model(), run.record)
    assert d.accepted == ()
    assert "nothing explains the residual better than noise" in d.message
    assert d.boom.links[0].law == model().links[0].law
    assert d.to_dict()["steps"] == []


def test_relaxation_is_named_by_kind_added_and_cuts_the_gap_fivefold():
    # a broadband drive shows the air dashpot's stiffness rising with frequency: the residual
    # holds a relaxation (maxwell), not a hysteresis; it is added as a law with memory
    run = rig_record(AirDashpot(k_air=3000.0, c=20.0),
                     excitation=BandLimitedRandom(rms=15.0, f_lo=1.0, f_hi=60.0, duration=16.0,
                                                  seed=2))
    d = discover(model(), run.record)
    assert [s.effect for s in d.accepted] == ["maxwell"]
    step = d.accepted[0]
    assert "rate-dependent relaxation" in step.reason
    assert step.memory is not None and step.memory.kind.kind == "relaxation"
    assert step.gap_after is not None
    assert step.gap_after.overall <= DISCOVER_MEMORY_GAP_RATIO_MAX * step.gap_before.overall
    assert step.params["k"] == pytest.approx(3000.0, rel=DISCOVER_MAXWELL_K_REL)
    assert step.params["c"] == pytest.approx(20.0, rel=DISCOVER_MAXWELL_K_REL)


@pytest.mark.slow
@pytest.mark.parametrize("k, fs", [(1.5e4, 4.0), (3.0e4, 12.0)])
def test_hysteresis_is_named_by_kind_added_and_cuts_the_gap_fivefold(k, fs):
    # a Jenkins joint (spring k in series with a slider fs) beside the flexure, its slip force
    # a tenth and nearly a third of the drive: the ramped drive shows the loop at every
    # amplitude; a Coulomb step would take the loop's share first if it were added first
    from joints.laws.memory import Jenkins

    run = rig_record(Jenkins(k=k, fs=fs))
    d = discover(model(), run.record)
    assert [s.effect for s in d.accepted] == ["jenkins"], d.message
    step = d.accepted[0]
    assert step.memory is not None and step.memory.kind.kind == "hysteresis"
    assert "rate-independent hysteresis" in step.reason and "relaxation (" not in step.reason
    # the Coulomb stand-in was weighed on the same held-out blocks, and lost
    assert step.memory.choice.scores["jenkins"] < step.memory.rival_rms
    assert step.gap_after.overall <= DISCOVER_MEMORY_GAP_RATIO_MAX * step.gap_before.overall
    assert step.params["k"] == pytest.approx(k, rel=DISCOVER_JENKINS_REL)
    assert step.params["fs"] == pytest.approx(fs, rel=DISCOVER_JENKINS_REL)
    law = d.boom.links[0].law
    assert law.types() == ["linear", "jenkins"], "the linear correction merged into the flexure"
    assert law.terms[0].k == pytest.approx(FLEXURE.k, rel=DISCOVER_PARAM_REL)
    rep = d.to_dict()["steps"][0]
    assert rep["effect"] == "jenkins" and rep["kind"] == "hysteresis"
    assert rep["links"][0]["memory"]["kind"] == "hysteresis"


def test_discover_joint_refits_an_estimated_mass():
    run = rig_record(HIDDEN["cubic"])
    joint = Joint(surface=Surface((FLEXURE.term,)), test_mass=TestMass(2.1, 0.05))
    d, new = discover_joint(joint, run.record)
    assert d.mass_estimated and [s.effect for s in d.accepted] == ["cubic"]
    assert new.surface.types() == ["linear", "cubic"]
    assert new.test_mass.value == pytest.approx(run.truth.mass, rel=0.01)
    assert new.meta["discover"]["added"] == ["cubic"]


def test_discover_joint_needs_a_mass():
    run = rig_record(None)
    with pytest.raises(InputError, match="mass"):
        discover_joint(Joint(surface=Surface((FLEXURE.term,))), run.record)


def test_discover_rejects_bad_arguments():
    run = rig_record(None)
    with pytest.raises(InputError, match="max_steps"):
        discover(model(), run.record, max_steps=-1)
    with pytest.raises(InputError, match="min_gap_gain"):
        discover(model(), run.record, min_gap_gain=1.0)
    with pytest.raises(InputError, match="channel"):
        discover(model(), run.record.replace(a=None))


def test_max_steps_zero_only_compares():
    run = rig_record(HIDDEN["coulomb"])
    d = discover(model(), run.record, max_steps=0)
    assert d.steps == () or all(not s.accepted for s in d.steps)
    assert np.isfinite(d.first.gap.overall)


def test_lookup_table_link_is_ranked_but_not_changed():
    from joints.identify.fsmap import map_record

    flexure_only = rig_record(None, seed=4).record
    table = map_record(flexure_only, 2.0).to_table(extrapolation="linear")
    run = rig_record(HIDDEN["coulomb"])
    d = discover(rig_boom(table, 2.0), run.record)
    assert d.accepted == () and d.boom.links[0].law is table
    assert d.steps[-1].effect == "coulomb" and "lookup table" in d.message
