"""External force histories on boom nodes: sampled (a FORCES.csv), sine, sweep, impulse, random.

A load gives the forces on its driven nodes at any times: ``load.forces(t) -> (n, n_driven)``
[N], ``load.nodes`` the driven nodes (1-based as in ``force[i]``; 0 is a free base).  The
time integration samples a load at its step boundaries and interpolates linearly across each
step, so features shorter than a few steps are not resolved (``load.resolution`` says how
short the load's features are; ``structure.simulate.integrate`` notes a step coarser than it).

Spec strings (``forcestate simulate --excitation``), parameters in SI units:

* ``sine:node=3,amp=10,freq=5[,phase=0]``  ``amp sin(2 pi freq t + phase)`` [N, Hz, rad]
* ``sweep:node=3,amp=10,f0=1,f1=50[,duration=T]``  linear chirp from f0 to f1 [Hz] over
  ``duration`` [s] (default: the simulated time), zero afterwards
* ``impulse:node=3,area=0.5,t0=0.01,width=0.002``  half-sine pulse of impulse ``area`` [N s]
  starting at ``t0`` [s], lasting ``width`` [s]
* ``random:node=3,rms=5,fmax=200,seed=1[,duration=T]``  Gaussian samples every
  ``1 / (2 fmax)`` s scaled to ``rms`` [N], linearly interpolated, from a seeded generator

Examples
--------
>>> s = parse("sine:node=2,amp=10,freq=5")
>>> s.nodes, round(float(s.forces([0.05])[0, 0]), 6)
((2,), 10.0)
>>> p = Impulse(node=1, area=0.5, t0=0.0, width=0.01)
>>> t = np.linspace(0.0, 0.01, 2001)
>>> round(float(np.trapezoid(p.forces(t)[:, 0], t)), 6)
0.5
"""

from __future__ import annotations

import math
import os
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Protocol, runtime_checkable

import numpy as np
from numpy.typing import ArrayLike, NDArray

from joints.checks import number
from joints.errors import InputError

Array = NDArray[np.float64]


@runtime_checkable
class Load(Protocol):
    """What the time integration needs of a load."""

    @property
    def nodes(self) -> tuple[int, ...]: ...

    @property
    def t_span(self) -> tuple[float, float] | None: ...

    @property
    def resolution(self) -> float: ...

    def forces(self, t: ArrayLike) -> Array: ...


def _node(node: int, where: str) -> int:
    if isinstance(node, bool) or not isinstance(node, (int, np.integer)) or node < 0:
        raise InputError(f"{where}: node must be an integer >= 1 (0: a free base), got {node!r}")
    return int(node)


@dataclass(frozen=True, eq=False)
class Sampled:
    """Forces sampled at times, linearly interpolated between the samples.

    Parameters
    ----------
    t : ndarray (n,)  [s]   strictly increasing, n >= 2
    values : ndarray (n, n_driven)  [N]
    nodes : tuple of int   driven nodes, 1-based (0: a free base), one per column
    source : str   file name, for messages
    """

    t: Array
    values: Array
    nodes: tuple[int, ...]
    source: str = "<memory>"

    def __post_init__(self) -> None:
        t = np.asarray(self.t, float)
        vals = np.asarray(self.values, float)
        if vals.ndim == 1:
            vals = vals[:, None]
        nodes = tuple(_node(n, self.source) for n in self.nodes)
        if t.ndim != 1 or t.size < 2:
            raise InputError(f"{self.source}: column 't' needs >= 2 samples, got {t.size}")
        if not np.all(np.isfinite(t)) or np.any(np.diff(t) <= 0):
            i = int(np.flatnonzero(~np.isfinite(t[1:]) | (np.diff(t) <= 0))[0]) + 1
            raise InputError(f"{self.source}: column 't' must be finite and strictly increasing "
                             f"(sample {i + 1}: t={t[i]!r} after {t[i - 1]!r})")
        if vals.shape != (t.size, len(nodes)):
            raise InputError(f"{self.source}: values must have shape {(t.size, len(nodes))}, "
                             f"got {vals.shape}")
        if len(set(nodes)) != len(nodes):
            raise InputError(f"{self.source}: a node appears in two columns: {nodes}")
        bad = ~np.isfinite(vals)
        if bad.any():
            r, c = np.argwhere(bad)[0]
            raise InputError(f"{self.source}: column 'force[{nodes[c]}]' row {r + 1}: "
                             f"not finite ({vals[r, c]!r})")
        for name, val in (("t", t), ("values", vals)):
            val.setflags(write=False)
            object.__setattr__(self, name, val)
        object.__setattr__(self, "nodes", nodes)

    @property
    def t_span(self) -> tuple[float, float]:
        """(first, last) sample time [s]: the load is defined only there."""
        return float(self.t[0]), float(self.t[-1])

    @property
    def resolution(self) -> float:
        """Shortest sample interval [s]."""
        return float(np.min(np.diff(self.t)))

    def forces(self, t: ArrayLike) -> Array:
        """Linearly interpolated forces (n, n_driven) [N] at times ``t`` [s]."""
        t = np.atleast_1d(np.asarray(t, float))
        out = np.zeros((t.size, len(self.nodes)))
        for c in range(len(self.nodes)):
            out[:, c] = np.interp(t, self.t, self.values[:, c])
        return out


