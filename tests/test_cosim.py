"""The co-simulation master: FMU-FMU exchange through a Python coupling, Python models, errors."""

from __future__ import annotations

import numpy as np
import pytest
from closeness import COSIM_MIN_ORDER, COSIM_SPRING_REL_H1E4, FMU_CS_REL

from export.cosim import (
    Connection,
    FmuComponent,
    PythonModel,
    cosimulate,
    observed_order,
)
from export.package import export_fmu
from joints.errors import InputError
from joints.laws.surface import Surface
from joints.laws.table import Table
from joints.laws.terms import Linear
from structure.boom import Boom, Link
from structure.simulate.integrate import simulate
from structure.simulate.loads import Sampled

K1, C1, K2, C2 = 4000.0, 1.0, 2500.0, 0.8
M1, M2 = 1.0, 0.5
STEP = 1e-4


@pytest.fixture(scope="module")
def fmus(tmp_path_factory):
    d = tmp_path_factory.mktemp("cosim")
    a = Boom((M1,), (Link(Surface((Linear(k=K1, c=C1),)), kind="linear"),))
    b = Boom((M2,), (Link(Surface((Linear(k=0.0, c=0.0),)), kind="linear"),))  # a free mass
    out = {"a": d / "a.fmu", "b": d / "b.fmu", "b3": d / "b3.fmu", "a_me": d / "a_me.fmu"}
    export_fmu(a, out["a"], step=STEP)
    export_fmu(b, out["b"], step=STEP)
    export_fmu(b, out["b3"], step=STEP, fmi=3)
    export_fmu(a, out["a_me"], kind="me")
    return out


def coupling() -> PythonModel:
    """The spring-damper K2, C2 between node A and node B, computed by the master."""
    def out(t, state, u):
        f = K2 * (u["xb"] - u["xa"]) + C2 * (u["vb"] - u["va"])
        return {"fa": f, "fb": -f}

    return PythonModel("spring", inputs=("xa", "va", "xb", "vb"), outputs=("fa", "fb"),
                       output=out)


def wires() -> list[Connection]:
    return [Connection("a.x[1]", "spring.xa"), Connection("a.v[1]", "spring.va"),
            Connection("b.x[1]", "spring.xb"), Connection("b.v[1]", "spring.vb"),
            Connection("spring.fa", "a.force[1]"), Connection("spring.fb", "b.force[1]")]


def test_two_fmus_coupled_through_a_python_spring_converge_to_the_chain(fmus):
    """FMU A (mass on a spring to the base) and FMU B (a free mass), coupled by a spring the
    master computes, co-simulate the two-node chain; the error falls at first order in H."""
    chain = Boom((M1, M2), (Link(Surface((Linear(k=K1, c=C1),))),
                            Link(Surface((Linear(k=K2, c=C2),)))))
    x0 = (0.002, 0.006)
    t_end, grid = 0.256, 0.0064
    mono = simulate(chain, None, t_end, x0=list(x0), dt=STEP / 4, output_interval=grid)
    steps, errs = [], []
    for m in (1, 2, 4, 8, 16):
        h = m * STEP
        a = FmuComponent(fmus["a"], "a", parameters={"x[1]": x0[0]})
        b = FmuComponent(fmus["b"], "b", parameters={"x[1]": x0[1]})
        r = cosimulate([coupling(), a, b], wires(), t_end, h, record=["a.x[1]", "b.x[1]"])
        assert r.success, r.message
        x = r.values[:: round(grid / h)]
        steps.append(h)
        errs.append(float(np.max(np.abs(x - mono.x)) / np.max(np.abs(mono.x))))
    assert all(e2 > e1 for e1, e2 in zip(errs[:-1], errs[1:], strict=True))
    assert observed_order(steps, errs) > COSIM_MIN_ORDER
    assert errs[0] < COSIM_SPRING_REL_H1E4


def test_fmi2_and_fmi3_slaves_mix_in_one_master(fmus):
    runs = []
    for b_path in (fmus["b"], fmus["b3"]):
        a = FmuComponent(fmus["a"], "a", parameters={"x[1]": 0.002})
        b = FmuComponent(b_path, "b")
        r = cosimulate([coupling(), a, b], wires(), 0.05, 4 * STEP, record=["b.x[1]"])
        assert r.success
        runs.append(r.values[:, 0])
    assert np.array_equal(runs[0], runs[1])  # the same held exchange, the same core
    assert np.max(np.abs(runs[0])) > 1e-5


