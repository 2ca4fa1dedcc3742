"""The compiled path: the C core (``structure/native``) built on first use, cached, called by ctypes.

The shared library is compiled with the system C compiler (``$CC``, else ``cc``, ``gcc`` or
``clang``) as ``-O3 -fPIC -std=c99 -ffp-contract=off -shared ... -lm``: portable flags, and no
fused multiply-adds, so that the compiled path, the numpy reference and an FMU built from the
same file round alike.  The library is cached in ``$FORCESTATE_CACHE``, else
``$XDG_CACHE_HOME/forcestate``, else ``~/.cache/forcestate``, under a name keyed by a hash of
the sources, the compiler, its version and the flags, so that an edit or another compiler
builds afresh and nothing stale is ever loaded.  A build is written beside its final name and
renamed, so concurrent first uses never load half a file.

Without a working compiler :func:`load` raises :class:`BuildError`; ``structure.simulate.integrate``
then falls back to the reference path and says so on the result.

A simulation is a few ctypes calls of ``fs_run``, each a run of steps lasting about 0.1 s
(so that Ctrl-C is seen; a short run is one call): the per-step cost is the C's alone.
``fs_run`` steps booms without memory laws through its fused driver (terms batched by law,
checks at the outputs, ``boom_core.c``), bit-identical to the checked step ``fs_step`` that an
FMU takes; ``benchmarks/bench_boom.py`` measures it against a hand-written fused-loop C limit.
"""

from __future__ import annotations

import ctypes
import functools
import os
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import ArrayLike, NDArray

from joints.errors import InputError, NumericalError
from structure.native import core_sources, toolchain
from structure.simulate.pack import PackedBoom, PackedTable

Array = NDArray[np.float64]

#: compiler flags of the shared library (part of the cache key): the toolchain's at -O3, whose
#: vectorized loops (the link states, the stages) change no bit: no fused multiply-adds, and no
#: reassociation without -ffast-math
CFLAGS = (*("-O3" if f == "-O2" else f for f in toolchain.CFLAGS), "-shared")
LIBS = toolchain.LIBS

#: ``enum fs_status`` codes and what they mean
STATUS = {0: "ok", 1: "a link state left a table's measured range (extrapolation 'error')",
          2: "a non-finite state, input or force appeared", 3: "invalid model or arguments",
          4: "out of memory"}
FS_OK, FS_OUT_OF_RANGE, FS_NONFINITE, FS_BAD_MODEL, FS_NO_MEMORY = range(5)


#: the core could not be compiled or loaded (no compiler, a failed build)
BuildError = toolchain.BuildError


# -- building -------------------------------------------------------------------------------
cache_dir = toolchain.cache_dir
find_compiler = toolchain.find_compiler


def library_path(cc: str | None = None) -> Path:
    """Build the core if it is not cached yet; the path of the shared library.

    Parameters
    ----------
    cc : str, optional
        Compiler command (default :func:`find_compiler`).

    Raises
    ------
    BuildError
        No compiler, or the compilation failed (its message is included).
    """
    return toolchain.build_library(core_sources(), "boom_core.c", "boom_core", cc, CFLAGS)


class _Table(ctypes.Structure):
    _fields_ = [("nx", ctypes.c_int), ("nv", ctypes.c_int),
                ("xc", ctypes.POINTER(ctypes.c_double)), ("vc", ctypes.POINTER(ctypes.c_double)),
                ("f", ctypes.POINTER(ctypes.c_double)),
                ("x_lo", ctypes.c_double), ("x_hi", ctypes.c_double),
                ("v_lo", ctypes.c_double), ("v_hi", ctypes.c_double), ("extrap", ctypes.c_int)]