@dataclass(frozen=True)
class Sine:
    """``f = amp sin(2 pi freq t + phase)`` on one node.

    Parameters
    ----------
    node : int   1-based (0: a free base)
    amp : float  [N]
    freq : float  [Hz]   > 0
    phase : float  [rad]
    """

    node: int
    amp: float
    freq: float
    phase: float = 0.0

    def __post_init__(self) -> None:
        w = "sine"
        object.__setattr__(self, "node", _node(self.node, w))
        object.__setattr__(self, "amp", number(w, "amp", self.amp))
        object.__setattr__(self, "freq", number(w, "freq", self.freq, positive=True))
        object.__setattr__(self, "phase", number(w, "phase", self.phase))

    @property
    def nodes(self) -> tuple[int, ...]:
        return (self.node,)

    @property
    def t_span(self) -> None:
        return None

    @property
    def resolution(self) -> float:
        """A quarter period [s]."""
        return 0.25 / self.freq

    def forces(self, t: ArrayLike) -> Array:
        t = np.atleast_1d(np.asarray(t, float))
        return (self.amp * np.sin(2 * np.pi * self.freq * t + self.phase))[:, None]


@dataclass(frozen=True)
class Sweep:
    """Linear chirp ``f = amp sin(2 pi (f0 t + (f1 - f0) t^2 / (2 T)))`` for ``0 <= t <= T``.

    Zero outside ``[0, T]``.

    Parameters
    ----------
    node : int
    amp : float  [N]
    f0, f1 : float  [Hz]   start and end frequencies, > 0
    duration : float  [s]   ``T``
    """

    node: int
    amp: float
    f0: float
    f1: float
    duration: float

    def __post_init__(self) -> None:
        w = "sweep"
        object.__setattr__(self, "node", _node(self.node, w))
        object.__setattr__(self, "amp", number(w, "amp", self.amp))
        for name in ("f0", "f1", "duration"):
            object.__setattr__(self, name, number(w, name, getattr(self, name), positive=True))

    @property
    def nodes(self) -> tuple[int, ...]:
        return (self.node,)

    @property
    def t_span(self) -> None:
        return None

    @property
    def resolution(self) -> float:
        """A quarter period of the highest frequency [s]."""
        return 0.25 / max(self.f0, self.f1)

    def forces(self, t: ArrayLike) -> Array:
        t = np.atleast_1d(np.asarray(t, float))
        phase = 2 * np.pi * (self.f0 * t + (self.f1 - self.f0) * t**2 / (2 * self.duration))
        on = (t >= 0) & (t <= self.duration)
        return np.where(on, self.amp * np.sin(phase), 0.0)[:, None]


