"""The sweep file (TOML): read and validate, before any work is done.

::

    [sweep]
    boom = "boom.toml"            # relative to this file
    state = "earth"               # where the analysis takes one (default orbit)
    seed = 1                      # of the Monte Carlo draws (required with [sweep.monte_carlo])

    [sweep.analysis]              # the analysis and its options (structure.sweep.analyses)
    name = "modes"                # modes | earth-orbit | simulate | frf
    n_modes = 3

    [[sweep.parameter]]           # a grid axis; the grid is the product of the axes
    name = "gravity.offload"      # a boom field (structure.sweep.fields) or analysis.NAME
    values = [0.0, 0.5, 1.0]      # or range = [start, stop, count] (count points, ends included)

    [sweep.monte_carlo]           # optional: the joints' parameters drawn from their covariance
    samples = 1000

TOML cannot give ``sweep.analysis`` both a string and a table, so the analysis is named
either inside the options table (``name``, as above) or as ``analysis = "modes"`` in
[sweep] with the options in ``[sweep.options]``.  Every error names the file and the entry
and the bad value.
"""

from __future__ import annotations

import math
import os
import tomllib
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from joints.errors import InputError
from structure.boom import Boom
from structure.boomfile import load_boom
from structure.sweep.analyses import ANALYSES, OPTIONS, check_options
from structure.sweep.fields import check_field

SWEEP_KEYS = {"boom", "analysis", "options", "state", "seed", "parameter", "monte_carlo"}
PARAM_KEYS = {"name", "values", "range"}
MC_KEYS = {"samples"}
#: a sweep beyond this many evaluations is refused as a likely typo in a range count
MAX_TASKS = 10_000_000


@dataclass(frozen=True)
class Axis:
    """One swept parameter: its name and its values (numbers, or strings for options)."""

    name: str
    values: tuple[Any, ...]


@dataclass(frozen=True, eq=False)
class SweepSpec:
    """A validated sweep file.

    Parameters
    ----------
    source : str   the sweep file
    boom_path : Path   the boom file
    boom : Boom   loaded and validated
    analysis : str   one of :data:`structure.sweep.analyses.ANALYSES`
    options : dict   the analysis options (``state`` included)
    axes : tuple of Axis   the grid's axes, in file order
    samples : int   Monte Carlo draws per grid point (0: none)
    seed : int or None
    """

    source: str
    boom_path: Path
    boom: Boom
    analysis: str
    options: dict[str, Any]
    axes: tuple[Axis, ...]
    samples: int
    seed: int | None

    @property
    def n_points(self) -> int:
        """Grid points (1 without axes)."""
        return int(np.prod([len(a.values) for a in self.axes])) if self.axes else 1

    @property
    def parameter_names(self) -> list[str]:
        """The swept parameters' names, in file order."""
        return [a.name for a in self.axes]


def _unknown(d: Mapping[str, Any], allowed: set[str], where: str) -> None:
    extra = sorted(set(d) - allowed)
    if extra:
        raise InputError(f"{where}: unknown key(s) {extra} (allowed: {sorted(allowed)})")


def _integer(v: Any, where: str, name: str, minimum: int) -> int:
    if isinstance(v, bool) or not isinstance(v, int) or v < minimum:
        raise InputError(f"{where}: {name} must be an integer >= {minimum}, got {v!r}")
    return int(v)