class _Model(ctypes.Structure):
    _fields_ = [("n_nodes", ctypes.c_int), ("base_free", ctypes.c_int),
                ("base_mass", ctypes.c_double), ("g_eff", ctypes.c_double),
                ("mass", ctypes.POINTER(ctypes.c_double)), ("n_terms", ctypes.c_int),
                ("term_link", ctypes.POINTER(ctypes.c_int)),
                ("term_type", ctypes.POINTER(ctypes.c_int)),
                ("term_param", ctypes.POINTER(ctypes.c_double)), ("n_tables", ctypes.c_int),
                ("tables", ctypes.POINTER(_Table)), ("link_table", ctypes.POINTER(ctypes.c_int)),
                ("term_mode", ctypes.POINTER(ctypes.c_double)), ("mode_reg", ctypes.c_double)]


_D = ctypes.POINTER(ctypes.c_double)
_I = ctypes.POINTER(ctypes.c_int)
_L = ctypes.POINTER(ctypes.c_long)
_M = ctypes.POINTER(_Model)


@functools.lru_cache(maxsize=8)
def _load(cc: str | None) -> ctypes.CDLL:
    lib = ctypes.CDLL(str(library_path(cc)))
    sigs = {
        "fs_n_state": ([_M], ctypes.c_int),
        "fs_n_energy": ([_M], ctypes.c_int),
        "fs_check": ([_M, ctypes.c_char_p, ctypes.c_size_t], ctypes.c_int),
        "fs_link_forces": ([_M, _D, _D], ctypes.c_int),
        "fs_derivatives": ([_M, _D, _D, _D, _D], ctypes.c_int),
        "fs_energy_rates": ([_M, _D, _D, _D, _D, _D], ctypes.c_int),
        "fs_step": ([_M, ctypes.c_double, _D, _D, _D, _D], ctypes.c_int),
        "fs_step_energy": ([_M, ctypes.c_double, _D, _D, _D, _D, _D], ctypes.c_int),
        "fs_run": ([_M, ctypes.c_double, ctypes.c_long, ctypes.c_int, _I, _D, ctypes.c_long, _D,
                    _D, _D, _D, _D, _L, _I], ctypes.c_int),
    }
    for name, (args, res) in sigs.items():
        fn = getattr(lib, name)
        fn.argtypes, fn.restype = args, res
    return lib


@functools.lru_cache(maxsize=8)
def _default_compiler(cc_env: str | None, path: str | None) -> str | None:
    # find_compiler searches the PATH; a simulation asks again on every call
    return find_compiler()


def load(cc: str | None = None) -> ctypes.CDLL:
    """The loaded core (built and cached on first use).

    Raises
    ------
    BuildError
        When no compiler works; callers that can fall back catch it.
    """
    try:
        return _load(cc or _default_compiler(os.environ.get("CC"), os.environ.get("PATH")))
    except OSError as exc:  # a library that exists but does not load
        raise BuildError(f"cannot load the compiled core ({exc})") from None


def available(cc: str | None = None) -> bool:
    """True when the compiled path can be used."""
    try:
        load(cc)
    except BuildError:
        return False
    return True


# -- the model as ctypes ----------------------------------------------------------------------
def _dptr(a: NDArray[np.float64]) -> ctypes._Pointer:
    return a.ctypes.data_as(_D)


def _iptr(a: NDArray[np.int32]) -> ctypes._Pointer:
    return a.ctypes.data_as(_I)


