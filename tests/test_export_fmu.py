"""The exported FMU: validation, contents, agreement with structure.simulate.integrate, robustness,
FMU state, memory (valgrind) and an independent importer (ecospy).

FMUs are compiled once per session (and cached by content hash by export.build)."""

from __future__ import annotations

import math
import os
import shutil
import subprocess
import zipfile
from pathlib import Path

import closeness as tol
import numpy as np
import pytest

from export.build import exported_symbols, fmi_headers_dir
from export.cosim import FmuComponent, cosimulate
from export.package import export_fmu
from export.validate import validate
from joints.errors import InputError
from joints.laws.surface import Surface
from joints.laws.table import Table
from joints.laws.terms import Coulomb, Cubic, Deadband, Linear, QuadraticStiffness
from structure.boom import Boom, Link
from structure.simulate.integrate import simulate
from structure.simulate.loads import Sampled

STEP = 1e-4


def table_law(extrapolation: str = "linear") -> Table:
    xc = np.linspace(-0.02, 0.02, 9)
    vc = np.linspace(-1.0, 1.0, 7)
    x, v = np.meshgrid(xc, vc, indexing="ij")
    return Table.from_cells(xc, vc, 3000 * x + 2 * v + 1e6 * x**3, extrapolation=extrapolation)


def mixed_boom() -> Boom:
    """A surface joint, a table joint and a linear element (smooth between table cells)."""
    return Boom((1.0, 0.8, 0.5), (
        Link(Surface((Linear(k=4000.0, c=1.5), Cubic(k3=2e7), QuadraticStiffness(k2=1e5)))),
        Link(table_law()),
        Link(Surface((Linear(k=2500.0, c=0.8),)), kind="linear")), g=9.81)


def rough_boom() -> Boom:
    """Microslip Coulomb ramps and a deadband contact (continuous forces with kinks)."""
    return Boom((1.0, 0.8, 0.5), (
        Link(Surface((Linear(k=4000.0, c=1.5), Coulomb(fc=2.0, v_slip=0.01)))),
        Link(Surface((Linear(k=3000.0, c=1.0), Deadband(gap=0.002, k=2e4, c=3.0)))),
        Link(Surface((Linear(k=2500.0, c=0.8), Coulomb(fc=1.0, v_slip=0.005))))), g=9.81)


def ideal_boom() -> Boom:
    """An ideal Coulomb step (v_slip = 0): Model Exchange needs a regularisation."""
    return Boom((1.0, 0.5), (
        Link(Surface((Linear(k=4000.0, c=1.5), Coulomb(fc=2.0)))),
        Link(Surface((Linear(k=2500.0, c=0.8),)), kind="linear")))


def free_boom() -> Boom:
    return Boom((1.0, 0.5), (Link(Surface((Linear(k=4000.0, c=1.5),))), Link(table_law())),
                base="free", base_mass=20.0)


BOOMS = {"mixed": mixed_boom, "rough": rough_boom, "ideal": ideal_boom, "free": free_boom}
ROUGH_X0 = [0.004, 0.009, 0.012]


@pytest.fixture(scope="session")
def fmu(tmp_path_factory):
    """``fmu(name, fmi, kind, **options) -> Path``: exported once per session."""
    folder = tmp_path_factory.mktemp("fmus")
    made: dict = {}

    def make(name: str, fmi: int = 2, kind: str = "cs", **opts) -> Path:
        key = (name, fmi, kind, repr(sorted(opts.items())))
        if key not in made:
            path = folder / f"{name}_{fmi}{kind}_{len(made)}.fmu"
            opts.setdefault("step", STEP)
            export_fmu(BOOMS[name](), path, fmi=fmi, kind=kind, **opts)
            made[key] = path
        return made[key]

    return make


def grid(o: np.ndarray, dt: float) -> np.ndarray:
    """fmpy ME results also hold event rows: keep one row per output time k dt."""
    k = np.round(o["time"] / dt)
    keep = np.isclose(o["time"], k * dt, rtol=0, atol=1e-12)
    _, first = np.unique(k[keep], return_index=True)
    return o[keep][first]


def rel(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.max(np.abs(a - b)) / np.max(np.abs(b)))


# -- validation and contents ---------------------------------------------------------------------
@pytest.mark.parametrize("name", ["mixed", "rough"])
@pytest.mark.parametrize("fmi,kind", [(2, "cs"), (2, "me"), (3, "cs"), (3, "me")])
def test_fmpy_validates_and_only_fmi_functions_are_exported(fmu, name, fmi, kind):
    v = validate(fmu(name, fmi, kind))
    assert v.problems == ()
    assert v.non_fmi == ()
    assert v.kinds == (kind,)
    assert f"fmi{fmi}DoStep" in v.exported or kind == "me"
    assert all(s.startswith(f"fmi{fmi}") for s in v.exported)
    assert not any(s.startswith("fs_") or s.startswith("fsi_") for s in v.exported)


