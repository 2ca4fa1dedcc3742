"""The FMU input ``force[0]``: an external force on a free base (a spacecraft of base_mass pushed
by its position / attitude actuator), in FMI 2.0 / 3.0, Co-Simulation / Model Exchange.

Each comparison drives the base and node 2 with sines together, from a FORCES.csv of
``forcestate simulate`` (the file drives the FMU unchanged), against ``structure.simulate.integrate`` at
the FMU's internal step.  Independent of the shared core, the boom's momentum checks that the
base force acts with its sign and size: in orbit the internal link forces cancel, so
``sum m_i v_i`` changes only by the impulse of the external forces, which RK4 integrates
exactly for a force linear across each step (trapezoid rule) or held (rectangle rule).
"""

from __future__ import annotations

import math
import shutil
import zipfile
from pathlib import Path

import closeness as tol
import numpy as np
import pytest

from cases.cli import cosim as cli_cosim
from export.cosim import FmuComponent, cosimulate, observed_order
from export.package import export_fmu
from export.validate import validate
from joints.errors import InputError
from joints.laws.surface import Surface
from joints.laws.table import Table
from joints.laws.terms import Cubic, Linear
from structure.boom import Boom, Link
from structure.simulate import compiled
from structure.simulate.integrate import simulate
from structure.simulate.loads import Sampled, load_forces_csv

STEP = 1e-4  # internal RK4 step of the FMUs and of simulate [s]
H = 0.01  # communication step and FORCES.csv sample interval [s]
T_END = 0.5  # [s]
BASE_MASS = 20.0  # [kg]
MASSES = (1.0, 0.5)  # [kg]
# the impulse of the external forces against the momentum they give: rounding only (observed
# 7e-15 of the largest impulse for FMI 2.0 ramps, 4e-15 and 9e-15 for FMI 3.0 holds)
MOMENTUM_REL = 1e-12


def table_law() -> Table:
    xc = np.linspace(-0.02, 0.02, 9)
    vc = np.linspace(-1.0, 1.0, 7)
    x, v = np.meshgrid(xc, vc, indexing="ij")
    return Table.from_cells(xc, vc, 3000 * x + 2 * v + 1e6 * x**3, extrapolation="linear")


def base_boom(base: str = "free") -> Boom:
    """A surface joint (linear + cubic) next to the base, then a table joint."""
    return Boom(MASSES, (Link(Surface((Linear(k=4000.0, c=1.5), Cubic(k3=2e7)))),
                         Link(table_law())),
                base=base, base_mass=BASE_MASS if base == "free" else None)


def forces(t: np.ndarray) -> np.ndarray:
    """(n, 2) [N]: a 2 Hz push on the base (force[0]) and a 7 Hz force on node 2."""
    return np.column_stack([50.0 * np.sin(2 * np.pi * 2.0 * t),
                            5.0 * np.sin(2 * np.pi * 7.0 * t + 0.3)])


def write_forces(path: Path, dt: float, columns=("force[0]", "force[2]")) -> Path:
    t = np.arange(round(T_END / dt) + 1) * dt
    f = forces(t)[:, [("force[0]", "force[2]").index(c) for c in columns]]
    with open(path, "w") as fh:
        fh.write("# sines on the free base and on node 2\n")
        fh.write(",".join(["t", *columns]) + "\n")
        np.savetxt(fh, np.column_stack([t, f]), fmt="%.17g", delimiter=",")
    return path


@pytest.fixture(scope="module")
def fmus(tmp_path_factory):
    """``fmus(fmi, kind, base="free") -> Path``, exported once per module."""
    folder = tmp_path_factory.mktemp("base_force_fmus")
    made: dict = {}

    def make(fmi: int, kind: str, base: str = "free") -> Path:
        key = (fmi, kind, base)
        if key not in made:
            path = folder / f"{base}_{fmi}{kind}.fmu"
            export_fmu(base_boom(base), path, fmi=fmi, kind=kind, step=STEP)
            made[key] = path
        return made[key]

    return make


def rel(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.max(np.abs(a - b)) / np.max(np.abs(b)))


def response(r) -> np.ndarray:
    """simulate's response as the cosim columns x[0..2], v[0..2]."""
    return np.column_stack([r.base_x, r.x, r.base_v, r.v])


