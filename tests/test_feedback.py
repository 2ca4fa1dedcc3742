"""State-feedback loads: forces evaluated from the state at every RK4 stage of simulate."""

import numpy as np
import pytest

from joints.errors import InputError
from joints.laws.surface import Surface
from joints.laws.terms import Cubic, Linear
from structure.boom import Boom, Link
from structure.simulate import compiled
from structure.simulate.integrate import simulate
from structure.simulate.loads import Feedback, Sampled

METHODS = ["reference"] + (["compiled"] if compiled.available() else [])


def two_node() -> Boom:
    return Boom((1.0, 0.5), (Link(Surface((Linear(k=4000.0, c=1.5), Cubic(k3=2e7)))),
                             Link(Surface((Linear(k=2500.0, c=0.8),)), kind="linear")))


@pytest.mark.parametrize("method", METHODS)
def test_a_constant_feedback_is_the_sampled_constant(method):
    """The same RK4 stages: a force that ignores the state gives the sampled-load run."""
    boom = two_node()
    fb = Feedback((2,), lambda t, x, v: [5.0])
    held = Sampled(np.array([0.0, 1.0]), np.array([[5.0], [5.0]]), (2,))
    a = simulate(boom, fb, 0.5, dt=1e-4, output_interval=0.01, method=method)
    b = simulate(boom, held, 0.5, dt=1e-4, output_interval=0.01, method=method)
    assert a.success and b.success
    # rounding of the stage arithmetic only (1e-16 per operation over 5000 steps)
    assert np.max(np.abs(a.x - b.x)) <= 1e-12 * np.max(np.abs(b.x))


@pytest.mark.parametrize("method", METHODS)
def test_a_spring_to_ground_as_feedback_is_that_spring_in_the_link(method):
    """f = -kf x - cf v on a one-node boom is a spring kf and damper cf beside its link."""
    kf, cf = 1500.0, 2.0
    base = Boom((1.0,), (Link(Surface((Linear(k=4000.0, c=1.5), Cubic(k3=2e7)))),))
    joined = Boom((1.0,), (Link(Surface((Linear(k=4000.0 + kf, c=1.5 + cf), Cubic(k3=2e7)))),))
    fb = Feedback((1,), lambda t, x, v: [-kf * x[0] - cf * v[0]])
    a = simulate(base, fb, 0.4, x0=[0.004], dt=1e-4, output_interval=0.01, method=method)
    b = simulate(joined, None, 0.4, x0=[0.004], dt=1e-4, output_interval=0.01, method=method)
    assert np.max(np.abs(a.x - b.x)) <= 1e-12 * np.max(np.abs(b.x))
    # the feedback's work is external work: the balance closes to the integration error
    e = a.energy.summary()
    assert e["work_external"] < 0.0 < e["dissipated"]   # the feedback damper takes energy out
    assert abs(e["closure"]) <= 1e-6


def test_bad_feedback_laws_are_named():
    with pytest.raises(InputError, match="callable"):
        Feedback((1,), 3.0)
    with pytest.raises(InputError, match="2 finite forces"):
        simulate(two_node(), Feedback((1, 2), lambda t, x, v: [1.0]), 0.01, dt=1e-3)
    with pytest.raises(InputError, match="node 3 does not exist"):
        simulate(two_node(), Feedback((3,), lambda t, x, v: [1.0]), 0.01, dt=1e-3)