def test_contents_names_units_and_token(fmu):
    from fmpy import read_model_description

    path = fmu("mixed", 2, "cs")
    md = read_model_description(str(path))
    names = {v.name: v for v in md.modelVariables}
    for n in ("force[1]", "force[3]", "x[1]", "v[3]", "link_force[2]", "mass[2]",
              "link[1].linear.k", "link[1].linear.c", "link[1].cubic.k3", "link[3].linear.k",
              "gravity.g", "gravity.offload"):
        assert n in names, n
    assert not any(n.startswith("link[2].") for n in names)  # a table has no coefficients
    assert names["force[1]"].causality == "input" and names["force[1]"].unit == "N"
    assert names["x[2]"].unit == "m" and names["v[2]"].unit == "m/s"
    assert names["link[1].cubic.k3"].unit == "N/m3"
    assert names["link[1].quadratic_stiffness.k2"].unit == "N/m2"
    assert names["mass[2]"].variability == "tunable" and float(names["mass[2]"].start) == 0.8
    assert float(names["link[1].cubic.k3"].start) == 2e7
    units = {u.name: u.baseUnit for u in md.unitDefinitions}
    assert set(units) >= {"N", "m", "m/s", "kg", "N/m", "N.s/m", "N/m3", "N/m2"}
    assert (units["N"].kg, units["N"].m, units["N"].s) == (1, 1, -2)
    assert (units["N/m3"].kg, units["N/m3"].m, units["N/m3"].s) == (1, -2, -2)
    assert md.coSimulation.canHandleVariableCommunicationStepSize
    with zipfile.ZipFile(path) as zf:
        files = set(zf.namelist())
        header = zf.read("sources/boom_data.h").decode()
        core = zf.read("sources/boom_core.c")
        laws = zf.read("sources/fs_laws.h")
    assert {"binaries/linux64/boom.so", "sources/boom_core.c", "sources/boom_core.h",
            "sources/fs_instance.c", "sources/fmi2_wrapper.c", "documentation/index.html"} <= files
    from structure.native import core_sources

    # the shared core and the laws' header, copied unchanged
    assert core == core_sources()["boom_core.c"] and laws == core_sources()["fs_laws.h"]
    assert md.guid in header
    # the table is embedded at full precision (%.17g round-trips)
    grid_f = table_law().force_grid.ravel()
    assert format(float(grid_f[7]), ".17g") in header
    # the token is a hash of the data: another coefficient, another token
    other = fmu("mixed", 2, "cs", start=[0.001, 0, 0, 0, 0, 0])
    assert read_model_description(str(other)).guid != md.guid
    assert fmu("mixed", 2, "cs") == path


@pytest.mark.parametrize("fmi", [2, 3])
def test_sources_rebuild_with_fmpy(fmu, fmi):
    """The sources/ (FMI 2.0: listed in the model description; FMI 3.0: buildDescription.xml)
    rebuild with fmpy's CMake build into a library exporting the same (FMI only) symbols."""
    path = fmu("mixed", fmi, "cs")
    with zipfile.ZipFile(path) as zf:
        names = zf.namelist()
        assert f"binaries/{'linux64' if fmi == 2 else 'x86_64-linux'}/boom.so" in names
        if fmi == 3:
            bd = zf.read("sources/buildDescription.xml").decode()
            assert "fs_core.c" in bd and 'language="C99"' in bd
        else:
            assert "sources/buildDescription.xml" not in names
    if shutil.which("cmake") is None:
        pytest.skip("cmake is not installed: fmpy compile cannot be tried")
    v = validate(path, rebuild=True)
    assert v.rebuilt is True, v.rebuild_message
    assert v.ok


# -- agreement with structure.simulate.integrate -------------------------------------------------------
def _run_cs(path, load, t_end, h, ramp):
    res = cosimulate([FmuComponent(path, "b")], [], t_end, h, load=load, load_target="b",
                     ramp=ramp, record=["b.x[1]", "b.x[2]", "b.x[3]", "b.v[3]", "b.link_force[2]"])
    assert res.success, res.message
    return res.values


@pytest.mark.parametrize("name", ["mixed", "rough"])
@pytest.mark.parametrize("fmi", [2, 3])
def test_cs_matches_simulate_with_a_held_force(fmu, name, fmi):
    load = Sampled(np.array([0.0, 1.0]), np.array([[5.0], [5.0]]), (3,))
    r = simulate(BOOMS[name](), load, 0.5, dt=STEP, output_interval=0.01)
    got = _run_cs(fmu(name, fmi, "cs"), load, 0.5, 0.01, ramp=False)
    want = np.column_stack([r.x, r.v[:, 2], r.link_force[:, 1]])
    assert rel(got[:, :3], want[:, :3]) < tol.FMU_CS_REL
    assert rel(got[:, 4], want[:, 4]) < tol.FMU_CS_REL


