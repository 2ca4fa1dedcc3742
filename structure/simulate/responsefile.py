"""The response CSV (docs/response-files.md): ``t``, ``x[i]``, ``v[i]``, ``link_force[j]``.

Columns, in this order: ``t``; ``x[0]``, ``v[0]`` for a free base only; ``x[1]..x[N]``;
``v[1]..v[N]``; ``link_force[1]..link_force[N]``.  Numbers at full precision (``%.17g``) so
that a file round-trips exactly.  Written atomically: the file is whole or absent.

Examples
--------
>>> import numpy as np, tempfile, os
>>> from structure.simulate.integrate import Response
>>> r = Response(np.array([0.0, 0.1]), np.array([[1e-3], [2e-3]]), np.array([[0.0], [0.5]]),
...              np.array([[10.0], [20.0]]), None, None, None, True, "ok", "reference", 0.1,
...              "orbit", 1)
>>> path = os.path.join(tempfile.mkdtemp(), "r.csv")
>>> write_response(path, r)
>>> Path(path).read_text().splitlines()[0]
't,x[1],v[1],link_force[1]'
>>> read_response(path)["link_force[1]"].tolist()
[10.0, 20.0]
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from joints.errors import InputError
from joints.io.files import atomic_open
from structure.simulate import csvtext

if TYPE_CHECKING:
    from structure.simulate.integrate import Response


def columns(n_nodes: int, free_base: bool = False) -> list[str]:
    """Column names of a response of ``n_nodes`` nodes."""
    nodes = range(1, n_nodes + 1)
    base = ["x[0]", "v[0]"] if free_base else []
    return (["t"] + base + [f"x[{i}]" for i in nodes] + [f"v[{i}]" for i in nodes]
            + [f"link_force[{j}]" for j in nodes])


def write_response(path: str | os.PathLike[str], response: Response) -> None:
    """Write a response as CSV, atomically."""
    r = response
    free = r.base_x is not None
    parts = [r.t[:, None]]
    if free:
        bx, bv = r.base()
        parts += [bx[:, None], bv[:, None]]
    parts += [r.x, r.v, r.link_force]
    data = np.hstack(parts)
    with atomic_open(path, "wb") as fh:
        fh.write((",".join(columns(r.n_nodes, free)) + "\n").encode("ascii"))
        csvtext.write_rows(fh, data)


def read_response(path: str | os.PathLike[str]) -> dict[str, NDArray[np.float64]]:
    """Read a response CSV into ``{column: values}``; ``#`` lines are comments.

    Raises
    ------
    InputError
        Naming the file and the line when it is not a response CSV.
    """
    from joints.io.files import read_text_file
    from joints.limits import memory_budget

    p = Path(path)
    text = read_text_file(p, "response file", max_bytes=memory_budget() // 20)
    lines = [ln for ln in text.splitlines() if ln.strip() and not ln.startswith("#")]
    if not lines:
        raise InputError(f"{p}: empty response file")
    header = [h.strip() for h in lines[0].split(",")]
    if "t" not in header:
        raise InputError(f"{p}: no column 't'")
    rows = []
    for i, ln in enumerate(lines[1:], start=2):
        cells = ln.split(",")
        if len(cells) != len(header):
            raise InputError(f"{p}: data line {i}: {len(cells)} values for {len(header)} columns")
        try:
            rows.append([float(c) for c in cells])
        except ValueError as exc:
            raise InputError(f"{p}: data line {i}: non-numeric entry ({exc})") from None
    data = np.array(rows, float).reshape(-1, len(header))
    return {name: data[:, i].copy() for i, name in enumerate(header)}
