"""Laws with memory (joints.laws.memory) in the boom: C core, numpy reference, energy, statics,
describing functions and the FMU.

Known answers: the closed forms of Maxwell (complex modulus) and Jenkins (elastic-perfectly
plastic describing function), Segalman's microslip power law of the Iwan element, the
energy balance ``W_in = dKE + stored + dissipated`` and the stored energy ``U(z)`` of each law.
"""

from __future__ import annotations

import math

import closeness as tol
import numpy as np
import pytest

from joints.laws.base import MemoryLawError
from joints.laws.memory import (
    IWAN_ELEMENTS,
    BoucWen,
    Iwan,
    Jenkins,
    Maxwell,
    describing_function,
    jenkins_secant,
)
from joints.laws.surface import Surface
from joints.laws.terms import Linear
from joints.linearize.linearization import secant
from structure.boom import Boom, Link
from structure.simulate import compiled
from structure.simulate.integrate import simulate
from structure.simulate.loads import Sampled

needs_cc = pytest.mark.skipif(not compiled.available(), reason="no C compiler")

LAWS = {
    "maxwell": Maxwell(k=4e3, c=10.0),
    "jenkins": Jenkins(k=5e3, fs=3.0),
    "iwan": Iwan(fs=3.0, kt=5e3, chi=-0.5, beta=0.1),
    "bouc_wen": BoucWen(alpha=5e3, beta=1.0, gamma=0.6, delta=0.3, nu=1.0),
}


def boom_with(term, n2: bool = True) -> Boom:
    links = [Link(Surface((Linear(k=6e3, c=1.0), term)))]
    if n2:
        links.append(Link(Surface((Linear(k=6e3, c=1.0),))))
    return Boom((0.5,) * len(links), tuple(links))


def drive(t_end: float = 1.0, amp: float = 20.0, freq: float = 8.0, node: int = 2) -> Sampled:
    t = np.linspace(0.0, t_end, 2001)
    f = amp * np.sin(2 * np.pi * freq * t) * np.minimum(t / 0.2, 1.0)
    return Sampled(t, f[:, None], (node,))


# -- the laws themselves ------------------------------------------------------------------------
def test_memory_laws_refuse_a_memoryless_force_and_have_states():
    for t in LAWS.values():
        with pytest.raises(MemoryLawError, match="internal states"):
            t.force(0.0, 0.0)
        with pytest.raises(MemoryLawError):
            Surface((Linear(k=1.0), t)).force(0.0, 0.0)
        assert t.has_memory and t.initial_state().shape == (t.N_STATES,)
    assert LAWS["iwan"].N_STATES == IWAN_ELEMENTS
    assert not Linear(k=1.0).has_memory


def test_iwan_elements_keep_stiffness_and_macroslip_force_exact():
    t = LAWS["iwan"]
    k, f = t.elements()
    assert float(np.sum(k)) == pytest.approx(t.kt, rel=1e-12)
    assert float(np.sum(f)) == pytest.approx(t.fs, rel=1e-12)
    # macroslip: far beyond phi_max the virgin curve carries fs
    assert float(t.static_force(np.array([1.0]))[0]) == pytest.approx(t.fs, rel=1e-12)


def test_iwan_discretisation_against_the_continuous_power_law():
    """The stated discretisation error: energy per cycle within 5 %, k_eq within 0.7 %."""
    t = LAWS["iwan"]
    from joints.laws.memory import iwan_elements

    _, _, phim, r, _ = iwan_elements(t.fs, t.kt, t.chi, t.beta)
    w = 2 * math.pi * 5.0
    worst_e = worst_k = 0.0
    for a in phim * np.geomspace(0.01, 1.0, 9):
        kd, cd = t.secant(a, w)
        kc, cc = t.continuous_secant(a, w)
        worst_e = max(worst_e, abs(cd / cc - 1))
        worst_k = max(worst_k, abs(kd / kc - 1))
        # Segalman's power law itself
        e = 4 * r * a ** (t.chi + 3) / ((t.chi + 2) * (t.chi + 3))
        assert cc * math.pi * w * a * a == pytest.approx(e, rel=1e-12)
    assert worst_e < 0.05 and worst_k < 0.007, (worst_e, worst_k)


def test_maxwell_describing_function_is_the_complex_modulus():
    m = LAWS["maxwell"]
    for f_hz in (5.0, 63.7, 300.0):   # w tau below, near and above 1
        w = 2 * math.pi * f_hz
        df = describing_function(m, 0.0, 1e-3, w, steps=1000)
        k_eq, c_eq = m.secant(1e-3, w)
        assert df["k_eq"] == pytest.approx(k_eq, rel=1e-8, abs=1e-8 * m.k)
        assert df["c_eq"] == pytest.approx(c_eq, rel=1e-8)
        assert df["loss_factor"] == pytest.approx(1 / (w * m.tau), rel=1e-7)