@pytest.mark.parametrize("name", ["mixed", "rough"])
def test_fmi2_input_derivatives_reproduce_the_interpolated_force(fmu, name):
    """FMI 2.0 ramps: the FMU sees simulate's linear interpolation of a FORCES history (even
    on non-smooth laws the two run the very same arithmetic)."""
    t = np.linspace(0.0, 0.5, 51)
    load = Sampled(t, 20 * np.sin(2 * np.pi * 3 * t)[:, None], (3,))
    r = simulate(BOOMS[name](), load, 0.5, dt=STEP, output_interval=0.01)
    got = _run_cs(fmu(name, 2, "cs"), load, 0.5, 0.01, ramp=True)
    assert rel(got[:, :3], r.x) < tol.FMU_CS_REL
    held = _run_cs(fmu(name, 2, "cs"), load, 0.5, 0.01, ramp=False)
    assert rel(held[:, :3], r.x) > 100 * tol.FMU_CS_REL  # holding differs: the ramp is real


def test_communication_step_not_a_multiple_of_the_internal_step(fmu):
    """H = 2.5 h is cut into 3 equal sub-steps H / 3 (variable communication steps work)."""
    h = 2.5 * STEP
    load = Sampled(np.array([0.0, 1.0]), np.array([[5.0], [5.0]]), (3,))
    r = simulate(mixed_boom(), load, 0.1, dt=h / 3, output_interval=h)
    got = _run_cs(fmu("mixed", 2, "cs"), load, 0.1, h, ramp=False)
    assert rel(got[:, :3], r.x[: got.shape[0]]) < tol.FMU_CS_REL


def test_free_base_outputs_match_simulate(fmu):
    from fmpy import read_model_description

    path = fmu("free", 2, "cs")
    assert "x[0]" in {v.name for v in read_model_description(str(path)).modelVariables}
    load = Sampled(np.array([0.0, 1.0]), np.array([[3.0], [3.0]]), (2,))
    r = simulate(free_boom(), load, 0.3, dt=STEP, output_interval=0.01)
    res = cosimulate([FmuComponent(path, "b")], [], 0.3, 0.01, load=load, load_target="b",
                     record=["b.x[0]", "b.x[1]", "b.x[2]"])
    assert rel(res.values[:, 0], r.base_x) < tol.FMU_CS_REL
    assert rel(res.values[:, 1:], r.x) < tol.FMU_CS_REL


def test_earth_state_starts_at_the_1g_equilibrium(tmp_path):
    from structure.statics import equilibrium

    boom = mixed_boom()
    path = tmp_path / "earth.fmu"
    export_fmu(boom, path, state="earth", step=STEP)
    res = cosimulate([FmuComponent(path, "b")], [], 0.2, 0.01,
                     record=["b.x[1]", "b.x[2]", "b.x[3]", "b.gravity.g"])
    x_eq = np.asarray(equilibrium(boom).x).reshape(-1)
    assert res.values[0, 3] == 9.81
    # at rest at the equilibrium it stays there (to the equilibrium solver's precision)
    assert np.max(np.abs(res.values[:, :3] - x_eq)) < tol.FMU_EARTH_STILL_REL * np.max(np.abs(x_eq))


@pytest.mark.parametrize("fmi", [2, 3])
def test_me_cvode_matches_simulate_on_smooth_laws(fmu, fmi):
    from fmpy import simulate_fmu

    x0 = [0.004, 0.009, 0.012]
    o = simulate_fmu(str(fmu("mixed", fmi, "me")), stop_time=0.5, output_interval=0.01,
                     output=["x[1]", "x[2]", "x[3]"], relative_tolerance=1e-12,
                     start_values={"x[1]": x0[0], "x[2]": x0[1], "x[3]": x0[2]})
    o = grid(o, 0.01)
    r = simulate(mixed_boom(), None, 0.5, x0=x0, dt=STEP, output_interval=0.01)
    got = np.column_stack([o["x[1]"], o["x[2]"], o["x[3]"]])
    assert got.shape == r.x.shape
    assert rel(got, r.x) < tol.FMU_ME_SMOOTH_REL


def test_me_events_and_the_convergence_of_simulate_on_non_smooth_laws(fmu):
    """ME locates every mode change (microslip edges, contact) as an event; simulate's fixed
    RK4 converges to it at first order or better (closeness.py states the bound)."""
    from fmpy import simulate_fmu

    x0 = ROUGH_X0
    o = simulate_fmu(str(fmu("rough", 2, "me", start=[*x0, 0, 0, 0])), stop_time=1.0,
                     output_interval=0.01, output=["x[1]", "x[2]", "x[3]"],
                     relative_tolerance=1e-10)
    assert o.size > 102  # state events happened (fmpy records rows at them)
    o = grid(o, 0.01)
    me = np.column_stack([o["x[1]"], o["x[2]"], o["x[3]"]])
    errs = []
    for dt in (4e-4, 1e-4, 2.5e-5):
        r = simulate(rough_boom(), None, 1.0, x0=x0, dt=dt, output_interval=0.01)
        errs.append(rel(me, r.x))
    assert errs[1] < tol.FMU_ME_ROUGH_REL_DT1E4
    assert errs[0] / errs[1] > tol.FMU_ME_ROUGH_MIN_GAIN_4X
    assert errs[1] / errs[2] > tol.FMU_ME_ROUGH_MIN_GAIN_4X