def cosim_columns(res, cols) -> np.ndarray:
    names = ["x[0]", "x[1]", "x[2]", "v[0]", "v[1]", "v[2]"]
    return res.values[:, [cols.index(c) for c in names]]


def momentum(v: np.ndarray) -> np.ndarray:
    """[N s] of the base and the nodes, from their velocities (n, 3)."""
    return v @ np.array([BASE_MASS, *MASSES])


# -- the variables ---------------------------------------------------------------------------
@pytest.mark.parametrize("fmi,kind", [(2, "cs"), (2, "me"), (3, "cs"), (3, "me")])
def test_force0_is_an_input_of_a_free_base_only(fmus, fmi, kind):
    from fmpy import read_model_description

    free = read_model_description(str(fmus(fmi, kind)))
    inputs = {v.name: v for v in free.modelVariables if v.causality == "input"}
    assert list(inputs) == ["force[0]", "force[1]", "force[2]"]
    f0 = inputs["force[0]"]
    assert f0.unit == "N" and f0.variability == "continuous" and float(f0.start) == 0.0
    assert "free base" in f0.description
    # the force block mirrors the state block: force[i] at FS_VR_FORCE + i
    assert [inputs[n].valueReference for n in inputs] == [1, 2, 3]
    fixed = read_model_description(str(fmus(fmi, kind, "fixed")))
    names = [v.name for v in fixed.modelVariables if v.causality == "input"]
    assert names == ["force[1]", "force[2]"]
    assert [v.valueReference for v in fixed.modelVariables if v.causality == "input"] == [1, 2]
    with zipfile.ZipFile(fmus(fmi, kind)) as zf:
        doc = zf.read("documentation/index.html").decode()
    assert "force[0] [N] is the external force on the free base" in doc
    with zipfile.ZipFile(fmus(fmi, kind, "fixed")) as zf:
        assert "it has no force input" in zf.read("documentation/index.html").decode()


def test_export_result_counts_the_node_inputs_and_flags_the_base_input(tmp_path):
    free = export_fmu(base_boom(), tmp_path / "free.fmu", step=STEP)
    fixed = export_fmu(base_boom("fixed"), tmp_path / "fixed.fmu", step=STEP)
    assert (free.n_inputs, free.base_input) == (2, True)
    assert (fixed.n_inputs, fixed.base_input) == (2, False)
    assert free.to_dict()["base_input"] is True and free.to_dict()["inputs"] == 2


@pytest.mark.parametrize("fmi,kind", [(2, "cs"), (2, "me"), (3, "cs"), (3, "me")])
def test_fmpy_validates_the_free_base_fmus(fmus, fmi, kind):
    v = validate(fmus(fmi, kind))
    assert v.problems == ()
    assert v.kinds == (kind,)


# -- agreement with structure.simulate.integrate --------------------------------------------------------
def test_fmi2_cs_driven_by_a_forces_csv_with_force0_matches_simulate(fmus, tmp_path):
    """FMI 2.0 ramps the inputs: the FMU runs simulate's arithmetic (closeness.FMU_CS_REL;
    observed 1.8e-15 on x, 9.5e-15 on v, with the base moving up to 95 mm)."""
    csv = write_forces(tmp_path / "forces.csv", H)
    load = load_forces_csv(csv)
    assert load.nodes == (0, 2)
    r = simulate(base_boom(), load, T_END, dt=STEP, output_interval=H)
    assert r.success, r.message
    want = response(r)
    res, cols, fmi = cli_cosim.run(fmus(2, "cs"), T_END, H, forces=str(csv))
    assert res.success and fmi == 2
    got = cosim_columns(res, cols)
    assert got.shape == want.shape
    assert rel(got[:, :3], want[:, :3]) < tol.FMU_CS_REL
    assert rel(got[:, 3:], want[:, 3:]) < tol.FMU_CS_REL
    lf = res.values[:, [cols.index("link_force[1]"), cols.index("link_force[2]")]]
    assert rel(lf, r.link_force) < tol.FMU_CS_REL
    # the momentum gained is the trapezoid impulse of the ramped forces (both act)
    t = res.t
    f_sum = forces(t).sum(axis=1)
    impulse = np.concatenate([[0.0], np.cumsum(0.5 * (f_sum[1:] + f_sum[:-1]) * H)])
    assert rel(momentum(got[:, 3:]), impulse) < MOMENTUM_REL
    # without the base force the response is another one: force[0] is really applied
    node_only = write_forces(tmp_path / "node.csv", H, columns=("force[2]",))
    res2, cols2, _ = cli_cosim.run(fmus(2, "cs"), T_END, H, forces=str(node_only))
    assert rel(cosim_columns(res2, cols2)[:, :3], got[:, :3]) > 0.5