def test_jenkins_describing_function_and_energy_per_cycle():
    j = LAWS["jenkins"]
    w = 2 * math.pi * 5.0
    for a in (0.3e-3, 2e-3):   # below and beyond slip at fs / k = 0.6 mm
        df = describing_function(j, 0.0, a, w, steps=4000, max_cycles=4)
        k_eq, c_eq = jenkins_secant(j.k, j.fs, a, w)
        assert df["k_eq"] == pytest.approx(k_eq, abs=tol.MEMORY_DF_REL * j.k)
        assert df["c_eq"] * w == pytest.approx(c_eq * w, abs=tol.MEMORY_DF_REL * j.k)
        e = 4 * j.fs * max(a - j.fs / j.k, 0.0)
        assert df["energy"] == pytest.approx(e, abs=tol.MEMORY_DF_REL * j.k * a * a)


def test_bouc_wen_is_rate_independent_and_its_loop_grows_with_amplitude():
    b = LAWS["bouc_wen"]
    lo = describing_function(b, 0.0, 1e-3, 2 * math.pi * 2.0, steps=1000, max_cycles=6)
    hi_f = describing_function(b, 0.0, 1e-3, 2 * math.pi * 20.0, steps=1000, max_cycles=6)
    assert hi_f["energy"] == pytest.approx(lo["energy"], rel=1e-6)   # frequency: same loop
    big = describing_function(b, 0.0, 4e-3, 2 * math.pi * 2.0, steps=1000, max_cycles=6)
    assert big["energy"] > 4 * lo["energy"] and big["k_eq"] < lo["k_eq"]


def test_linearization_secant_of_a_surface_with_memory():
    s = Surface((Linear(k=6e3, c=1.0), LAWS["maxwell"]))
    q = secant(s, 0.0, 1e-3, 20.0)
    k_eq, c_eq = LAWS["maxwell"].secant(1e-3, 2 * math.pi * 20.0)
    assert q.k == pytest.approx(6e3 + k_eq, rel=1e-9) and q.c == pytest.approx(1.0 + c_eq, rel=1e-9)
    # about a loaded state: the states are integrated to the periodic cycle
    q2 = secant(Surface((LAWS["jenkins"],)), 1e-4, 2e-3, 5.0)
    k2, c2 = jenkins_secant(5e3, 3.0, 2e-3, 2 * math.pi * 5.0)
    assert q2.k == pytest.approx(k2, abs=tol.MEMORY_DF_REL * 5e3)
    assert "cycles" in q2.message


# -- the boom: C core, reference, energy --------------------------------------------------------
@needs_cc
@pytest.mark.parametrize("name", sorted(LAWS))
def test_energy_balance_closes_with_hysteretic_dissipation(name):
    t = LAWS[name]
    r = simulate(boom_with(t), drive(), 1.0, dt=2e-4, output_interval=0.01)
    assert r.success, r.message
    e = r.energy
    assert e.split_known.all()
    assert np.max(np.abs(e.residual)) <= tol.ENERGY_SMOOTH_REL * np.max(np.abs(e.work_in))
    # stored work of link 1 = linear spring's potential + the law's U(z), to the RK4 error
    d1 = r.x[:, 0]
    u = 0.5 * 6e3 * d1**2 + t.stored_energy(r.z)
    rel = tol.ENERGY_SMOOTH_REL if t.SMOOTH or name == "bouc_wen" else tol.MEMORY_STORED_SLIP_REL
    assert np.max(np.abs(e.stored[:, 0] - u)) <= rel * np.max(np.abs(e.work_in))
    # the hysteretic part dissipates: more than the linear dashpot alone
    assert e.dissipated[-1, 0] > 0 and np.all(np.diff(e.dissipated[:, 0]) >= -1e-12)


@needs_cc
@pytest.mark.parametrize("name", sorted(LAWS))
def test_compiled_and_reference_paths_agree(name):
    b = boom_with(LAWS[name])
    a = simulate(b, drive(0.1), 0.1, dt=2e-4, output_interval=0.01)
    r = simulate(b, drive(0.1), 0.1, dt=2e-4, output_interval=0.01, method="reference")
    assert r.method == "reference" and a.method == "compiled"
    np.testing.assert_allclose(a.x, r.x, rtol=0, atol=1e-12 * np.max(np.abs(a.x)))
    np.testing.assert_allclose(a.z, r.z, rtol=0, atol=1e-12 * np.max(np.abs(a.z)) + 1e-300)
    np.testing.assert_allclose(a.energy.dissipated, r.energy.dissipated, rtol=1e-10, atol=1e-15)