def test_me_tolerance_independent_with_events(fmu):
    """Mode changes at event edges are decided by the direction of motion: the event sequence,
    and so the response, does not depend on where within its tolerance CVode stops."""
    from fmpy import simulate_fmu

    path = str(fmu("rough", 2, "me", start=[*ROUGH_X0, 0, 0, 0]))
    runs = [grid(simulate_fmu(path, stop_time=1.0, output_interval=0.01, output=["x[2]"],
                              relative_tolerance=rt), 0.01)["x[2]"] for rt in (1e-8, 1e-11)]
    assert rel(runs[0], runs[1]) < tol.FMU_ME_RTOL_INDEP_REL


def test_ideal_coulomb_needs_a_regularisation_for_me(fmu, tmp_path):
    with pytest.raises(InputError, match="v_reg"):
        export_fmu(ideal_boom(), tmp_path / "x.fmu", kind="me")
    assert not (tmp_path / "x.fmu").exists()
    from fmpy import simulate_fmu

    # the regularised ME approaches the stepped ideal law of simulate as v_reg shrinks
    r = simulate(ideal_boom(), None, 0.5, x0=[0.005, 0.0], dt=5e-6, output_interval=0.01)
    errs = []
    for v_reg in (1e-3, 1e-4):
        path = fmu("ideal", 2, "me", v_reg=v_reg)
        o = grid(simulate_fmu(str(path), stop_time=0.5, output_interval=0.01, output=["x[1]"],
                              relative_tolerance=1e-9, start_values={"x[1]": 0.005}), 0.01)
        errs.append(rel(o["x[1]"], r.x[:, 0]))
    assert errs[1] < tol.FMU_ME_VREG_REL_1E4
    assert errs[0] / errs[1] > tol.FMU_ME_VREG_MIN_GAIN_10X


# -- robustness inside the FMU ---------------------------------------------------------------
class Fmu2:
    """A raw fmpy FMI 2.0 slave with the FMU's log captured."""

    def __init__(self, path: Path, tmp: Path, kind: str = "cs") -> None:
        from fmpy import calloc, extract, free, read_model_description
        from fmpy.fmi2 import (
            FMU2Model,
            FMU2Slave,
            fmi2CallbackAllocateMemoryTYPE,
            fmi2CallbackFreeMemoryTYPE,
            fmi2CallbackFunctions,
            fmi2CallbackLoggerTYPE,
        )

        self.md = read_model_description(str(path))
        self.vr = {v.name: v.valueReference for v in self.md.modelVariables}
        d = extract(str(path), str(tmp / "unzipped"))
        self.log: list[tuple[int, str, str]] = []
        cb = fmi2CallbackFunctions()
        cb.logger = fmi2CallbackLoggerTYPE(
            lambda env, name, status, cat, msg: self.log.append(
                (status, cat.decode(), msg.decode().replace("%%", "%"))))
        cb.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
        cb.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
        self.cb = cb
        cls = FMU2Slave if kind == "cs" else FMU2Model
        self.f = cls(guid=self.md.guid, unzipDirectory=d, modelIdentifier="boom",
                     instanceName="t")
        self.f.instantiate(callbacks=cb)
        self.f.setupExperiment(startTime=0.0)

    def status(self, call) -> int:
        from fmpy.fmi1 import FMICallException

        try:
            call()
        except FMICallException as exc:
            return exc.status
        return 0

    def get(self, *names: str) -> list[float]:
        return self.f.getReal([self.vr[n] for n in names])

    def set(self, name: str, value: float) -> int:
        return self.status(lambda: self.f.setReal([self.vr[name]], [value]))

    def close(self) -> None:
        self.f.terminate()
        self.f.freeInstance()


def test_bad_parameters_and_inputs_are_errors_naming_the_variable(fmu, tmp_path):
    f = Fmu2(fmu("mixed", 2, "cs"), tmp_path)
    for name, value, words in (("mass[2]", -1.0, "mass[2] = -1"), ("mass[1]", 0.0, "> 0 kg"),
                               ("mass[3]", math.nan, "not a finite"),
                               ("link[1].linear.k", math.inf, "link[1].linear.k"),
                               ("gravity.offload", 1.5, "0..1"),
                               ("force[2]", math.nan, "force[2]")):
        assert f.set(name, value) == 3, name
        status, cat, msg = f.log[-1]
        assert status == 3 and cat == "logStatusError" and words in msg, msg
    assert f.get("mass[2]", "mass[3]") == [0.8, 0.5]  # rejected values leave the old ones
    assert f.set("link_force[1]", 1.0) == 3 and "cannot be set" in f.log[-1][2]
    assert f.status(lambda: f.f.getReal([99999])) == 3
    f.f.enterInitializationMode()
    f.f.exitInitializationMode()
    assert f.set("x[1]", 0.1) == 3 and "not allowed in Step Mode" in f.log[-1][2]
    assert f.set("force[2]", math.inf) == 3
    assert f.set("mass[2]", 1.2) == 0  # tunable between steps
    f.close()


