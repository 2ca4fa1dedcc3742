"""A small co-simulation master: fixed communication step, FMUs (through fmpy) and Python models.

Scheme (fixed step ``H``, communication points ``t_k = t_0 + k H``)::

    at t_k:  for each component in the given order:
                 set its inputs from the connections (outputs known at t_k) and the
                 external load, then read its outputs at t_k
             record the requested variables at t_k
             step every component from t_k to t_k + H (inputs held, or ramped, see below)

The order resolves direct feed-through: list an algebraic component (a controller) after the
components whose outputs it reads.  Inputs are held across a step (zero-order hold) unless a
ramp is asked for (``ramp=True``): an FMI 2.0 FMU that can interpolate inputs then receives
the first derivative of each externally loaded input, the secant slope to ``t_{k+1}``, so
that the force it sees is the load's linear interpolation -- exactly as ``forcestate
simulate`` applies a FORCES.csv when the samples lie on the communication grid.  Connection
signals are always held (their future is unknown).  The error of the held exchange is of
first order in ``H`` (demonstrated by ``cases/cosim``).

Examples
--------
>>> gain = PythonModel("gain", inputs=("u",), outputs=("y",),
...                    output=lambda t, state, u: ({"y": 2.0 * u["u"]}))
>>> clock = PythonModel("clock", inputs=(), outputs=("t",),
...                     output=lambda t, state, u: ({"t": t}))
>>> r = cosimulate([clock, gain], [Connection("clock.t", "gain.u")], t_end=0.3, step=0.1,
...                record=["gain.y"])
>>> [round(float(y), 12) for y in r.values[:, 0]]
[0.0, 0.2, 0.4, 0.6]
"""

from __future__ import annotations

import math
import os
import shutil
import tempfile
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol, runtime_checkable

import numpy as np
from numpy.typing import NDArray

from joints.errors import InputError, NumericalError

Array = NDArray[np.float64]


#: the most RK4 sub-steps of one communication step (the FMU's FSI_MAX_SUBSTEPS)
MAX_SUBSTEPS = 1e9
#: sub-steps of the first doStep call of a long communication step; later calls are sized to
#: about CHUNK_SECONDS of computing, so that Ctrl-C waits for no more than that
CHUNK_START = 20_000
CHUNK_SECONDS = 0.1


class CosimError(NumericalError):
    """A component could not complete a step (the message says which and why)."""


@runtime_checkable
class Component(Protocol):
    """What the master needs of a component."""

    name: str
    inputs: tuple[str, ...]
    outputs: tuple[str, ...]

    def start(self, t0: float) -> None: ...
    def set_inputs(self, values: Mapping[str, float],
                   slopes: Mapping[str, float] | None = None) -> None: ...
    def get(self, names: Sequence[str]) -> list[float]: ...
    def step(self, t: float, h: float) -> None: ...
    def stop(self) -> None: ...


@dataclass
class PythonModel:
    """A Python model as a component: optional state advanced by ``advance``.

    Parameters
    ----------
    name : str
    inputs, outputs : tuple of str   variable names
    output : callable   ``output(t, state, u) -> {name: value}``: outputs at ``t`` from the
        inputs ``u`` at ``t`` (a controller law)
    advance : callable, optional   ``advance(t, h, state, u) -> state``: the state at ``t + h``
        with the inputs held (e.g. a controller's integrator); default: no state
    state0 : any   initial state
    """

    name: str
    inputs: tuple[str, ...]
    outputs: tuple[str, ...]
    output: Callable[[float, Any, Mapping[str, float]], Mapping[str, float]]
    advance: Callable[[float, float, Any, Mapping[str, float]], Any] | None = None
    state0: Any = None
    _t: float = field(default=0.0, init=False, repr=False)
    _u: dict[str, float] = field(default_factory=dict, init=False, repr=False)
    _state: Any = field(default=None, init=False, repr=False)

    def start(self, t0: float) -> None:
        self._t, self._state = t0, self.state0
        self._u = {n: 0.0 for n in self.inputs}

    def set_inputs(self, values: Mapping[str, float],
                   slopes: Mapping[str, float] | None = None) -> None:
        for k, v in values.items():
            if k not in self.inputs:
                raise InputError(f"{self.name}: no input {k!r} (inputs: {', '.join(self.inputs)})")
            self._u[k] = float(v)

    def get(self, names: Sequence[str]) -> list[float]:
        y = self.output(self._t, self._state, dict(self._u))
        try:
            return [float(y[n]) for n in names]
        except KeyError as exc:
            raise InputError(f"{self.name}: output function gave no {exc.args[0]!r}") from None

    def step(self, t: float, h: float) -> None:
        if self.advance is not None:
            self._state = self.advance(t, h, self._state, dict(self._u))
        self._t = t + h

    def stop(self) -> None:
        pass