@needs_cc
def test_jenkins_in_the_boom_never_carries_more_than_fs():
    j = LAWS["jenkins"]
    r = simulate(boom_with(j, n2=False), drive(node=1, amp=40.0), 1.0, dt=1e-4,
                 output_interval=1e-3)
    f_link = r.link_force[:, 0] - 6e3 * r.x[:, 0] - 1.0 * r.v[:, 0]
    assert np.max(np.abs(f_link)) <= j.fs * (1 + 1e-12)
    assert np.max(np.abs(f_link)) >= 0.999 * j.fs   # it slips under this drive
    # the state passes fs by at most h k |v| within a step
    assert np.max(np.abs(r.z)) <= j.fs + 1e-4 * j.k * np.max(np.abs(r.v)) + 1e-12


def test_memoryless_booms_have_no_internal_states():
    b = Boom((1.0,), (Link(Surface((Linear(k=400.0),)), kind="linear"),))
    r = simulate(b, None, 0.1, x0=[0.01], dt=1e-3, method="reference")
    assert r.z is None


# -- statics: the 1 g state depends on the loading path ---------------------------------------------
def test_earth_state_of_a_hysteretic_joint_is_the_ramped_load():
    from structure.statics import equilibrium

    j = Jenkins(k=5e3, fs=3.0)
    b = Boom((0.5,), (Link(Surface((Linear(k=1e3), j))),), g=9.81)
    eq = equilibrium(b)
    load = 0.5 * 9.81
    # loaded from rest: sticks until z = fs (d = 0.6 mm), then only the spring carries more
    assert float(eq.d[0]) == pytest.approx((load - j.fs) / 1e3, rel=1e-9)
    r = simulate(b, None, 0.2, state="earth", dt=1e-4, output_interval=0.01)
    assert r.success and r.z[0, 0] == pytest.approx(j.fs)   # started slipped: z = fs
    assert np.max(np.abs(r.x[:, 0] - eq.d[0])) < 1e-9        # and at rest there
    orbit = simulate(b, None, 0.2, dt=1e-4, output_interval=0.01)
    assert orbit.z[0, 0] == 0.0 and float(np.max(np.abs(orbit.x))) == 0.0


# -- the FMU ------------------------------------------------------------------------------------
@needs_cc
@pytest.mark.parametrize("fmi", [2, 3])
def test_fmu_with_hysteretic_joints_equals_simulate_and_validates(tmp_path, fmi):
    from export.cosim import FmuComponent, cosimulate
    from export.package import export_fmu
    from export.validate import validate

    b = Boom((0.5, 0.5), (Link(Surface((Linear(k=6e3, c=1.0), LAWS["jenkins"]))),
                          Link(Surface((Linear(k=6e3, c=1.0), LAWS["maxwell"])))))
    load = Sampled(np.array([0.0, 1.0]), np.array([[25.0], [25.0]]), (2,))
    h = 2e-4
    ref = simulate(b, load, 0.3, dt=h, output_interval=0.01)
    path = tmp_path / f"h{fmi}.fmu"
    export_fmu(b, path, fmi=fmi, kind="cs", step=h)
    v = validate(path)
    assert v.problems == ()
    names = ["b.x[1]", "b.x[2]", "b.link1.jenkins1.z[1]", "b.link2.maxwell1.z[1]"]
    res = cosimulate([FmuComponent(path, "b")], [], 0.3, 0.01, load=load, load_target="b",
                     ramp=False, record=names)
    assert res.success, res.message
    want = np.column_stack([ref.x, ref.z])
    assert np.max(np.abs(res.values - want), axis=0).max() <= tol.FMU_CS_REL * np.max(np.abs(want))


@needs_cc
def test_fmu_state_snapshot_restores_the_internal_states(tmp_path):
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave

    from export.package import export_fmu

    b = boom_with(LAWS["jenkins"], n2=False)
    path = tmp_path / "j.fmu"
    export_fmu(b, path, fmi=2, kind="cs", step=1e-4)
    md = read_model_description(str(path))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    f = FMU2Slave(guid=md.guid, unzipDirectory=extract(str(path), str(tmp_path / "u")),
                  modelIdentifier=md.coSimulation.modelIdentifier, instanceName="j")
    f.instantiate()
    f.setupExperiment(startTime=0.0)
    f.enterInitializationMode()
    f.exitInitializationMode()
    f.setReal([vr["force[1]"]], [12.0])
    t = 0.0
    for _ in range(20):
        f.doStep(t, 0.01)
        t += 0.01
    snap = f.getFMUstate()
    z_then = f.getReal([vr["link1.jenkins1.z[1]"]])[0]
    assert abs(z_then) > 0.5   # the slider's spring is loaded

    def run() -> list[float]:
        tt = t
        f.setReal([vr["force[1]"]], [-12.0])
        for _ in range(20):
            f.doStep(tt, 0.01)
            tt += 0.01
        return f.getReal([vr["x[1]"], vr["link1.jenkins1.z[1]"]])

    first = run()
    f.setFMUstate(snap)
    assert f.getReal([vr["link1.jenkins1.z[1]"]])[0] == z_then
    assert run() == first
    f.freeFMUstate(snap)
    f.terminate()
    f.freeInstance()