def test_communication_point_must_match_model_time(fmu, tmp_path):
    f = Fmu2(fmu("mixed", 2, "cs"), tmp_path)
    f.f.enterInitializationMode()
    f.f.exitInitializationMode()
    assert f.status(lambda: f.f.doStep(0.0, 0.01)) == 0
    assert f.status(lambda: f.f.doStep(0.02, 0.01)) == 3
    assert "does not match the model time" in f.log[-1][2]
    assert f.status(lambda: f.f.doStep(0.01, -0.01)) == 3
    assert f.status(lambda: f.f.doStep(0.01, 0.01)) == 0  # the instance goes on
    f.close()


def test_leaving_a_table_range_under_policy_error_is_a_discard(tmp_path):
    xc, vc = np.linspace(-0.01, 0.01, 5), np.linspace(-0.5, 0.5, 5)
    x, v = np.meshgrid(xc, vc, indexing="ij")
    boom = Boom((1.0, 0.5), (Link(Surface((Linear(k=4000.0, c=1.5),))),
                             Link(Table.from_cells(xc, vc, 3000 * x + 2 * v,
                                                   extrapolation="error"))))
    path = tmp_path / "err.fmu"
    export_fmu(boom, path, step=STEP)
    f = Fmu2(path, tmp_path)
    f.f.enterInitializationMode()
    f.f.exitInitializationMode()
    f.set("force[2]", 50.0)
    t, status = 0.0, 0
    while status == 0 and t < 1.0:
        status = f.status(lambda t=t: f.f.doStep(t, 0.01))
        t += 0.01 if status == 0 else 0.0
    assert status == 2
    st, cat, msg = f.log[-1]
    assert cat == "logStatusDiscard" and "link 2" in msg and "range" in msg
    from fmpy.fmi2 import fmi2LastSuccessfulTime, fmi2Terminated

    assert f.f.getBooleanStatus(fmi2Terminated)
    last = f.f.getRealStatus(fmi2LastSuccessfulTime)
    assert t <= last < t + 0.01
    vals = f.get("x[1]", "x[2]", "v[2]", "link_force[2]")
    assert all(math.isfinite(a) for a in vals)  # never a NaN output
    assert f.status(lambda: f.f.doStep(t, 0.01)) == 3  # terminated
    f.close()


def test_leaving_a_table_range_under_clamp_or_linear_is_warned_once(fmu, tmp_path):
    f = Fmu2(fmu("mixed", 2, "cs"), tmp_path)
    f.f.enterInitializationMode()
    f.f.exitInitializationMode()
    f.set("force[3]", 400.0)  # pushes link 2 (the table) beyond its measured 22.5 mm
    t = 0.0
    for _ in range(30):
        assert f.status(lambda t=t: f.f.doStep(t, 0.01)) == 0  # a warning, not an error
        t += 0.01
    warnings = [m for m in f.log if m[1] == "logStatusWarning"]
    assert len(warnings) == 1 and "link 2" in warnings[0][2] and "linear" in warnings[0][2]
    assert warnings[0][0] == 1
    f.close()


def test_a_diverging_integration_is_an_error_with_finite_outputs(tmp_path):
    boom = Boom((1.0,), (Link(Surface((Linear(k=4.0e4),))),))
    path = tmp_path / "div.fmu"
    export_fmu(boom, path, step=0.05)  # omega h = 10: RK4 is unstable
    f = Fmu2(path, tmp_path)
    f.set("x[1]", 0.01)
    f.f.enterInitializationMode()
    f.f.exitInitializationMode()
    t, status = 0.0, 0
    for _ in range(2000):
        status = f.status(lambda t=t: f.f.doStep(t, 0.05))
        if status:
            break
        t += 0.05
    assert status == 3
    assert "non-finite" in f.log[-1][2]
    assert all(math.isfinite(a) for a in f.get("x[1]", "v[1]", "link_force[1]"))
    assert f.status(lambda: f.f.doStep(t, 0.05)) == 3  # the instance is in its error state
    f.close()


def test_wrong_guid_and_wrong_kind_do_not_instantiate(fmu, tmp_path):
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Model, FMU2Slave

    path = fmu("mixed", 2, "cs")
    md = read_model_description(str(path))
    d = extract(str(path), str(tmp_path / "u"))
    with pytest.raises(Exception, match="instantiate"):
        FMU2Slave(guid="{bad}", unzipDirectory=d, modelIdentifier="boom").instantiate()
    with pytest.raises(Exception, match="instantiate"):
        FMU2Model(guid=md.guid, unzipDirectory=d, modelIdentifier="boom").instantiate()


def test_me_parameter_check_at_initialization(fmu, tmp_path):
    f = Fmu2(fmu("ideal", 2, "me", v_reg=1e-4), tmp_path, kind="me")
    assert f.set("coulomb_v_reg", 0.0) == 0
    f.f.enterInitializationMode()
    assert f.status(lambda: f.f.exitInitializationMode()) == 3
    assert "coulomb_v_reg" in f.log[-1][2]
    f.f.freeInstance()