class CModel:
    """A :class:`~structure.simulate.pack.PackedBoom` as an ``fs_model``, checked by ``fs_check``.

    Holds the arrays the struct points into, so they live as long as it does.

    Raises
    ------
    InputError
        With ``fs_check``'s message when a parameter is invalid.
    """

    def __init__(self, packed: PackedBoom, lib: ctypes.CDLL | None = None) -> None:
        self.lib = lib or load()
        self.packed = packed
        keep: list[object] = []

        def darr(a: ArrayLike) -> NDArray[np.float64]:
            out = np.ascontiguousarray(a, dtype=np.float64)
            keep.append(out)
            return out

        def iarr(a: ArrayLike) -> NDArray[np.int32]:
            out = np.ascontiguousarray(a, dtype=np.intc)
            keep.append(out)
            return out

        # links that share one law carry equal copies of its table: give the C one copy, so
        # that a long boom's tables stay in cache (the forces are the same either way)
        unique: dict[tuple, int] = {}
        remap = []
        for t in packed.tables:
            key = (t.xc.tobytes(), t.vc.tobytes(), t.f.tobytes(), t.x_lo, t.x_hi, t.v_lo,
                   t.v_hi, t.extrap)
            remap.append(unique.setdefault(key, len(unique)))
        first: dict[int, PackedTable] = {}
        for t, i in zip(packed.tables, remap, strict=True):
            first.setdefault(i, t)
        tables = (_Table * max(1, len(unique)))()
        for k, t in first.items():
            tables[k] = _Table(t.nx, t.nv, _dptr(darr(t.xc)), _dptr(darr(t.vc)), _dptr(darr(t.f)),
                               t.x_lo, t.x_hi, t.v_lo, t.v_hi, t.extrap)
        keep.append(tables)
        link_table = [remap[i] if i >= 0 else -1 for i in packed.link_table.tolist()]
        # empty arrays still need a valid pointer: give one element
        tl = iarr(packed.term_link if packed.n_terms else [0])
        tt = iarr(packed.term_type if packed.n_terms else [1])
        tp = darr(packed.term_param if packed.n_terms else [0.0] * 3)
        self.model = _Model(packed.n_nodes, packed.base_free, packed.base_mass, packed.g_eff,
                            _dptr(darr(packed.mass)), packed.n_terms, _iptr(tl), _iptr(tt),
                            _dptr(tp), len(unique), tables, _iptr(iarr(link_table)))
        self._keep = keep
        self.ref = ctypes.byref(self.model)
        msg = ctypes.create_string_buffer(256)
        if self.lib.fs_check(self.ref, msg, 256) != FS_OK:
            raise InputError(f"boom: {msg.value.decode(errors='replace')}")
        self.n_state = int(self.lib.fs_n_state(self.ref))
        self.n_energy = int(self.lib.fs_n_energy(self.ref))


class CoreError(NumericalError):
    """A call of the C core returned a failing ``fs_status`` (kept in ``status``)."""

    def __init__(self, message: str, status: int) -> None:
        super().__init__(message)
        self.status = status


def _status_error(code: int, what: str) -> CoreError:
    return CoreError(f"{what}: {STATUS.get(code, f'status {code}')}", code)


def link_forces(model: CModel, state: ArrayLike) -> Array:
    """Link forces [N] at a state vector (``fs_link_forces``)."""
    s = np.ascontiguousarray(state, dtype=np.float64)
    if s.shape != (model.n_state,):
        raise InputError(f"state must have {model.n_state} entries, got shape {s.shape}")
    f = np.zeros(model.packed.n_nodes)
    code = model.lib.fs_link_forces(model.ref, _dptr(s), _dptr(f))
    if code != FS_OK:
        raise _status_error(code, "fs_link_forces")
    return f