@needs_cc
@pytest.mark.parametrize("name", ["maxwell", "bouc_wen"])
def test_me_fmu_with_smooth_memory_laws_equals_simulate(tmp_path, name):
    """Model Exchange (CVode, rtol 1e-12) integrates the internal states with the mechanical
    ones.  Started from rest with initial velocities (x = 0, so the internal states start at
    their initial state on both sides), it meets simulate's RK4 at dt = 2.5e-5 (whose own
    error there was measured 1.6e-9 of the response for bouc_wen, 1.2e-9 for maxwell)."""
    from fmpy import simulate_fmu

    from export.package import export_fmu

    b = boom_with(LAWS[name])
    path = tmp_path / f"me_{name}.fmu"
    export_fmu(b, path, fmi=2, kind="me")
    v0 = [0.3, -0.2]
    o = simulate_fmu(str(path), stop_time=0.5, output_interval=0.01, output=["x[1]", "x[2]"],
                     relative_tolerance=1e-12, start_values={"v[1]": v0[0], "v[2]": v0[1]})
    t = np.round(np.asarray(o["time"]) / 0.01)
    keep = np.concatenate([[True], np.diff(t) > 0])
    got = np.column_stack([o["x[1]"], o["x[2]"]])[keep]
    r = simulate(b, None, 0.5, x0=[0.0, 0.0], v0=v0, dt=2.5e-5, output_interval=0.01)
    assert got.shape == r.x.shape
    assert np.max(np.abs(got - r.x)) <= tol.FMU_ME_SMOOTH_REL * np.ptp(r.x)


@pytest.mark.parametrize("name", ["jenkins", "iwan"])
def test_me_export_of_a_slider_law_is_refused(tmp_path, name):
    from export.package import export_fmu
    from joints.errors import InputError

    with pytest.raises(InputError, match=f"link 1 has a {name} term: .*Co-Simulation"):
        export_fmu(boom_with(LAWS[name]), tmp_path / "x.fmu", kind="me")
    assert list(tmp_path.iterdir()) == []


# -- modes of booms with memory laws --------------------------------------------------------------
def test_modes_of_a_stuck_slider_boom_are_those_of_its_stick_stiffness():
    """At a vanishing amplitude a Jenkins or Iwan slider is stuck: the boom's modes are those
    of the same boom with the slider's spring (Jenkins k, Iwan kt) in place of the law."""
    from structure.modes import boom_modes

    for name, k_stick in (("jenkins", LAWS["jenkins"].k), ("iwan", LAWS["iwan"].kt)):
        got = boom_modes(boom_with(LAWS[name])).modes
        want = boom_modes(boom_with(Linear(k=k_stick))).modes
        for g, w in zip(got, want, strict=True):
            assert g.frequency == pytest.approx(w.frequency, rel=1e-9)
            assert g.damping_ratio == pytest.approx(w.damping_ratio, rel=1e-6)


def test_modes_of_a_maxwell_boom_against_the_augmented_eigenproblem():
    """A Maxwell link is linear, so its boom has exact modes: the eigenvalues of the
    first-order system with the element's force as a state.  The modes take the Maxwell
    element's describing function at each mode's undamped frequency, not at its complex
    eigenvalue, so they differ by O(zeta) of the element's share: measured 1.5e-4 / 5.4e-4 in
    frequency and 1.3 % / 2.7 % in damping ratio; asserted at 1e-3 and 5 %."""
    from structure.modes import boom_modes

    law = LAWS["maxwell"]
    m, k1, c1 = 0.5, 6e3, 1.0
    A = np.zeros((5, 5))          # x1 x2 v1 v2 z
    A[0, 2] = A[1, 3] = 1.0
    A[2, :] = [-2 * k1 / m, k1 / m, -2 * c1 / m, c1 / m, -1 / m]
    A[3, :4] = [k1 / m, -k1 / m, c1 / m, -c1 / m]
    A[4, 2], A[4, 4] = law.k, -1.0 / law.tau
    ev = [s for s in np.linalg.eigvals(A) if s.imag > 0]
    exact = sorted((abs(s) / (2 * np.pi), -s.real / abs(s)) for s in ev)
    got = boom_modes(boom_with(law)).modes
    assert len(got) == 2
    for g, (f, zeta) in zip(got, exact, strict=True):
        assert g.frequency == pytest.approx(f, rel=1e-3)
        assert g.damping_ratio == pytest.approx(zeta, rel=0.05)