# -- FMU state -------------------------------------------------------------------------------
def test_get_set_and_serialize_fmu_state(fmu, tmp_path):
    f = Fmu2(fmu("rough", 2, "cs"), tmp_path)
    f.set("x[3]", 0.01)
    f.f.enterInitializationMode()
    f.f.exitInitializationMode()
    f.set("force[1]", 3.0)
    t = 0.0
    for _ in range(10):
        f.f.doStep(t, 0.01)
        t += 0.01
    state = f.f.getFMUstate()
    blob = f.f.serializeFMUstate(state)

    def run_on(t0: float) -> list[float]:
        tt = t0
        for _ in range(10):
            f.f.doStep(tt, 0.01)
            tt += 0.01
        return f.get("x[1]", "x[2]", "x[3]", "v[3]", "link_force[2]")

    first = run_on(t)
    f.set("mass[2]", 2.0)  # change things, then restore: parameters are part of the state
    f.f.setFMUstate(state)
    assert run_on(t) == first
    restored = f.f.deSerializeFMUstate(blob)
    f.f.setFMUstate(restored)
    assert run_on(t) == first
    assert f.get("mass[2]") == [0.8]
    f.f.freeFMUstate(state)
    f.f.freeFMUstate(restored)
    f.close()


# -- memory ------------------------------------------------------------------------------------
CYCLES_C = r"""
#include <dlfcn.h>
#include <stdio.h>
#include <stdlib.h>
#include "fmi2Functions.h"

static void logger(fmi2ComponentEnvironment e, fmi2String n, fmi2Status s, fmi2String c,
                   fmi2String m, ...) { (void)e; (void)n; (void)s; (void)c; (void)m; }

int main(int argc, char **argv)
{
    void *lib = dlopen(argv[1], RTLD_NOW);
    const char *guid = argv[2];
    const int kind = atoi(argv[3]), cycles = atoi(argv[4]);
    fmi2CallbackFunctions cb = {logger, calloc, free, NULL, NULL};
#define LOAD(name) name##TYPE *name = (name##TYPE *)dlsym(lib, #name)
    LOAD(fmi2Instantiate); LOAD(fmi2FreeInstance); LOAD(fmi2SetupExperiment);
    LOAD(fmi2EnterInitializationMode); LOAD(fmi2ExitInitializationMode);
    LOAD(fmi2SetReal); LOAD(fmi2GetReal); LOAD(fmi2DoStep); LOAD(fmi2Terminate);
    LOAD(fmi2GetFMUstate); LOAD(fmi2SetFMUstate); LOAD(fmi2FreeFMUstate);
    LOAD(fmi2SerializedFMUstateSize); LOAD(fmi2SerializeFMUstate); LOAD(fmi2DeSerializeFMUstate);
    LOAD(fmi2GetDerivatives); LOAD(fmi2NewDiscreteStates);
    int c, k;
    if (!lib || !fmi2Instantiate) return 2;
    for (c = 0; c < cycles; ++c) {
        fmi2ValueReference vr[2] = {1, 2};
        fmi2Real val[2] = {1.0, -0.5}, out[8], dx[16];
        fmi2FMUstate st = NULL, st2 = NULL;
        size_t n = 0;
        char *bytes;
        fmi2EventInfo ev;
        fmi2Component comp = fmi2Instantiate("c", kind ? fmi2ModelExchange : fmi2CoSimulation, guid, "",
                                  &cb, fmi2False, fmi2False);
        if (!comp) return 3;
        if (c % 7 == 0) { fmi2FreeInstance(comp); continue; }    /* freed straight after instantiation */
        fmi2SetupExperiment(comp, fmi2False, 0.0, 0.0, fmi2False, 0.0);
        val[0] = -1.0;
        fmi2SetReal(comp, vr, 1, val);                      /* rejected values log errors */
        val[0] = 1.0;
        fmi2EnterInitializationMode(comp);
        fmi2ExitInitializationMode(comp);
        fmi2SetReal(comp, vr, 2, val);
        if (kind) {
            fmi2NewDiscreteStates(comp, &ev);
            fmi2GetDerivatives(comp, dx, 6);
        } else {
            for (k = 0; k < 5; ++k) fmi2DoStep(comp, k * 1e-3, 1e-3, fmi2True);
            fmi2DoStep(comp, 1.0, 1e-3, fmi2True);       /* wrong time: an error */
        }
        fmi2GetFMUstate(comp, &st);
        fmi2SerializedFMUstateSize(comp, st, &n);
        bytes = (char *)malloc(n);
        fmi2SerializeFMUstate(comp, st, bytes, n);
        fmi2DeSerializeFMUstate(comp, bytes, n, &st2);
        fmi2SetFMUstate(comp, st2);
        fmi2GetReal(comp, vr, 2, out);
        free(bytes);
        fmi2FreeFMUstate(comp, &st);
        fmi2FreeFMUstate(comp, &st2);
        if (c % 3) fmi2Terminate(comp);
        fmi2FreeInstance(comp);
    }
    dlclose(lib);
    return 0;
}
"""