@dataclass(frozen=True)
class Impulse:
    """Half-sine pulse of impulse ``area``: ``f = pi area / (2 width) sin(pi (t - t0) / width)``.

    On ``t0 <= t <= t0 + width``, zero elsewhere; ``int f dt = area``.

    Parameters
    ----------
    node : int
    area : float  [N s]
    t0 : float  [s]   >= 0
    width : float  [s]   > 0; resolve it with at least a few steps
    """

    node: int
    area: float
    t0: float
    width: float

    def __post_init__(self) -> None:
        w = "impulse"
        object.__setattr__(self, "node", _node(self.node, w))
        object.__setattr__(self, "area", number(w, "area", self.area))
        object.__setattr__(self, "t0", number(w, "t0", self.t0, nonnegative=True))
        object.__setattr__(self, "width", number(w, "width", self.width, positive=True))

    @property
    def nodes(self) -> tuple[int, ...]:
        return (self.node,)

    @property
    def t_span(self) -> None:
        return None

    @property
    def resolution(self) -> float:
        """A quarter of the pulse width [s]."""
        return 0.25 * self.width

    def forces(self, t: ArrayLike) -> Array:
        t = np.atleast_1d(np.asarray(t, float))
        s = (t - self.t0) / self.width
        on = (s >= 0) & (s <= 1)
        peak = np.pi * self.area / (2 * self.width)
        return np.where(on, peak * np.sin(np.pi * np.clip(s, 0, 1)), 0.0)[:, None]


def random_load(node: int, rms: float, fmax: float, duration: float, seed: int) -> Sampled:
    """Band-limited random force: Gaussian samples every ``1 / (2 fmax)`` s, linearly interpolated.

    Parameters
    ----------
    node : int
    rms : float  [N]   standard deviation of the samples
    fmax : float  [Hz]   the samples' Nyquist frequency
    duration : float  [s]   samples cover ``[0, duration]``
    seed : int   seed of ``numpy.random.default_rng``: the same seed, the same history

    Returns
    -------
    Sampled
    """
    w = "random"
    node = _node(node, w)
    rms = number(w, "rms", rms, nonnegative=True)
    fmax = number(w, "fmax", fmax, positive=True)
    duration = number(w, "duration", duration, positive=True)
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)):
        raise InputError(f"random: seed must be an integer, got {seed!r}")
    dt = 0.5 / fmax
    n_f = duration / dt + 1.0
    from joints.limits import check_memory

    # the samples, and the step's forces the simulation interpolates from them (~4 copies)
    check_memory(32.0 * n_f, f"random: fmax={fmax:g} Hz over {duration:g} s ({n_f:.3g} "
                 f"samples)", "lower fmax or the duration")
    n = int(math.ceil(duration / dt - 1e-9)) + 1
    t = np.arange(n, dtype=float) * dt
    values = rms * np.random.default_rng(int(seed)).standard_normal(n)
    return Sampled(t, values[:, None], (node,), source=f"random(seed={seed})")


@dataclass(frozen=True)
class Combined:
    """The sum of several loads (on the same or on other nodes)."""

    parts: tuple[Load, ...] = field(default_factory=tuple)

    def __post_init__(self) -> None:
        for p in self.parts:
            if not isinstance(p, Load):
                raise InputError(f"combined load: {p!r} is not a load")
        object.__setattr__(self, "parts", tuple(self.parts))

    @property
    def nodes(self) -> tuple[int, ...]:
        return tuple(sorted({n for p in self.parts for n in p.nodes}))

    @property
    def t_span(self) -> tuple[float, float] | None:
        spans = [p.t_span for p in self.parts if p.t_span is not None]
        if not spans:
            return None
        return max(s[0] for s in spans), min(s[1] for s in spans)

    @property
    def resolution(self) -> float:
        return min((p.resolution for p in self.parts), default=math.inf)

    def forces(self, t: ArrayLike) -> Array:
        t = np.atleast_1d(np.asarray(t, float))
        nodes = self.nodes
        out = np.zeros((t.size, len(nodes)))
        col = {n: i for i, n in enumerate(nodes)}
        for p in self.parts:
            f = p.forces(t)
            for c, n in enumerate(p.nodes):
                out[:, col[n]] += f[:, c]
        return out


# -- files and spec strings -----------------------------------------------------------------
_RECORD_COLUMNS = ("x", "v", "a")


def _column_node(name: str, prefix: str) -> int | None:
    if name.startswith(f"{prefix}[") and name.endswith("]"):
        inner = name[len(prefix) + 1:-1]
        if inner.isdigit():
            return int(inner)
    return None