def test_fmi3_cs_holds_force0_within_the_input_hold_bound(fmus, tmp_path):
    """FMI 3.0 Co-Simulation has no input derivatives: each input is held over a communication
    step, a first-order error in H (README, Known limitations).  At H = 1 ms it is within the
    bound of the held FMI 3.0 runs (closeness.CASE_COSIM_FMI3_HELD_REL) and falls at least at
    closeness.COSIM_MIN_ORDER (observed 4.4e-2 at 10 ms, 4.4e-3 at 1 ms: order 0.99); held,
    it is FMI 2.0 with --hold bit for bit."""
    errs = []
    for h in (1e-2, 1e-3):
        csv = write_forces(tmp_path / f"forces_{h:g}.csv", h)
        r = simulate(base_boom(), load_forces_csv(csv), T_END, dt=STEP, output_interval=h)
        res, cols, fmi = cli_cosim.run(fmus(3, "cs"), T_END, h, forces=str(csv))
        assert res.success and fmi == 3
        got = cosim_columns(res, cols)
        errs.append(rel(got[:, :3], response(r)[:, :3]))
        f_sum = forces(res.t).sum(axis=1)
        impulse = np.concatenate([[0.0], np.cumsum(f_sum[:-1] * h)])  # held: rectangle rule
        assert rel(momentum(got[:, 3:]), impulse) < MOMENTUM_REL
    assert tol.FMU_CS_REL < errs[1] < tol.CASE_COSIM_FMI3_HELD_REL
    assert observed_order([1e-2, 1e-3], errs) > tol.COSIM_MIN_ORDER
    held2, cols2, _ = cli_cosim.run(fmus(2, "cs"), T_END, 1e-3, hold=True,
                                    forces=str(tmp_path / "forces_0.001.csv"))
    np.testing.assert_array_equal(res.values, held2.values)


class _NoInput:
    """fmpy's CVode calls ``input.apply`` in its root function only; the inputs are set with
    the time instead (see ``_me_cvode``)."""

    def apply(self, *args, **kwargs) -> None:
        pass