CYCLES3_C = r"""
#include <dlfcn.h>
#include <stdio.h>
#include <stdlib.h>
#include "fmi3Functions.h"

static void logger(fmi3InstanceEnvironment e, fmi3Status s, fmi3String c, fmi3String m)
{ (void)e; (void)s; (void)c; (void)m; }

int main(int argc, char **argv)
{
    void *lib = dlopen(argv[1], RTLD_NOW);
    const char *token = argv[2];
    const int kind = atoi(argv[3]), cycles = atoi(argv[4]);
#define LOAD(name) name##TYPE *name = (name##TYPE *)dlsym(lib, #name)
    LOAD(fmi3InstantiateCoSimulation); LOAD(fmi3InstantiateModelExchange);
    LOAD(fmi3FreeInstance); LOAD(fmi3EnterInitializationMode); LOAD(fmi3ExitInitializationMode);
    LOAD(fmi3SetFloat64); LOAD(fmi3GetFloat64); LOAD(fmi3DoStep); LOAD(fmi3Terminate);
    LOAD(fmi3GetFMUState); LOAD(fmi3SetFMUState); LOAD(fmi3FreeFMUState);
    LOAD(fmi3SerializedFMUStateSize); LOAD(fmi3SerializeFMUState); LOAD(fmi3DeserializeFMUState);
    LOAD(fmi3GetContinuousStateDerivatives); LOAD(fmi3UpdateDiscreteStates);
    LOAD(fmi3EnterContinuousTimeMode); LOAD(fmi3GetEventIndicators);
    int c, k;
    if (!lib || !fmi3InstantiateCoSimulation) return 2;
    for (c = 0; c < cycles; ++c) {
        fmi3ValueReference vr[2] = {1, 2};
        fmi3Float64 val[2] = {-1.0, -0.5}, out[2], dx[16], z[16], last;
        fmi3FMUState st = NULL, st2 = NULL;
        fmi3Boolean b1, b2, b3, b4, b5;
        size_t n = 0;
        fmi3Byte *bytes;
        fmi3Instance inst = kind
            ? fmi3InstantiateModelExchange("c", token, "", fmi3False, fmi3False, NULL, logger)
            : fmi3InstantiateCoSimulation("c", token, "", fmi3False, fmi3False, fmi3False,
                                          fmi3False, NULL, 0, NULL, logger, NULL);
        if (!inst) return 3;
        if (c % 7 == 0) { fmi3FreeInstance(inst); continue; }
        fmi3SetFloat64(inst, vr, 1, val, 1);          /* rejected values log errors */
        val[0] = 1.0;
        fmi3EnterInitializationMode(inst, fmi3False, 0.0, 0.0, fmi3False, 0.0);
        fmi3ExitInitializationMode(inst);
        fmi3SetFloat64(inst, vr, 2, val, 2);
        if (kind) {
            fmi3UpdateDiscreteStates(inst, &b1, &b2, &b3, &b4, &b5, &last);
            fmi3EnterContinuousTimeMode(inst);
            fmi3GetContinuousStateDerivatives(inst, dx, 6);
            fmi3GetEventIndicators(inst, z, 6);
        } else {
            for (k = 0; k < 5; ++k) fmi3DoStep(inst, k * 1e-3, 1e-3, fmi3True, &b1, &b2, &b3, &last);
            fmi3DoStep(inst, 1.0, 1e-3, fmi3True, &b1, &b2, &b3, &last);  /* wrong time */
        }
        fmi3GetFMUState(inst, &st);
        fmi3SerializedFMUStateSize(inst, st, &n);
        bytes = (fmi3Byte *)malloc(n);
        fmi3SerializeFMUState(inst, st, bytes, n);
        fmi3DeserializeFMUState(inst, bytes, n, &st2);
        fmi3SetFMUState(inst, st2);
        fmi3GetFloat64(inst, vr, 2, out, 2);
        free(bytes);
        fmi3FreeFMUState(inst, &st);
        fmi3FreeFMUState(inst, &st2);
        if (c % 3) fmi3Terminate(inst);
        fmi3FreeInstance(inst);
    }
    dlclose(lib);
    return 0;
}
"""