def _axis(d: Any, i: int, where: str) -> Axis:
    at = f"{where}: [[sweep.parameter]] {i}"
    if not isinstance(d, Mapping):
        raise InputError(f"{at}: expected a table, got {d!r}")
    _unknown(d, PARAM_KEYS, at)
    name = d.get("name")
    if not isinstance(name, str) or not name:
        raise InputError(f"{at}: missing 'name' (a boom field or analysis.NAME)")
    at = f"{where}: parameter {name!r}"
    if ("values" in d) == ("range" in d):
        raise InputError(f"{at}: give exactly one of 'values' (a list) or 'range' = [start, stop, count]")
    if "values" in d:
        vals = d["values"]
        if not isinstance(vals, list):
            raise InputError(f"{at}: values must be a list, got {vals!r}")
        if not vals:
            raise InputError(f"{at}: values is empty (the grid would have no points)")
        for v in vals:
            ok = isinstance(v, str) or (isinstance(v, (int, float)) and not isinstance(v, bool)
                                        and math.isfinite(v))
            if not ok:
                raise InputError(f"{at}: values must be finite numbers or strings, got {v!r}")
        values = tuple(float(v) if isinstance(v, (int, float)) else v for v in vals)
    else:
        rng = d["range"]
        if not (isinstance(rng, list) and len(rng) == 3):
            raise InputError(f"{at}: range must be [start, stop, count], got {rng!r}")
        start, stop, count = rng
        for nm, v in (("start", start), ("stop", stop)):
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                raise InputError(f"{at}: range {nm} must be a finite number, got {v!r}")
        if isinstance(count, bool) or not isinstance(count, int):
            raise InputError(f"{at}: range count must be an integer, got {count!r}")
        if count < 1:
            raise InputError(f"{at}: range count must be >= 1, got {count} (the grid would "
                             "have no points)")
        values = tuple(float(v) for v in np.linspace(start, stop, count))
    if len(set(values)) != len(values):
        raise InputError(f"{at}: values repeat ({list(values)})")
    return Axis(name, values)


def _options(analysis: str, base: Mapping[str, Any], axes: tuple[Axis, ...], boom: Boom,
             where: str) -> None:
    """Check the boom fields, and the analysis options at every value they take."""
    for ax in axes:
        if ax.name.startswith("analysis."):
            key = ax.name.removeprefix("analysis.")
            top = key.split(".")[0]
            if top not in OPTIONS[analysis]:
                raise InputError(f"{where}: unknown parameter {ax.name!r}: {top!r} is not an "
                                 f"option of analysis {analysis!r} (known: "
                                 f"{', '.join(sorted(OPTIONS[analysis]))})")
            if "." in key and (top != "excitation" or not isinstance(base.get("excitation"), Mapping)):
                raise InputError(f"{where}: parameter {ax.name!r}: only a key of an excitation "
                                 "table (analysis.excitation.KEY) can be swept inside an option")
            for v in ax.values:
                check_options(analysis, set_option(base, key, v), boom, f"{where}: {ax.name} = {v!r}")
        else:
            check_field(boom, ax.name, where)
            bad = [v for v in ax.values if isinstance(v, str)]
            if bad:
                raise InputError(f"{where}: parameter {ax.name!r} takes numbers, got {bad[0]!r}")


def set_option(opts: Mapping[str, Any], key: str, value: Any) -> dict[str, Any]:
    """A copy of the options with ``key`` (``"t_end"``, ``"excitation.amp"``) set."""
    out = dict(opts)
    if "." in key:
        top, sub = key.split(".", 1)
        inner = dict(out.get(top, {}))
        inner[sub] = value
        out[top] = inner
    else:
        out[key] = value
    return out