def _me_cvode(path: Path, fmi: int, t: np.ndarray, f: np.ndarray, out: list[str]) -> np.ndarray:
    """Run a Model Exchange FMU with fmpy's CVode (rtol 1e-12), the inputs ``force[0]``,
    ``force[2]`` linear between the samples ``f`` at ``t`` and set at every right-hand side
    evaluation (fmpy's own ME loop holds them between its communication points).  CVode is
    restarted at every sample, where the input's slope changes, as at a time event."""
    from fmpy import extract, read_model_description
    from fmpy.sundials import CVodeSolver

    md = read_model_description(str(path))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    d = extract(str(path))
    mid = md.modelExchange.modelIdentifier
    if fmi == 2:
        from fmpy.fmi2 import FMU2Model

        fmu = FMU2Model(guid=md.guid, unzipDirectory=d, modelIdentifier=mid)
        fmu.instantiate()
        fmu.setupExperiment(startTime=0.0)
        fmu.enterInitializationMode()
        fmu.exitInitializationMode()
        while fmu.newDiscreteStates()[0]:
            pass
        set_real, get_real, get_dx = fmu.setReal, fmu.getReal, fmu.getDerivatives
    else:
        from fmpy.fmi3 import FMU3Model

        fmu = FMU3Model(guid=md.guid, unzipDirectory=d, modelIdentifier=mid)
        fmu.instantiate()
        fmu.enterInitializationMode(startTime=0.0)
        fmu.exitInitializationMode()
        while fmu.updateDiscreteStates()[0]:
            pass
        set_real, get_real = fmu.setFloat64, fmu.getFloat64
        get_dx = fmu.getContinuousStateDerivatives
    fmu.enterContinuousTimeMode()
    in_vrs = [vr["force[0]"], vr["force[2]"]]
    out_vrs = [vr[n] for n in out]
    seg = [0]

    def inputs_at(tt: float) -> list[float]:
        k = seg[0]
        s = (tt - t[k]) / (t[k + 1] - t[k])
        return [float(a + (b - a) * s) for a, b in zip(f[k], f[k + 1], strict=True)]

    def set_time(tt: float) -> None:
        fmu.setTime(tt)
        set_real(in_vrs, inputs_at(tt))

    set_real(in_vrs, [float(a) for a in f[0]])
    solver = CVodeSolver(nx=md.numberOfContinuousStates, nz=md.numberOfEventIndicators,
                         get_x=fmu.getContinuousStates, set_x=fmu.setContinuousStates,
                         get_dx=get_dx, get_z=fmu.getEventIndicators,
                         get_nominals=fmu.getNominalsOfContinuousStates, set_time=set_time,
                         input=_NoInput(), startTime=0.0, maxStep=float(t[1] - t[0]),
                         relativeTolerance=1e-12, maxNumSteps=100000)
    rows = [get_real(out_vrs)]
    try:
        for k in range(t.size - 1):
            seg[0] = k
            _, _, reached = solver.step(float(t[k]), float(t[k + 1]))
            assert math.isclose(reached, t[k + 1], rel_tol=0, abs_tol=1e-12)
            set_time(float(t[k + 1]))
            rows.append(get_real(out_vrs))
            seg[0] = min(k + 1, t.size - 2)
            set_time(float(t[k + 1]))
            solver.reset(float(t[k + 1]))
    finally:
        del solver
        fmu.terminate()
        fmu.freeInstance()
        shutil.rmtree(d, ignore_errors=True)
    return np.array(rows)


@pytest.mark.parametrize("fmi", [2, 3])
def test_me_cvode_with_force0_matches_simulate(fmus, fmi):
    """CVode (rtol 1e-12) against RK4 at 1e-4 s, inputs linear between samples 10 ms apart
    (closeness.FMU_ME_SMOOTH_REL, the smooth-law bound; observed 1.8e-9 for FMI 2.0 and 3.0)."""
    t = np.arange(round(T_END / H) + 1) * H
    f = forces(t)
    got = _me_cvode(fmus(fmi, "me"), fmi, t, f, ["x[0]", "x[1]", "x[2]"])
    r = simulate(base_boom(), Sampled(t, f, (0, 2)), T_END, dt=STEP, output_interval=H)
    want = np.column_stack([r.base_x, r.x])
    assert got.shape == want.shape
    assert rel(got, want) < tol.FMU_ME_SMOOTH_REL
    assert np.max(np.abs(want[:, 0])) > 0.05  # the base did move, by centimetres [m]


# -- errors -----------------------------------------------------------------------------------
def _slave2(path: Path, tmp: Path):
    from fmpy import calloc, extract, free, read_model_description
    from fmpy.fmi2 import (
        FMU2Slave,
        fmi2CallbackAllocateMemoryTYPE,
        fmi2CallbackFreeMemoryTYPE,
        fmi2CallbackFunctions,
        fmi2CallbackLoggerTYPE,
    )

    md = read_model_description(str(path))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    d = extract(str(path), str(tmp / "unzipped"))
    log: list[tuple[int, str, str]] = []
    cb = fmi2CallbackFunctions()
    cb.logger = fmi2CallbackLoggerTYPE(
        lambda env, name, status, cat, msg: log.append(
            (status, cat.decode(), msg.decode().replace("%%", "%"))))
    cb.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
    cb.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
    s = FMU2Slave(guid=md.guid, unzipDirectory=d, modelIdentifier="boom", instanceName="t")
    s.instantiate(callbacks=cb)
    s.setupExperiment(startTime=0.0)
    return s, vr, log, cb


def _status(call) -> int:
    from fmpy.fmi1 import FMICallException

    try:
        call()
    except FMICallException as exc:
        return exc.status
    return 0