class FmuComponent:
    """A Co-Simulation FMU (FMI 2.0 or 3.0) as a component, run through fmpy.

    Parameters
    ----------
    path : path   the ``.fmu``
    name : str   component name used in connections
    parameters : mapping, optional   start values of parameters (and initial states) by name,
        set before initialization
    """

    def __init__(self, path: str | Path, name: str = "fmu",
                 parameters: Mapping[str, float] | None = None) -> None:
        from fmpy import read_model_description

        self.path = Path(path)
        if not self.path.is_file():
            raise InputError(f"{self.path}: FMU does not exist")
        self.name = name
        try:
            self.md = read_model_description(str(self.path))
        except Exception as exc:  # fmpy raises bare Exceptions for unreadable files
            raise InputError(f"{self.path}: not a readable FMU ({exc})") from None
        if self.md.coSimulation is None:
            raise InputError(f"{self.path}: not a Co-Simulation FMU (this master steps CS FMUs)")
        self.fmi = 3 if self.md.fmiVersion.startswith("3") else 2
        self._check_binary()
        self.vr = {v.name: v.valueReference for v in self.md.modelVariables}
        self.inputs = tuple(v.name for v in self.md.modelVariables if v.causality == "input")
        self.outputs = tuple(v.name for v in self.md.modelVariables if v.causality == "output")
        self.parameters = dict(parameters or {})
        for k in self.parameters:
            if k not in self.vr:
                raise InputError(f"{self.path}: no variable {k!r}")
        self.can_ramp = self.fmi == 2 and bool(self.md.coSimulation.canInterpolateInputs)
        self.internal_step = self._internal_step()
        self.messages: list[str] = []
        self._fmu: Any = None
        self._dir: str | None = None
        self._t = 0.0
        self._held: dict[str, float] = {}
        self._slopes: dict[str, float] = {}
        self._chunk = CHUNK_START

    def _check_binary(self) -> None:
        """The shared library of this platform must be in the FMU (fmpy's own failure, a
        bare Exception from the loader, would surface as an internal error)."""
        import zipfile

        from export.build import platform_folder

        mid = self.md.coSimulation.modelIdentifier
        want = f"binaries/{platform_folder(self.fmi)}/{mid}.so"
        try:
            with zipfile.ZipFile(self.path) as zf:
                names = zf.namelist()
        except (zipfile.BadZipFile, OSError) as exc:
            raise InputError(f"{self.path}: not a readable FMU ({exc})") from None
        if want not in names:
            have = sorted({n.split("/")[1] for n in names
                           if n.startswith("binaries/") and n.count("/") >= 2})
            raise InputError(f"{self.path}: has no shared library {want} for this platform "
                             f"(binaries for: {', '.join(have) or 'none'}); export it here, or "
                             "rebuild it from its sources")

    def _internal_step(self) -> float | None:
        """The fixed internal RK4 step of a forcestate FMU (None for another tool's FMU)."""
        if self.md.generationTool != "forcestate export":
            return None
        cs = self.md.coSimulation
        h = getattr(cs, "fixedInternalStepSize", None) if self.fmi == 3 else None
        if h is None and self.md.defaultExperiment is not None:
            h = self.md.defaultExperiment.stepSize
        try:
            h = float(h)  # type: ignore[arg-type]
        except (TypeError, ValueError):
            return None
        return h if math.isfinite(h) and h > 0 else None

    def check_step(self, h: float) -> None:
        """Refuse a communication step the FMU cannot cut into at most ``MAX_SUBSTEPS``
        sub-steps of its internal step (the FMU itself refuses such a ``doStep``)."""
        if self.internal_step is None:
            return
        n = math.ceil(h / self.internal_step * (1.0 - 1e-12)) if math.isfinite(h) else math.inf
        if not n <= MAX_SUBSTEPS:
            raise InputError(f"{self.name} ({self.path.name}): communication step {h:g} s needs "
                             f"{float(n):.3g} RK4 sub-steps of {self.internal_step:g} s, more "
                             f"than the limit {MAX_SUBSTEPS:g} per step: use a shorter step")

    # -- logging --------------------------------------------------------------------------
    def _log3(self, env: Any, status: int, category: bytes, message: bytes) -> None:
        self.messages.append(message.decode(errors="replace"))

    def _log2(self, env: Any, name: bytes, status: int, category: bytes, message: bytes) -> None:
        # FMI 2.0 messages are format strings; without fmpy's (process-global) formatting
        # proxy a forcestate FMU's message arrives whole, with '%' doubled
        self.messages.append(message.decode(errors="replace").replace("%%", "%"))

    def _fail(self, what: str, exc: Exception) -> CosimError:
        last = self.messages[-1] if self.messages else str(exc)
        return CosimError(f"{self.name} ({self.path.name}): {what}: {last}")

    # -- life cycle --------------------------------------------------------------------------
    def start(self, t0: float) -> None:
        from fmpy import extract
        from fmpy.fmi1 import FMICallException

        mid = self.md.coSimulation.modelIdentifier
        self._t = t0
        try:
            self._dir = tempfile.mkdtemp(prefix="fs-cosim-")
            extract(str(self.path), self._dir)
            if self.fmi == 2:
                from fmpy import calloc, free
                from fmpy.fmi2 import (
                    FMU2Slave,
                    fmi2CallbackAllocateMemoryTYPE,
                    fmi2CallbackFreeMemoryTYPE,
                    fmi2CallbackFunctions,
                    fmi2CallbackLoggerTYPE,
                )

                cb = fmi2CallbackFunctions()
                cb.logger = fmi2CallbackLoggerTYPE(self._log2)
                cb.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
                cb.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
                self._callbacks = cb  # keep alive while the FMU runs
                fmu = FMU2Slave(guid=self.md.guid, unzipDirectory=self._dir,
                                modelIdentifier=mid, instanceName=self.name)
                fmu.instantiate(callbacks=cb)
                self._fmu = fmu
                fmu.setupExperiment(startTime=t0)
                self._set_params()
                fmu.enterInitializationMode()
                fmu.exitInitializationMode()
            else:
                from fmpy.fmi3 import FMU3Slave

                fmu = FMU3Slave(guid=self.md.guid, unzipDirectory=self._dir,
                                modelIdentifier=mid, instanceName=self.name)
                fmu.instantiate(logMessage=self._log3)
                self._fmu = fmu
                self._set_params()
                fmu.enterInitializationMode(startTime=t0)
                fmu.exitInitializationMode()
        except FMICallException as exc:
            err = self._fail("initialization failed", exc)
            self.stop()
            raise err from None
        except BaseException:  # also Ctrl-C: the extraction folder never outlives a start
            self.stop()
            raise

    def _set_params(self) -> None:
        for k, v in self.parameters.items():
            self._set([k], [float(v)])

    def _set(self, names: Sequence[str], values: Sequence[float]) -> None:
        vrs = [self.vr[n] for n in names]
        if self.fmi == 2:
            self._fmu.setReal(vrs, list(values))
        else:
            self._fmu.setFloat64(vrs, list(values))

    def set_inputs(self, values: Mapping[str, float],
                   slopes: Mapping[str, float] | None = None) -> None:
        from fmpy.fmi1 import FMICallException

        names = list(values)
        for n in names:
            if n not in self.inputs:
                raise InputError(f"{self.name}: no input {n!r} (inputs: {', '.join(self.inputs)})")
        try:
            self._set(names, [values[n] for n in names])
            self._held.update({n: float(values[n]) for n in names})
            for n in names:
                self._slopes.pop(n, None)  # a new value without a slope is held (FMI 2)
            if slopes and self.can_ramp:
                ks = list(slopes)
                self._fmu.setRealInputDerivatives([self.vr[k] for k in ks], [1] * len(ks),
                                                  [float(slopes[k]) for k in ks])
                self._slopes.update({k: float(slopes[k]) for k in ks})
        except FMICallException as exc:
            raise self._fail("setting inputs failed", exc) from None

    def get(self, names: Sequence[str]) -> list[float]:
        from fmpy.fmi1 import FMICallException

        try:
            vrs = [self.vr[n] for n in names]
        except KeyError as exc:
            raise InputError(f"{self.name}: no variable {exc.args[0]!r}") from None
        try:
            return list(self._fmu.getReal(vrs) if self.fmi == 2 else self._fmu.getFloat64(vrs))
        except FMICallException as exc:
            raise self._fail("reading outputs failed", exc) from None

    def step(self, t: float, h: float) -> None:
        """Advance from ``t`` to ``t + h``.

        A step of a forcestate FMU that needs many internal sub-steps is passed as several
        ``doStep`` calls of whole sub-steps (each at most about ``CHUNK_SECONDS`` of
        computing), so that Ctrl-C is honoured between them; the FMU cuts each call into the
        very sub-steps of the whole step, and ramped inputs are set to their value at the
        start of each call, so the result is the one ``doStep`` over ``h`` would give (to
        round-off).
        """
        import time

        if self.internal_step is None or h <= 0:
            self._do_step(t, h)
            return
        self.check_step(h)
        n = max(1, math.ceil(h / self.internal_step * (1.0 - 1e-12)))
        if n <= self._chunk:
            self._do_step(t, h)
            return
        hs, done = h / n, 0
        ramp = {k: (self._held[k], d) for k, d in self._slopes.items()}  # value at t, slope
        while done < n:
            m = min(self._chunk, n - done)
            if done and ramp:
                tau = done * hs
                self.set_inputs({k: f + d * tau for k, (f, d) in ramp.items()},
                                {k: d for k, (f, d) in ramp.items()})
            t0 = time.perf_counter()
            self._do_step(t + done * hs, (h - done * hs) if done + m == n else m * hs)
            took = time.perf_counter() - t0
            done += m
            # about CHUNK_SECONDS per call, whatever the boom's cost per sub-step
            if m == self._chunk:
                scale = CHUNK_SECONDS / max(took, 1e-6)
                self._chunk = int(min(max(self._chunk * min(max(scale, 0.25), 4.0), 1000),
                                      MAX_SUBSTEPS))

    def _do_step(self, t: float, h: float) -> None:
        from fmpy.fmi1 import FMICallException

        try:
            if self.fmi == 2:
                self._fmu.doStep(currentCommunicationPoint=t, communicationStepSize=h)
            else:
                _, terminate, _, last = self._fmu.doStep(t, h)
                if terminate:
                    raise CosimError(f"{self.name} ({self.path.name}): terminated at t = {last:g}"
                                     f" s: {self.messages[-1] if self.messages else ''}")
        except FMICallException as exc:
            raise self._fail(f"doStep at t = {t:.9g} s failed", exc) from None

    def stop(self) -> None:
        if self._fmu is not None:
            try:
                self._fmu.terminate()
            except Exception:  # noqa: BLE001 - an FMU in error state may refuse to terminate
                pass
            try:
                self._fmu.freeInstance()
            finally:
                self._fmu = None
        if self._dir is not None:
            shutil.rmtree(self._dir, ignore_errors=True)
            self._dir = None