@pytest.mark.skipif(shutil.which("valgrind") is None, reason="valgrind is not installed")
@pytest.mark.parametrize("fmi,kind", [(2, "cs"), (2, "me"), (3, "cs"), (3, "me")])
def test_many_instantiate_free_cycles_leak_nothing(fmu, tmp_path, fmi, kind):
    from fmpy import read_model_description

    path = fmu("rough", fmi, kind)
    md = read_model_description(str(path))
    with zipfile.ZipFile(path) as zf:
        zf.extractall(tmp_path / "u")
    lib = tmp_path / "u" / "binaries" / ("linux64" if fmi == 2 else "x86_64-linux") / "boom.so"
    src = tmp_path / "cycles.c"
    src.write_text(CYCLES_C if fmi == 2 else CYCLES3_C)
    exe = tmp_path / "cycles"
    subprocess.run(["cc", "-g", "-I", str(fmi_headers_dir()), "-o", str(exe), str(src), "-ldl"],
                   check=True, capture_output=True)
    args = [str(lib), md.guid, "1" if kind == "me" else "0", "200"]
    assert subprocess.run([str(exe), *args]).returncode == 0
    proc = subprocess.run(["valgrind", "--leak-check=full", "--show-leak-kinds=definite,indirect",
                           "--errors-for-leak-kinds=definite,indirect", "--error-exitcode=9",
                           str(exe), *args], capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert "ERROR SUMMARY: 0 errors" in proc.stderr


def test_exported_symbols_of_every_binary_are_fmi(fmu, tmp_path):
    with zipfile.ZipFile(fmu("mixed", 3, "me")) as zf:
        zf.extractall(tmp_path)
    syms = exported_symbols(tmp_path / "binaries" / "x86_64-linux" / "boom.so")
    assert "fmi3GetContinuousStateDerivatives" in syms and "fmi3DoStep" in syms
    assert all(s.startswith("fmi3") for s in syms)


# -- an independent importer -------------------------------------------------------------------
def _ecospy():
    try:
        import ecospy
    except (ImportError, OSError) as exc:  # OSError: libtbb12 missing for its binary
        pytest.skip(f"ecospy is not usable here ({exc})")
    return ecospy


@pytest.mark.parametrize("fmi", [2, 3])
def test_ecospy_runs_the_fmu_with_results_equal_to_fmpy(fmu, fmi):
    ecospy = _ecospy()
    path = fmu("rough", fmi, "cs")
    h, n = 1e-3, 200
    t = np.arange(n + 1) * h
    f = 20 * np.sin(2 * np.pi * 3 * t)
    names = ["x[1]", "x[2]", "x[3]", "v[3]", "link_force[2]"]
    ref = cosimulate([FmuComponent(path, "boom")], [], t[-1], h,
                     load=Sampled(t, f[:, None], (3,)), load_target="boom",
                     record=[f"boom.{c}" for c in names])
    ecospy.EcosLib.set_log_level("warn")
    rows = []
    with ecospy.EcosSimulationStructure() as ss:
        ss.add_model("boom", str(path))
        with ecospy.EcosSimulation(structure=ss, step_size=h) as sim:
            sim.init()
            for k in range(n + 1):
                sim.set_real("boom::force[3]", float(f[k]))
                rows.append([sim.get_real(f"boom::{c}") for c in names])
                if k < n:
                    sim.step(1)
            sim.terminate()
    got = np.array(rows)
    assert got.shape == ref.values.shape
    assert np.max(np.abs(got - ref.values)) <= tol.FMU_ECOSPY_ABS
    assert np.max(np.abs(got[:, 2])) > 1e-4  # it moved


def test_captured_output_keeps_native_prints_off_stdout(capfd):
    """ecospy's loader prints to the process's stdout; the case runs it inside this."""
    import ctypes

    from export.build import captured_output

    libc = ctypes.CDLL(None)
    with captured_output() as log:
        libc.printf(b"from C printf\n")
        os.write(1, b"from fd 1\n")
        os.write(2, b"from fd 2\n")
        inside = log
    out, err = capfd.readouterr()
    assert "from" not in out and "from" not in err
    assert not inside.exists()


def test_fmi3_cs_interface_by_hand(fmu):
    """The FMI 3.0 doStep reports lastSuccessfulTime and terminateSimulation."""
    from fmpy import extract, read_model_description
    from fmpy.fmi3 import FMU3Slave

    path = fmu("mixed", 3, "cs")
    md = read_model_description(str(path))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    d = extract(str(path))
    s = FMU3Slave(guid=md.guid, unzipDirectory=d, modelIdentifier="boom")
    log: list = []
    s.instantiate(logMessage=lambda env, status, cat, msg: log.append(msg.decode()))
    s.enterInitializationMode(startTime=0.0)
    s.exitInitializationMode()
    s.setFloat64([vr["force[3]"]], [5.0])
    _, terminate, early, last = s.doStep(0.0, 0.01)
    assert (terminate, early) == (False, False) and math.isclose(last, 0.01)
    assert s.getFloat64([vr["time"]]) == [0.01]
    state = s.getFMUState()
    s.doStep(0.01, 0.02)
    after = s.getFloat64([vr["x[3]"], vr["v[3]"], vr["link_force[3]"]])
    s.setFMUState(state)
    assert s.getFloat64([vr["time"]]) == [0.01]
    s.doStep(0.01, 0.02)
    assert s.getFloat64([vr["x[3]"], vr["v[3]"], vr["link_force[3]"]]) == after
    s.freeFMUState(state)
    s.terminate()
    s.freeInstance()
    shutil.rmtree(d, ignore_errors=True)
    assert log == []