def test_a_non_finite_base_force_is_an_error_naming_force0(fmus, tmp_path):
    s, vr, log, _cb = _slave2(fmus(2, "cs"), tmp_path)
    s.enterInitializationMode()
    s.exitInitializationMode()
    assert _status(lambda: s.setReal([vr["force[0]"]], [7.0])) == 0
    for value in (math.nan, math.inf, -math.inf):
        assert _status(lambda value=value: s.setReal([vr["force[0]"]], [value])) == 3
        status, cat, msg = log[-1]
        assert status == 3 and cat == "logStatusError"
        assert "force[0]" in msg and "not a finite number" in msg, msg
    assert _status(lambda: s.setRealInputDerivatives([vr["force[0]"]], [1], [math.nan])) == 3
    assert "force[0]" in log[-1][2] and "not finite" in log[-1][2]
    assert s.getReal([vr["force[0]"]]) == [7.0]  # a rejected value leaves the old one
    assert _status(lambda: s.doStep(0.0, H)) == 0  # and the instance goes on
    s.terminate()
    s.freeInstance()


def test_fmi3_rejects_a_non_finite_base_force(fmus):
    from fmpy import extract, read_model_description
    from fmpy.fmi1 import FMICallException
    from fmpy.fmi3 import FMU3Slave

    path = fmus(3, "cs")
    md = read_model_description(str(path))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    d = extract(str(path))
    s = FMU3Slave(guid=md.guid, unzipDirectory=d, modelIdentifier="boom")
    log: list[str] = []
    s.instantiate(logMessage=lambda env, status, cat, msg: log.append(msg.decode()))
    s.enterInitializationMode(startTime=0.0)
    s.exitInitializationMode()
    with pytest.raises(FMICallException):
        s.setFloat64([vr["force[0]"]], [math.nan])
    assert "force[0]" in log[-1] and "not a finite number" in log[-1]
    s.terminate()
    s.freeInstance()
    shutil.rmtree(d, ignore_errors=True)


def test_force0_on_a_fixed_base_is_refused_with_a_clear_message(fmus, tmp_path):
    csv = write_forces(tmp_path / "forces.csv", H)
    with pytest.raises(InputError, match=r"node 0 \(the base\) can carry a force only with a "
                                         r"free base"):
        simulate(base_boom("fixed"), load_forces_csv(csv), T_END, dt=STEP)
    with pytest.raises(InputError, match=r"'force\[0\]'.*base is fixed"):
        cli_cosim.run(fmus(2, "cs", "fixed"), T_END, H, forces=str(csv))
    with pytest.raises(InputError, match=r"'force\[0\]'"):
        cosimulate([FmuComponent(fmus(3, "cs", "fixed"), "b")], [], 0.1, H,
                   load=load_forces_csv(csv), load_target="b")


@pytest.mark.skipif(not compiled.available(), reason="no C compiler")
def test_core_takes_the_base_force_first():
    """boom_core.h: f_ext[n_dof] in the state's order, a free base's force first."""
    from structure.simulate.pack import pack

    model = compiled.CModel(pack(base_boom()))
    s = np.zeros(model.n_state)
    s[1] = 0.001  # node 1 displaced by 1 mm: both links carry a force
    f1, f2 = compiled.link_forces(model, s)
    assert f1 == pytest.approx(4000.0 * 0.001 + 2e7 * 0.001**3, rel=1e-14)
    ds, _ = compiled.derivatives(model, s, [30.0, 2.0, -1.0])
    # m_0 a_0 = f_0 + f_1,  m_1 a_1 = f_ext1 - f_1 + f_2,  m_2 a_2 = f_ext2 - f_2
    want = [(30.0 + f1) / BASE_MASS, (2.0 - f1 + f2) / MASSES[0], (-1.0 - f2) / MASSES[1]]
    np.testing.assert_allclose(ds[3:], want, rtol=1e-14)
    ds_n, _ = compiled.derivatives(model, s, [2.0, -1.0])  # N values: no force on the base
    assert ds_n[3] == pytest.approx(f1 / BASE_MASS, rel=1e-14)
    np.testing.assert_array_equal(ds_n[4:], ds[4:])
    with pytest.raises(InputError, match=r"f_ext 2 \(nodes\) or 3 \(free base first\)"):
        compiled.derivatives(model, s, [1.0])