def derivatives(model: CModel, state: ArrayLike, f_ext: ArrayLike) -> tuple[Array, Array]:
    """State derivative and energy rates (``fs_energy_rates``).

    Parameters
    ----------
    model : CModel
    state : array (n_state,)   positions, velocities (a free base first), then the
        internal states of the memory laws
    f_ext : array (N,) or, with a free base, (N + 1,)  [N]   external forces on the nodes;
        N + 1 values put the free base's force first (the core's order, ``boom_core.h``),
        N values leave the base unloaded

    Returns
    -------
    dstate : ndarray (n_state,)
    erate : ndarray (2 + 2 N,)  [W]   see ``boom_core.h``
    """
    s = np.ascontiguousarray(state, dtype=np.float64)
    fe = np.ascontiguousarray(f_ext, dtype=np.float64)
    n, nd = model.packed.n_nodes, model.packed.n_dof
    if fe.ndim == 1 and fe.size == n and nd > n:
        fe = np.concatenate([[0.0], fe])  # no force on the free base
    if s.shape != (model.n_state,) or fe.shape != (nd,):
        want = f"{n}" if nd == n else f"{n} (nodes) or {nd} (free base first)"
        raise InputError(f"state must have {model.n_state} and f_ext {want} "
                         f"entries, got {s.shape} and {fe.shape}")
    ds, er = np.zeros(model.n_state), np.zeros(model.n_energy)
    code = model.lib.fs_energy_rates(model.ref, _dptr(s), _dptr(fe), _dptr(ds), _dptr(er), None)
    if code != FS_OK:
        raise _status_error(code, "fs_energy_rates")
    return ds, er


@dataclass(frozen=True, eq=False)
class RunOutput:
    """Raw output of ``fs_run``.

    Parameters
    ----------
    state : ndarray (n_valid, n_state)   states at the valid outputs
    link_force : ndarray (n_valid, N)  [N]
    energy : ndarray (n_valid, 2 + 2 N) or None  [J]   accumulators (``boom_core.h``)
    n_done : int   completed steps
    status : int   ``enum fs_status``
    fail_link : int   link (0-based) whose law failed, or -1
    """

    state: Array
    link_force: Array
    energy: Array | None
    n_done: int
    status: int
    fail_link: int


#: Wall time one call of ``fs_run`` aims at [s]: a run is cut into calls this long, so that
#: Ctrl-C (seen by Python between calls) stops it within about this time.
CHUNK_SECONDS = 0.1
#: evaluations (terms, tables, nodes, each stage) of the first call: ~10 ms at a few ns each,
#: so that a short run is one call and a long one is sized from its first call's time
FIRST_CHUNK_WORK = 4_000_000