@dataclass(frozen=True)
class Connection:
    """``dst`` input takes ``gain * src`` output; names are ``"component.variable"``.

    Parameters
    ----------
    src : str   e.g. ``"boom.x[3]"``
    dst : str   e.g. ``"controller.x_tip"``
    gain : float   scale (e.g. -1 for a reaction)
    """

    src: str
    dst: str
    gain: float = 1.0


@dataclass(frozen=True, eq=False)
class CosimResult:
    """Recorded values at the communication points.

    Parameters
    ----------
    t : ndarray (n,)  [s]
    names : tuple of str   recorded variables, ``"component.variable"``
    values : ndarray (n, len(names))
    step : float  [s]   communication step
    success : bool
    message : str
    """

    t: Array
    names: tuple[str, ...]
    values: Array
    step: float
    success: bool
    message: str

    def column(self, name: str) -> Array:
        """The recorded values of one variable."""
        try:
            return self.values[:, self.names.index(name)]
        except ValueError:
            raise InputError(f"cosim result: {name!r} was not recorded "
                             f"(recorded: {', '.join(self.names)})") from None


def _split(ref: str, comps: Mapping[str, Component], what: str) -> tuple[str, str]:
    name, _, var = ref.partition(".")
    if not var or name not in comps:
        raise InputError(f"{what} {ref!r}: expected 'component.variable' with a component of "
                         f"{', '.join(comps)}")
    return name, var


