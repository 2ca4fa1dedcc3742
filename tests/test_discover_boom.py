"""The discrepancy workflow inside a boom: in-situ link maps name the effect and the joint."""

import numpy as np
import pytest

from joints.errors import InputError
from joints.io.record import BoomRecord
from joints.laws.surface import Surface
from joints.laws.terms import Coulomb, Cubic, Linear
from joints.rig.drives import RampedSine
from structure.boom import Boom, Link
from structure.discover.compare import compare, gap, virtual_test
from structure.discover.insitu import insitu, outboard_sum
from structure.discover.loop import discover
from structure.simulate.integrate import simulate
from structure.simulate.loads import Sampled
from tests.closeness import DISCOVER_GAP_RATIO_MAX, DISCOVER_PARAM_REL

LINEAR = (Linear(k=2.0e4, c=3.0), Linear(k=1.5e4, c=2.0), Linear(k=1.0e4, c=2.0))
T_END, FS = 16.0, 1000.0


def boom(extra=None, link=2):
    laws = [[term] for term in LINEAR]
    if extra is not None:
        laws[link - 1].append(extra)
    return Boom((1.0, 0.8, 0.6), tuple(Link(Surface(tuple(law))) for law in laws),
                source="three-joint boom")


def tip_load(freq=6.0, amp=30.0):
    t = np.arange(0.0, T_END + 0.5 / FS, 1.0 / FS)
    return Sampled(t, RampedSine(amplitude=amp, frequency=freq, ramp_period=4.0).force(t), (3,))


@pytest.mark.parametrize("hidden, link", [(Coulomb(fc=3.0, v_slip=0.01), 2),
                                          (Coulomb(fc=5.0, v_slip=0.01), 1),
                                          (Cubic(k3=5e8), 3)],
                         ids=["friction-joint2", "friction-joint1", "cubic-joint3"])
def test_boom_names_the_effect_and_the_joint(hidden, link):
    rec = virtual_test(boom(hidden, link), tip_load(), T_END, FS, noise_rel=0.005, seed=1)
    d = discover(boom(), rec)
    first = d.steps[0]
    assert first.accepted, d.message
    assert (first.effect, first.link) == (hidden.type, link), d.message
    assert first.gap_after.overall <= DISCOVER_GAP_RATIO_MAX * first.gap_before.overall
    assert len(d.accepted) == 1, d.message
    got = d.boom.links[link - 1].law.terms[-1]
    key = "fc" if hidden.type == "coulomb" else "k3"
    assert got.params[key] == pytest.approx(hidden.params[key], rel=DISCOVER_PARAM_REL)
    # the other joints are left as they were
    for j in {1, 2, 3} - {link}:
        assert d.boom.links[j - 1].law.types() == ["linear"]
    # the wrong joint's residual stands out of the noise, the others do not
    ev = {e.link: e for e in first.evidence}
    assert ev[link].residual.explained > 0.5
    assert all(ev[j].residual.explained < 0.1 for j in {1, 2, 3} - {link})
    step = d.to_dict()["steps"][0]
    assert step["effect"] == hidden.type and step["link"] == link


def test_boom_without_a_hidden_effect_adds_nothing():
    rec = virtual_test(boom(), tip_load(), T_END, FS, noise_rel=0.005, seed=2)
    d = discover(boom(), rec)
    assert d.accepted == ()
    assert "better than noise on any link" in d.message


def test_insitu_link_forces_are_the_outboard_sums():
    # a noise-free simulation: the in-situ force of every link equals the simulated one
    truth = boom(Coulomb(fc=3.0, v_slip=0.01))
    rec = virtual_test(truth, tip_load(), 2.0, FS)
    r = simulate(truth, tip_load(), 2.0, dt=1.0 / FS / 8, output_interval=1.0 / FS,
                 energy=False)
    s = insitu(truth, rec)
    assert np.allclose(s.force, r.link_force, rtol=0, atol=1e-9 * np.max(np.abs(r.link_force)))
    assert np.allclose(s.d[:, 1], rec.x[:, 1] - rec.x[:, 0])
    assert np.allclose(s.w[:, 0], rec.v[:, 0])
    assert outboard_sum(np.array([[1.0, 2.0, 3.0]])).tolist() == [[6.0, 5.0, 3.0]]


def test_insitu_uses_measured_acceleration_independently():
    # accelerations from the velocity record (not from the link forces): the in-situ force
    # then matches the simulated link force to the differentiation error
    truth = boom()
    rec = virtual_test(truth, tip_load(), 4.0, FS)
    a = np.gradient(rec.v, rec.t, axis=0)
    s = insitu(truth, rec.replace(a=a))
    r = simulate(truth, tip_load(), 4.0, dt=1.0 / FS / 8, output_interval=1.0 / FS, energy=False)
    inner = slice(10, -10)
    err = np.max(np.abs(s.force[inner] - r.link_force[inner])) / np.max(np.abs(r.link_force))
    assert err < 0.01


def test_insitu_free_base_first_link_not_observable():
    free = boom().replace(base="free", base_mass=50.0)
    rec = BoomRecord(t=np.arange(4.0), force=np.zeros((4, 3)), x=np.zeros((4, 3)),
                     v=np.zeros((4, 3)), a=np.zeros((4, 3)))
    assert insitu(free, rec).observable.tolist() == [False, True, True]


def test_compare_truth_reproduces_its_own_record():
    truth = boom(Coulomb(fc=3.0, v_slip=0.01))
    rec = virtual_test(truth, tip_load(), 4.0, FS)
    # the same load samples and the same steps as the record's simulation: identical
    c = compare(truth, rec, substeps=8)
    assert c.success and c.gap.overall < 1e-9
    c_lin = compare(boom(), rec, n_windows=4)
    assert c_lin.gap.overall > 0.01 and c_lin.gap.windows.shape == (4,)
    # the whole-record gap is the rms of the (equal) windows'
    assert np.sqrt(np.mean(c_lin.gap.windows ** 2)) == pytest.approx(c_lin.gap.overall, rel=0.01)


def test_gap_definition():
    t = np.linspace(0.0, 1.0, 1001)
    x = np.column_stack([np.sin(2 * np.pi * t), 2.0 * np.cos(2 * np.pi * t)])
    g = gap(t, x + 0.1, x, x, x)
    # an offset of 0.1 against the pooled rms of the two measured signals (the NRMSE)
    pooled = np.sqrt(np.sum(x ** 2) / np.sum(np.ones_like(x)))
    assert g.x == pytest.approx(0.1 / pooled, rel=1e-3)
    assert g.v == 0.0 and g.overall == pytest.approx(g.x / np.sqrt(2.0))
    # the rms of the measured signal itself, not about its mean: an offset counts as signal
    assert gap(t, x, x, x + 1.0, x).x == pytest.approx(
        np.sqrt(np.mean(1.0)) / np.sqrt(np.mean((x + 1.0) ** 2)), rel=1e-9)
    with pytest.raises(InputError, match="zero throughout"):
        gap(t, x, x, np.zeros_like(x), x)
    with pytest.raises(InputError, match="n_windows"):
        gap(t, x, x, x, x, n_windows=0)


def test_compare_checks_the_record():
    rec = virtual_test(boom(), tip_load(), 1.0, FS)
    with pytest.raises(InputError, match="node"):
        compare(boom().replace(masses=(1.0, 1.0), links=boom().links[:2]), rec)
    with pytest.raises(InputError, match="channel"):
        compare(boom(), rec.replace(v=None))