def spec_from_dict(d: Mapping[str, Any], where: str, base_dir: str | os.PathLike[str]) -> SweepSpec:
    """Validate a parsed sweep file; ``where`` names it in errors."""
    _unknown(d, {"sweep"}, where)
    sw = d.get("sweep")
    if not isinstance(sw, Mapping):
        raise InputError(f"{where}: missing table [sweep]")
    _unknown(sw, SWEEP_KEYS, f"{where}: [sweep]")
    rel = sw.get("boom")
    if not isinstance(rel, str) or not rel:
        raise InputError(f"{where}: [sweep]: missing 'boom' (the boom file, relative to this file)")
    boom_path = Path(base_dir) / rel
    try:
        boom = load_boom(boom_path)
    except InputError as exc:
        raise InputError(f"{where}: [sweep]: boom {rel!r} does not load: {exc}") from None
    # TOML cannot hold both ``analysis = "modes"`` and a table [sweep.analysis]: the analysis
    # is named either by the string (options then in [sweep.options]) or by 'name' inside
    # the [sweep.analysis] table of options
    analysis = sw.get("analysis")
    opts: dict[str, Any] = {}
    if isinstance(analysis, Mapping):
        if "options" in sw:
            raise InputError(f"{where}: give the options in [sweep.analysis] or in "
                             "[sweep.options], not both")
        raw_opts = {k: v for k, v in analysis.items() if k != "name"}
        analysis = analysis.get("name")
        if analysis is None:
            raise InputError(f"{where}: [sweep.analysis]: missing 'name' "
                             f"({' | '.join(ANALYSES)})")
    else:
        raw_opts = sw.get("options", {})
        if not isinstance(raw_opts, Mapping):
            raise InputError(f"{where}: [sweep.options] must be a table, got {raw_opts!r}")
    if analysis not in ANALYSES:
        raise InputError(f"{where}: [sweep]: analysis must be one of {', '.join(ANALYSES)}, "
                         f"got {analysis!r}")
    opts.update(raw_opts)
    if "state" in sw:
        if analysis == "earth-orbit":
            raise InputError(f"{where}: [sweep]: analysis 'earth-orbit' takes both states; "
                             "remove 'state'")
        opts.setdefault("state", sw["state"])
    check_options(analysis, opts, boom, f"{where}: [sweep.options]")
    params = sw.get("parameter", [])
    if not isinstance(params, list):
        raise InputError(f"{where}: [[sweep.parameter]] must be an array of tables")
    axes = tuple(_axis(p, i, where) for i, p in enumerate(params, start=1))
    names = [a.name for a in axes]
    dup = sorted({n for n in names if names.count(n) > 1})
    if dup:
        raise InputError(f"{where}: parameter {dup[0]!r} is swept twice")
    _options(analysis, opts, axes, boom, where)
    samples = 0
    mc = sw.get("monte_carlo")
    if mc is not None:
        if not isinstance(mc, Mapping):
            raise InputError(f"{where}: [sweep.monte_carlo] must be a table")
        _unknown(mc, MC_KEYS, f"{where}: [sweep.monte_carlo]")
        if "samples" not in mc:
            raise InputError(f"{where}: [sweep.monte_carlo]: missing 'samples'")
        samples = _integer(mc["samples"], f"{where}: [sweep.monte_carlo]", "samples", 1)
    seed = sw.get("seed")
    if seed is not None:
        seed = _integer(seed, f"{where}: [sweep]", "seed", 0)
    if samples and seed is None:
        raise InputError(f"{where}: [sweep]: a Monte Carlo sweep needs 'seed' (draws are seeded)")
    spec = SweepSpec(where, boom_path, boom, analysis, opts, axes, samples, seed)
    if samples:
        from structure.uncertainty.params import boom_parameters

        if boom_parameters(boom).size == 0:
            raise InputError(f"{where}: [sweep.monte_carlo]: the boom's joints carry no "
                             "uncertainty (no covariance or std in its joint files)")
    n_tasks = spec.n_points * max(samples, 1)
    if n_tasks > MAX_TASKS:
        raise InputError(f"{where}: the sweep has {n_tasks} evaluations (more than {MAX_TASKS})")
    return spec


def load_sweep(path: str | os.PathLike[str]) -> SweepSpec:
    """Load and validate a sweep file (and its boom).

    Raises
    ------
    InputError
        A missing or malformed file, an unknown parameter or option, an empty grid, ...
    """
    p = Path(path)
    try:
        raw = p.read_bytes()
    except FileNotFoundError:
        raise InputError(f"{p}: sweep file does not exist") from None
    except OSError as exc:
        raise InputError(f"{p}: cannot read sweep file ({exc.strerror})") from None
    try:
        d = tomllib.loads(raw.decode("utf-8"))
    except UnicodeDecodeError:
        raise InputError(f"{p}: sweep file is not UTF-8 text") from None
    except tomllib.TOMLDecodeError as exc:
        hint = (" -- name the analysis inside [sweep.analysis] with name = \"...\", or put "
                "its options in [sweep.options]" if "overwrite" in str(exc) else "")
        raise InputError(f"{p}: not valid TOML ({exc}){hint}") from None
    return spec_from_dict(d, str(p), p.parent)