def load_forces_csv(path: str | os.PathLike[str]) -> Sampled:
    """Read a FORCES.csv: a ``t`` column and ``force[i]`` columns (1-based nodes; ``force[0]``
    is a free base, which the simulation refuses for a fixed base).

    Lines starting with ``#`` are comments.  Columns ``x[i]``, ``v[i]``, ``a[i]`` (a boom
    record) are ignored; any other column is an error.

    Raises
    ------
    InputError
        Naming the file, the column and the row.
    """
    from joints.io.files import read_text_file
    from joints.limits import memory_budget

    p = Path(path)
    # parsed row by row in Python: about 20 times the text in memory
    text = read_text_file(p, "forces file", max_bytes=memory_budget() // 20)
    lines = [(i + 1, ln.strip()) for i, ln in enumerate(text.splitlines())]
    lines = [(i, ln) for i, ln in lines if ln and not ln.startswith("#")]
    if not lines:
        raise InputError(f"{p}: no header line")
    header = [h.strip().strip('"').strip() for h in lines[0][1].split(",")]
    trailing = len(header) > 1 and not header[-1]
    if trailing:  # a header ending in a comma (a spreadsheet's export)
        header = header[:-1]
    if "force" in header and not any(_column_node(h, "force") is not None for h in header):
        # a single-joint record: its force drives node 1
        header = ["force[1]" if h == "force" else h for h in header]
        _ignored = {"x", "v", "a"}
    else:
        _ignored = set()
    if "t" not in header:
        raise InputError(f"{p}: no column 't' (columns: {', '.join(header)})")
    if len(set(header)) != len(header):
        raise InputError(f"{p}: a column name appears twice: {', '.join(header)}")
    force_cols: list[tuple[int, int]] = []
    for c, name in enumerate(header):
        if name == "t":
            continue
        node = _column_node(name, "force")
        if node is not None:
            force_cols.append((c, node))
        elif name in _ignored:
            continue
        elif not any(_column_node(name, k) is not None for k in _RECORD_COLUMNS):
            raise InputError(f"{p}: unknown column {name!r} (expected 't' and 'force[i]')")
    if not force_cols:
        raise InputError(f"{p}: no 'force[i]' column")
    rows = []
    for lineno, ln in lines[1:]:
        cells = ln.split("#", 1)[0].split(",")
        if trailing and len(cells) == len(header) + 1 and not cells[-1].strip():
            cells = cells[:-1]
        if len(cells) != len(header):
            raise InputError(f"{p}: line {lineno}: {len(cells)} values for {len(header)} columns")
        row = []
        for c in [header.index("t")] + [c for c, _ in force_cols]:
            try:
                val = float(cells[c])
            except ValueError:
                raise InputError(f"{p}: line {lineno}: column {header[c]!r}: not a number "
                                 f"{cells[c].strip()!r}") from None
            if not math.isfinite(val):
                raise InputError(f"{p}: line {lineno}: column {header[c]!r}: not finite "
                                 f"{cells[c].strip()!r}")
            row.append(val)
        rows.append(row)
    if len(rows) < 2:
        raise InputError(f"{p}: needs >= 2 rows of samples, got {len(rows)}")
    data = np.array(rows)
    return Sampled(data[:, 0], data[:, 1:], tuple(n for _, n in force_cols), source=str(p))


_SPEC_KEYS = {
    "sine": ({"node", "amp", "freq"}, {"phase"}),
    "sweep": ({"node", "amp", "f0", "f1"}, {"duration"}),
    "impulse": ({"node", "area", "t0", "width"}, set()),
    "random": ({"node", "rms", "fmax", "seed"}, {"duration"}),
}


def parse(spec: str, t_end: float | None = None) -> Load:
    """A load from a spec string (see the module docstring).

    Parameters
    ----------
    spec : str   e.g. ``"sine:node=3,amp=10,freq=5"``
    t_end : float, optional  [s]   default duration of ``sweep`` and ``random``

    Raises
    ------
    InputError
        Naming the spec and the bad or missing key.
    """
    kind, _, rest = spec.partition(":")
    kind = kind.strip()
    if kind not in _SPEC_KEYS:
        raise InputError(f"excitation {spec!r}: unknown kind {kind!r} "
                         f"(known: {', '.join(_SPEC_KEYS)})")
    vals: dict[str, str] = {}
    for item in filter(None, (s.strip() for s in rest.split(","))):
        key, eq, val = item.partition("=")
        if not eq:
            raise InputError(f"excitation {spec!r}: expected key=value, got {item!r}")
        vals[key.strip()] = val.strip()
    required, optional = _SPEC_KEYS[kind]
    missing = required - set(vals)
    if missing:
        raise InputError(f"excitation {spec!r}: missing {', '.join(sorted(missing))}")
    unknown = set(vals) - required - optional
    if unknown:
        raise InputError(f"excitation {spec!r}: unknown key(s) {', '.join(sorted(unknown))}")
    nums: dict[str, float] = {}
    for key, val in vals.items():
        try:
            nums[key] = float(val)
        except ValueError:
            raise InputError(f"excitation {spec!r}: {key} must be a number, got {val!r}") from None
        if not math.isfinite(nums[key]):
            raise InputError(f"excitation {spec!r}: {key} must be finite, got {val!r}")
    for key in ("node", "seed"):
        if key in nums:
            if key == "seed" and not 0 <= nums[key] < 2**63:
                raise InputError(f"excitation {spec!r}: seed must be an integer 0 .. 2^63 - 1, "
                                 f"got {vals[key]!r}")
            if nums[key] != int(nums[key]):
                raise InputError(f"excitation {spec!r}: {key} must be an integer, got {vals[key]!r}")
            nums[key] = int(nums[key])
    if kind in ("sweep", "random") and "duration" not in nums:
        if t_end is None:
            raise InputError(f"excitation {spec!r}: give duration (or the simulated time)")
        nums["duration"] = t_end
    node = int(nums.pop("node"))
    if kind == "sine":
        return Sine(node, nums["amp"], nums["freq"], nums.get("phase", 0.0))
    if kind == "sweep":
        return Sweep(node, nums["amp"], nums["f0"], nums["f1"], nums["duration"])
    if kind == "impulse":
        return Impulse(node, nums["area"], nums["t0"], nums["width"])
    return random_load(node, nums["rms"], nums["fmax"], nums["duration"], int(nums["seed"]))


def combine(loads: Sequence[Load]) -> Load | None:
    """One load from several (None for none, the load itself for one)."""
    loads = list(loads)
    if not loads:
        return None
    if len(loads) == 1:
        return loads[0]
    return Combined(tuple(loads))


@dataclass(frozen=True, eq=False)
class Feedback:
    """Forces that depend on the state: ``f = law(t, x, v)`` at every RK4 stage.

    A controller acting on the boom, an actuator with its own law: the integrator evaluates
    ``law`` at each of the four stages of every step, with the stage's time and node motion,
    so the closed loop is integrated by the same RK4 as the boom (a monolithic reference for a
    co-simulation of the same loop).

    Parameters
    ----------
    nodes : tuple of int   1-based nodes that carry the forces (0: a free base)
    law : callable ``(t [s], x (N,) [m], v (N,) [m/s]) -> forces (len(nodes),) [N]``
    resolution : float  [s]   shortest feature of the forces in time (bounds the step;
        default none)
    """

    nodes: tuple[int, ...]
    law: Callable[[float, Array, Array], ArrayLike]
    resolution: float = math.inf

    def __post_init__(self) -> None:
        w = "feedback"
        if not self.nodes:
            raise InputError(f"{w}: nodes must name at least one node")
        object.__setattr__(self, "nodes", tuple(_node(n, w) for n in self.nodes))
        if not callable(self.law):
            raise InputError(f"{w}: law must be callable (t, x, v) -> forces, got {self.law!r}")
        if not (isinstance(self.resolution, (int, float)) and self.resolution > 0):
            raise InputError(f"{w}: resolution must be > 0 s, got {self.resolution!r}")
        object.__setattr__(self, "resolution", float(self.resolution))

    @property
    def t_span(self) -> tuple[float, float] | None:
        return None

    def forces(self, t: ArrayLike) -> Array:
        """Not defined without the state: the integrator calls :meth:`at` at every stage."""
        raise TypeError("feedback: the forces depend on the state; use at(t, x, v)")

    def at(self, t: float, x: Array, v: Array) -> Array:
        """Forces [N] on ``nodes`` at time ``t`` and node motion ``x``, ``v``."""
        f = np.asarray(self.law(t, x, v), float).reshape(-1)
        if f.shape != (len(self.nodes),) or not np.all(np.isfinite(f)):
            raise InputError(f"feedback: law must return {len(self.nodes)} finite forces at "
                             f"t = {t:g} s, got {f!r}")
        return f
