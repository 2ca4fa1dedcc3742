"""The points of a sweep: the product of its axes, times its Monte Carlo draws.

The last axis varies fastest (as nested loops in file order).  With Monte Carlo, every
grid point takes the same draws (common random numbers: differences between points are
not blurred by different draws), made once from the seed before any work is handed out,
so the table does not depend on the scheduler or on the number of workers.

Examples
--------
>>> from structure.sweep.spec import Axis
>>> [p for p in grid_points((Axis("a", (1.0, 2.0)), Axis("b", ("x", "y"))))]
[{'a': 1.0, 'b': 'x'}, {'a': 1.0, 'b': 'y'}, {'a': 2.0, 'b': 'x'}, {'a': 2.0, 'b': 'y'}]
"""

from __future__ import annotations

import itertools
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from structure.boom import Boom
from structure.sweep.fields import set_field
from structure.sweep.spec import Axis, SweepSpec, set_option
from structure.uncertainty.draws import draw
from structure.uncertainty.params import BoomParameters, boom_parameters, with_parameters


@dataclass(frozen=True)
class Task:
    """One evaluation: grid point ``point`` (0-based) and draw ``sample`` (None: no draw)."""

    point: int
    sample: int | None
    values: tuple[tuple[str, Any], ...]


def grid_points(axes: Sequence[Axis]) -> list[dict[str, Any]]:
    """Every combination of the axes' values, the last axis fastest."""
    names = [a.name for a in axes]
    return [dict(zip(names, combo, strict=True))
            for combo in itertools.product(*(a.values for a in axes))]


def tasks(spec: SweepSpec) -> list[Task]:
    """The evaluations of a sweep, in table order (point, then sample)."""
    out = []
    for i, pt in enumerate(grid_points(spec.axes)):
        vals = tuple(pt.items())
        if spec.samples:
            out += [Task(i, s, vals) for s in range(spec.samples)]
        else:
            out.append(Task(i, None, vals))
    return out


def draws(spec: SweepSpec) -> tuple[BoomParameters, NDArray[np.float64] | None]:
    """The boom's uncertain parameters and the sweep's draws ``(samples, p)`` (None: no
    Monte Carlo)."""
    params = boom_parameters(spec.boom)
    if not spec.samples:
        return params, None
    return params, draw(params.values, params.cov, spec.samples, spec.seed)


def point_boom(boom: Boom, params: BoomParameters, values: Mapping[str, Any],
               theta: NDArray[np.float64] | None) -> Boom:
    """The boom of one evaluation: the draw's joint parameters, then the swept fields."""
    b = boom if theta is None else with_parameters(boom, params, theta)
    for name, v in values.items():
        if not name.startswith("analysis."):
            b = set_field(b, name, v)
    return b


def point_options(options: Mapping[str, Any], values: Mapping[str, Any]) -> dict[str, Any]:
    """The analysis options of one evaluation (``analysis.NAME`` values set)."""
    out = dict(options)
    for name, v in values.items():
        if name.startswith("analysis."):
            out = set_option(out, name.removeprefix("analysis."), v)
    return out