def cosimulate(components: Sequence[Component], connections: Sequence[Connection], t_end: float,
               step: float, *, t0: float = 0.0, load: Any = None, load_target: str | None = None,
               ramp: bool = False, record: Sequence[str] | None = None,
               progress: Callable[[str], None] | None = None) -> CosimResult:
    """Run components coupled at a fixed communication step.

    Parameters
    ----------
    components : sequence of Component   in exchange order (see the module notes)
    connections : sequence of Connection
    t_end : float  [s]   end time; the last communication point is the last ``t_k <= t_end``
    step : float  [s]   communication step ``H``
    t0 : float  [s]   start time
    load : structure.simulate.loads load, optional   external forces ``force[i]`` on
        ``load_target``'s inputs (``load.nodes`` are the node numbers i; 0 is a free base,
        input ``force[0]``)
    load_target : str, optional   the component that receives the load
    ramp : bool   pass the load's secant slopes as input derivatives (FMI 2.0, see notes)
    record : sequence of str, optional   ``"component.variable"`` to record (default: every
        output of every component)
    progress : callable, optional   progress messages

    Returns
    -------
    CosimResult
        ``success=False`` with the component's message when a step fails; the values up to
        the last completed communication point are kept.
    """
    if not (isinstance(step, (int, float)) and math.isfinite(step) and step > 0):
        raise InputError(f"cosim: step must be a finite time > 0 s, got {step!r}")
    if not (isinstance(t_end, (int, float)) and math.isfinite(t_end) and t_end > t0):
        raise InputError(f"cosim: t_end must be finite and > t0 = {t0:g} s, got {t_end!r}")
    comps = {c.name: c for c in components}
    if len(comps) != len(components):
        raise InputError("cosim: component names must be unique")
    wires: dict[str, list[tuple[str, str, str, float]]] = {c: [] for c in comps}
    for con in connections:
        sc, sv = _split(con.src, comps, "connection source")
        dc, dv = _split(con.dst, comps, "connection target")
        if sv not in comps[sc].outputs:
            raise InputError(f"connection source {con.src!r}: {sc} has no output {sv!r}")
        if dv not in comps[dc].inputs:
            raise InputError(f"connection target {con.dst!r}: {dc} has no input {dv!r}")
        wires[dc].append((dv, sc, sv, float(con.gain)))
    load_inputs: list[str] = []
    if load is not None:
        if load_target not in comps:
            raise InputError(f"cosim: load_target must name a component, got {load_target!r}")
        load_inputs = [f"force[{n}]" for n in load.nodes]
        for n in load_inputs:
            if n not in comps[load_target].inputs:
                why = " (force[0] is a free base's: this boom's base is fixed)" \
                    if n == "force[0]" else ""
                raise InputError(f"cosim: the load drives {n!r}, which {load_target} does not "
                                 f"have{why} (inputs: {', '.join(comps[load_target].inputs)})")
    rec = list(record) if record is not None else [f"{c.name}.{o}" for c in components
                                                   for o in c.outputs]
    rec_split = [_split(r, comps, "recorded variable") for r in rec]
    # one get per component and communication point for what is recorded beyond its outputs
    extra: dict[str, list[str]] = {}
    for cn, var in rec_split:
        if var not in comps[cn].outputs and var not in extra.setdefault(cn, []):
            extra[cn].append(var)
    for c in components:
        check = getattr(c, "check_step", None)
        if check is not None:
            check(step)
    n_points = math.floor((t_end - t0) / step + 1e-9) + 1
    _check_memory(n_points, len(rec) + 1 + len(load_inputs))
    n_steps = int(n_points - 1)
    times = t0 + step * np.arange(n_steps + 1, dtype=float)
    values = np.full((n_steps + 1, len(rec)), np.nan)
    f_all = np.asarray(load.forces(times), float) if load is not None else None
    started: list[Component] = []
    success, message, done = True, "ok", 0
    try:
        for c in components:
            c.start(t0)
            started.append(c)
        for k in range(n_steps + 1):
            t = float(times[k])
            known: dict[tuple[str, str], float] = {}
            for c in components:
                vals: dict[str, float] = {}
                for dv, sc, sv, gain in wires[c.name]:
                    key = (sc, sv)
                    if key not in known:
                        known[key] = comps[sc].get([sv])[0]
                    vals[dv] = gain * known[key]
                slopes = None
                if f_all is not None and c.name == load_target:
                    f_now = f_all[k]
                    vals.update({n: float(f) for n, f in zip(load_inputs, f_now, strict=True)})
                    if ramp and k < n_steps:
                        slopes = {n: float((b - a) / step) for n, a, b
                                  in zip(load_inputs, f_now, f_all[k + 1], strict=True)}
                if vals:
                    c.set_inputs(vals, slopes)
                if c.outputs:
                    known.update({(c.name, o): y for o, y in zip(c.outputs, c.get(c.outputs),
                                                                  strict=True)})
            for cn, names in extra.items():
                known.update({(cn, v): y for v, y in zip(names, comps[cn].get(names),
                                                         strict=True)})
            values[k] = [known[key] for key in rec_split]
            done = k + 1
            if k == n_steps:
                break
            for c in components:
                c.step(t, step)
            if progress is not None and n_steps >= 10 and (k + 1) % (n_steps // 10) == 0:
                progress(f"cosim: t = {times[k + 1]:.6g} s of {times[-1]:.6g} s")
    except CosimError as exc:
        success, message = False, str(exc)
    finally:
        for c in reversed(started):
            c.stop()
    return CosimResult(times[:done], tuple(rec), values[:done], float(step), success, message)


def _check_memory(n_points: float, n_columns: int) -> None:
    """Refuse a run whose recorded values would take more than half the machine's memory."""
    need = float(n_points) * n_columns * 8.0 * 2  # the values, the times and the loads
    try:
        total = float(os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES"))
    except (ValueError, OSError, AttributeError):
        total = math.inf
    if need > total / 2:
        raise InputError(f"cosim: {n_points:.4g} communication points x {n_columns} values need "
                         f"about {need / 2**30:.3g} GiB, more than half the memory "
                         f"({total / 2**30:.3g} GiB): use a longer step or a shorter run")


def observed_order(steps: Sequence[float], errors: Sequence[float]) -> float:
    """Least-squares slope of ``log(error)`` against ``log(step)``: the observed order ``p`` of
    ``error ~ C step^p``.

    >>> round(observed_order([0.1, 0.01, 0.001], [2e-2, 2e-3, 2e-4]), 6)
    1.0
    """
    h, e = np.log(np.asarray(steps, float)), np.log(np.asarray(errors, float))
    if h.size < 2 or not (np.all(np.isfinite(h)) and np.all(np.isfinite(e))):
        raise InputError("observed_order: needs >= 2 positive steps and errors")
    return float(np.polyfit(h, e, 1)[0])