def run(model: CModel, h: float, n_steps: int, driven: ArrayLike, f_drv: ArrayLike,
        out_every: int, state0: ArrayLike, energy: bool = True,
        chunk_steps: int | None = None,
        progress: Callable[[int, int], None] | None = None) -> RunOutput:
    """Integrate ``n_steps`` RK4 steps by calls of ``fs_run``, each a bounded run of steps.

    The state and the energy accumulators are carried from call to call in place, so the
    result is bit-identical to one call for the whole run; between calls Python sees Ctrl-C.

    Parameters
    ----------
    model : CModel
    h : float  [s]   step
    n_steps : int   a multiple of ``out_every``
    driven : array (n_driven,) int   0-based nodes carrying external forces, -1 a free base
    f_drv : array (n_steps + 1, n_driven)  [N]   their forces at the step boundaries
    out_every : int   steps between outputs
    state0 : array (n_state,)   initial state
    energy : bool   accumulate the energy balance
    chunk_steps : int, optional   steps per call (default: sized to :data:`CHUNK_SECONDS`
        from the time of the first calls)
    progress : callable, optional   ``progress(steps_done, n_steps)`` after each call

    Returns
    -------
    RunOutput
        Outputs at steps ``0, out_every, ..``, as far as the run got.
    """
    import time

    drv = np.ascontiguousarray(driven, dtype=np.intc).reshape(-1)
    fd = np.ascontiguousarray(f_drv, dtype=np.float64)
    if fd.shape != (n_steps + 1, drv.size):
        raise InputError(f"f_drv must have shape {(n_steps + 1, drv.size)}, got {fd.shape}")
    if n_steps % out_every:
        raise InputError(f"n_steps={n_steps} must be a multiple of out_every={out_every}")
    if chunk_steps is not None and chunk_steps < 1:
        raise InputError(f"chunk_steps must be >= 1, got {chunk_steps}")
    state = np.array(state0, dtype=np.float64)
    if state.shape != (model.n_state,):
        raise InputError(f"state0 must have {model.n_state} entries, got shape {state.shape}")
    n_out = n_steps // out_every + 1
    n = model.packed.n_nodes
    out_s = np.zeros((n_out, model.n_state))
    out_f = np.zeros((n_out, n))
    e = np.zeros(model.n_energy) if energy else None
    out_e = np.zeros((n_out, model.n_energy)) if energy else None
    # scratch outputs of a call that ends between two outputs
    sc_s, sc_f = np.zeros((2, model.n_state)), np.zeros((2, n))
    sc_e = np.zeros((2, model.n_energy)) if energy else None
    n_done = ctypes.c_long(0)
    fail = ctypes.c_int(-1)
    nd = drv.size
    row_bytes = 8 * max(nd, 1)

    def call(s0: int, m: int, every: int, o_s: NDArray[np.float64], o_f: NDArray[np.float64],
             o_e: NDArray[np.float64] | None) -> int:
        # fd rows s0 .. s0 + m; outputs written from o_s[0] (the state at step s0, again)
        fptr = (ctypes.cast(fd.ctypes.data + s0 * row_bytes, ctypes.POINTER(ctypes.c_double))
                if fd.size else None)
        return int(model.lib.fs_run(
            model.ref, float(h), int(m), int(nd), _iptr(drv) if nd else None, fptr, int(every),
            _dptr(state), _dptr(e) if e is not None else None, _dptr(o_s), _dptr(o_f),
            _dptr(o_e) if o_e is not None else None, ctypes.byref(n_done), ctypes.byref(fail)))

    # the first call's length from the work of a step (about 4 evaluations of every term,
    # table and node, a memory law's states dearer), later ones from the measured rate
    work = 4 * (model.packed.n_terms + model.packed.n_tables + n) + 40 * model.packed.n_internal
    chunk = chunk_steps or max(out_every, min(n_steps, FIRST_CHUNK_WORK // max(work, 1)))
    done, code, total = 0, FS_OK, -1
    if n_steps == 0:
        code = call(0, 0, out_every, out_s, out_f, out_e)
        total = n_done.value
    while done < n_steps:
        m = min(chunk, n_steps - done)
        if done % out_every == 0 and m >= out_every:
            m -= m % out_every  # whole output intervals, written in place
            k = done // out_every
            tic = time.perf_counter()
            code = call(done, m, out_every, out_s[k:], out_f[k:],
                        None if out_e is None else out_e[k:])
        else:
            # part of one output interval: to its end at most, outputs to the scratch rows
            m = min(m, out_every - done % out_every)
            tic = time.perf_counter()
            code = call(done, m, m, sc_s, sc_f, sc_e)
            if done == 0 and n_done.value >= 0:  # the initial output
                out_s[0], out_f[0] = sc_s[0], sc_f[0]
                if out_e is not None and sc_e is not None:
                    out_e[0] = sc_e[0]
            if code == FS_OK and (done + m) % out_every == 0:
                k = (done + m) // out_every
                out_s[k], out_f[k] = sc_s[1], sc_f[1]
                if out_e is not None and sc_e is not None:
                    out_e[k] = sc_e[1]
        elapsed = time.perf_counter() - tic
        if code != FS_OK:
            total = done + max(n_done.value, -1) if not (done == 0 and n_done.value < 0) else -1
            break
        done += m
        if progress is not None:
            progress(done, n_steps)
        if chunk_steps is None:
            rate = m / max(elapsed, 1e-6)
            chunk = max(1, min(int(rate * CHUNK_SECONDS), 4 * chunk))
    if code == FS_OK:
        total = n_steps
    # n_done = -1 when even the initial output failed: floor division gives 0 valid outputs
    valid = n_out if code == FS_OK else total // out_every + 1
    return RunOutput(out_s[:valid], out_f[:valid], None if out_e is None else out_e[:valid],
                     int(total), int(code), int(fail.value))