def test_a_python_model_with_state(fmus):
    """An integrator advanced by the master: the integral of a constant input is exact."""
    integ = PythonModel("int", inputs=("u",), outputs=("y",), state0=0.0,
                        output=lambda t, s, u: {"y": s},
                        advance=lambda t, h, s, u: s + h * u["u"])
    const = PythonModel("c", inputs=(), outputs=("k",), output=lambda t, s, u: {"k": 3.0})
    r = cosimulate([const, integ], [Connection("c.k", "int.u")], 1.0, 0.125, record=["int.y"])
    assert np.allclose(r.values[:, 0], 3.0 * r.t, rtol=0, atol=1e-15)


def test_load_drives_fmu_inputs_and_ramp_matches_simulate(fmus):
    boom = Boom((M1,), (Link(Surface((Linear(k=K1, c=C1),)), kind="linear"),))
    t = np.linspace(0.0, 0.2, 21)
    load = Sampled(t, (5 * np.sin(30 * t))[:, None], (1,))
    ref = simulate(boom, load, 0.2, dt=STEP, output_interval=0.01)
    r = cosimulate([FmuComponent(fmus["a"], "a")], [], 0.2, 0.01, load=load, load_target="a",
                   ramp=True, record=["a.x[1]", "a.link_force[1]"])
    assert np.max(np.abs(r.values[:, 0] - ref.x[:, 0])) < FMU_CS_REL * np.max(np.abs(ref.x))
    assert np.max(np.abs(r.values[:, 1] - ref.link_force[:, 0])) < FMU_CS_REL * np.max(
        np.abs(ref.link_force))


def test_a_failing_step_ends_the_run_with_the_fmus_message(tmp_path):
    xc, vc = np.linspace(-0.01, 0.01, 5), np.linspace(-0.5, 0.5, 5)
    x, v = np.meshgrid(xc, vc, indexing="ij")
    boom = Boom((1.0,), (Link(Table.from_cells(xc, vc, 3000 * x + 2 * v,
                                               extrapolation="error")),))
    export_fmu(boom, tmp_path / "e.fmu", step=STEP)
    push = PythonModel("push", inputs=(), outputs=("f",), output=lambda t, s, u: {"f": 100.0})
    r = cosimulate([push, FmuComponent(tmp_path / "e.fmu", "b")], [Connection("push.f",
                   "b.force[1]")], 1.0, 0.01, record=["b.x[1]"])
    assert not r.success
    assert "link 1" in r.message and "range" in r.message and "doStep" in r.message
    assert 0 < r.t.size < 101 and np.all(np.isfinite(r.values))


def test_bad_wiring_is_an_input_error(fmus):
    a = FmuComponent(fmus["a"], "a")
    with pytest.raises(InputError, match="no output 'x\\[9\\]'"):
        cosimulate([a, coupling()], [Connection("a.x[9]", "spring.xa")], 0.1, 0.01)
    with pytest.raises(InputError, match="no input"):
        cosimulate([a, coupling()], [Connection("a.x[1]", "spring.nothing")], 0.1, 0.01)
    with pytest.raises(InputError, match="component"):
        cosimulate([a], [Connection("z.x[1]", "a.force[1]")], 0.1, 0.01)
    with pytest.raises(InputError, match="step"):
        cosimulate([a], [], 0.1, 0.0)
    with pytest.raises(InputError, match="Co-Simulation"):
        FmuComponent(fmus["a_me"], "me")
    with pytest.raises(InputError, match="no variable"):
        FmuComponent(fmus["a"], "a", parameters={"mass[7]": 1.0})
    with pytest.raises(InputError, match="does not exist"):
        FmuComponent(fmus["a"].parent / "none.fmu")


def test_bad_parameter_fails_at_initialization_with_the_message(fmus):
    a = FmuComponent(fmus["a"], "a", parameters={"mass[1]": -2.0})
    r = cosimulate([a], [], 0.1, 0.01)
    assert not r.success
    assert "mass[1] = -2" in r.message
