"""Universal File Format dataset 58 / 58b (function at nodal DOF) as record channels, via pyuff.

:mod:`joints.io.recordio` reads ``.uff`` and ``.unv`` files through :func:`read_columns`; the
datasets are parsed by ``pyuff`` (ladisk/pyuff), ASCII ``58`` and binary ``58b`` alike.  Each
dataset 58 is one channel of the record:

* function type (record 6, field 1) must be 1, time response;
* the channel comes from the ordinate specific data type (record 9, field 1), codes as in the
  SDRC dataset 58 specification (the text pyuff ships, ``pyuff.get_structure_58``):
  8 displacement -> ``x``, 11 velocity -> ``v``, 12 acceleration -> ``a``, 9 reaction force
  and 13 excitation force -> ``force``; any other code is an error;
* the node is the response node (record 6, field 6).  A rig record ignores it (each channel
  once).  A boom record sorts the distinct response nodes of the file and numbers them
  1..N in that order, so the lowest node is node 1, next to the base; nodes already
  numbered 1..N keep their numbers.  ``meta["uff_nodes"][i - 1]`` is the file's node of
  record node ``i``;
* the response direction (record 6, field 7) is kept in ``meta`` but not applied: a record
  is one axis, values are read with the sign the file gives them.  A rotation (direction
  +-4..6) is an error, as its units are radians;
* the time axis is ``t = abscissa_min + k * abscissa_inc``, ``k = 0 .. num_pts - 1``
  (record 7), evenly spaced only; every function must have the same one.  The
  specification writes minimum and increment as E13.5, so a file keeps 6 significant
  digits of them (a 5 kHz or 1 kHz rate is exact, 3 kHz is off by 1e-6 relative);
* units: dataset 58 holds no conversion factor.  The factors of a dataset 164 (units) are
  applied to the functions after it, as its specification says: value in SI = value in the
  file / factor, the length factor for ``x, v, a`` and the force factor for ``force`` (the
  exponents of these data types in the table of dataset 58, addendum A).  Without a
  dataset 164 the file is taken to be in SI (m, N, s).  Axis unit labels (record 9,
  field 6) are not interpreted.

Speed: pyuff parses ASCII values one by one in Python; 2e5 samples x 4 channels loaded in
1.2 s (58b: 0.19 s; the CSV of the same record: 0.9 s), measured once on shared cores.

Other datasets (151 header, 15/2411 nodes, ...) are ignored and listed in
``meta["uff_ignored"]``.  Datasets are counted from 1 in file order, every type included,
in messages and in ``meta``.  Writing UFF is not offered: pyuff's writer keeps only those 6
digits of the time axis, and its binary writer leaves files open.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from joints.errors import InputError

Array = NDArray[np.float64]

SUFFIXES = (".uff", ".unv")
#: ordinate specific data type of dataset 58 -> record channel
DATA_TYPES = {8: "x", 9: "force", 11: "v", 12: "a", 13: "force"}
_TYPE_NAMES = {0: "unknown", 1: "general", 2: "stress", 3: "strain", 5: "temperature",
               6: "heat flux", 8: "displacement", 9: "reaction force", 11: "velocity",
               12: "acceleration", 13: "excitation force", 15: "pressure", 16: "mass",
               17: "time", 18: "frequency", 19: "rpm", 20: "order"}
_FUNC_NAMES = {0: "general or unknown", 1: "time response", 2: "auto spectrum",
               3: "cross spectrum", 4: "frequency response function", 5: "transmissibility",
               6: "coherence", 7: "auto correlation", 8: "cross correlation",
               9: "power spectral density"}
_UNIT_FACTOR = {"x": "length", "v": "length", "a": "length", "force": "force"}


def read_columns(path: str | os.PathLike[str], *, boom: bool) -> tuple[dict[str, Array],
                                                                        dict[str, Any]]:
    """The time response functions of a UFF file as named record columns.

    Parameters
    ----------
    path : path-like
        ``.uff`` or ``.unv`` file holding datasets 58 / 58b.
    boom : bool
        Name columns ``force[i], x[i], ...`` (nodes numbered 1..N, see the module
        docstring) instead of ``force, x, v, a``.

    Returns
    -------
    columns : dict
        ``"t"`` [s] and one column per function, in SI units.
    meta : dict
        ``uff_functions`` (per column: dataset, node, direction, data type), ``uff_units``
        (the dataset 164 factors applied, or None for SI), ``uff_ignored`` (``[dataset,
        type]`` pairs) and, for a boom, ``uff_nodes``.

    Raises
    ------
    InputError
        Naming the file, the dataset and the bad value.
    """
    import pyuff

    p = str(path)
    if Path(p).stat().st_size == 0:
        raise InputError(f"{p}: empty file (no UFF datasets)")
    try:
        uff = pyuff.UFF(filename=p)
        types = [int(t) for t in uff.get_set_types()]
    except Exception as exc:  # pyuff raises bare Exception on anything it cannot parse
        raise InputError(f"{p}: not a readable UFF file ({exc})") from None
    if not types:
        raise InputError(f"{p}: not a UFF file: no dataset between '    -1' lines")
    factors = {"length": 1.0, "force": 1.0}
    units: dict[str, Any] | None = None
    functions: list[dict[str, Any]] = []
    ignored: list[list[int]] = []
    for k, typ in enumerate(types, start=1):
        if typ == 164:
            units = _units(p, k, _read_set(uff, p, k, typ))
            factors = {"length": units["length"], "force": units["force"]}
        elif typ == 58:
            functions.append(_function(uff, p, k, factors))
        else:
            ignored.append([k, typ])
    if not functions:
        raise InputError(f"{p}: no dataset 58 (function at nodal DOF); the file holds "
                         f"datasets of types {sorted({t for _, t in ignored})}")
    first = functions[0]
    for fn in functions[1:]:
        if fn["axis"] != first["axis"]:
            raise InputError(f"{p}: datasets {first['dataset']} and {fn['dataset']} have "
                             f"different time axes: {_axis(first['axis'])} and "
                             f"{_axis(fn['axis'])}")
    t0, dt, n = first["axis"]
    columns: dict[str, Array] = {"t": t0 + np.arange(n) * dt}
    meta: dict[str, Any] = {"uff_units": units, "uff_ignored": ignored}
    nodes = sorted({fn["node"] for fn in functions})
    if boom:
        meta["uff_nodes"] = nodes
    info: dict[str, dict[str, int]] = {}
    for fn in functions:
        name = fn["channel"]
        if boom:
            name = f"{name}[{nodes.index(fn['node']) + 1}]"
        if name in info:
            hint = "" if boom or len(nodes) == 1 else "; several nodes make a boom record"
            raise InputError(f"{p}: datasets {info[name]['dataset']} and {fn['dataset']} are "
                             f"both {name!r} (response nodes {info[name]['node']} and "
                             f"{fn['node']}){hint}")
        columns[name] = fn.pop("data")
        info[name] = {key: fn[key] for key in ("dataset", "node", "direction", "data_type")}
    meta["uff_functions"] = info
    return columns, meta


def _read_set(uff: Any, p: str, k: int, typ: int, header_only: bool = False) -> dict[str, Any]:
    try:
        return uff.read_sets(k - 1, header_only=header_only)
    except Exception as exc:  # pyuff's own errors are bare Exceptions
        raise InputError(f"{p}: dataset {k} (type {typ}) is garbled: pyuff cannot read its "
                         f"fixed-format records ({exc})") from None


def _units(p: str, k: int, dset: dict[str, Any]) -> dict[str, Any]:
    out: dict[str, Any] = {"dataset": k, "code": dset.get("units_code")}
    for key in ("length", "force"):
        value = float(dset.get(key, np.nan))
        if not (np.isfinite(value) and value > 0):
            raise InputError(f"{p}: dataset {k} (164, units): {key} factor {value!r} is not a "
                             f"positive number")
        out[key] = value
    return out


def _function(uff: Any, p: str, k: int, factors: dict[str, float]) -> dict[str, Any]:
    """One dataset 58 as a channel: header checked before its values are parsed."""
    head = _read_set(uff, p, k, 58, header_only=True)
    where = f"{p}: dataset {k} (58)"
    func_type = int(head["func_type"])
    if func_type != 1:
        raise InputError(f"{where}: func_type {func_type} "
                         f"({_FUNC_NAMES.get(func_type, 'not a time response')}); a record "
                         f"is read from time responses only (func_type 1)")
    code = int(head.get("ordinate_spec_data_type", 0))
    if code not in DATA_TYPES:
        known = ", ".join(f"{c} {_TYPE_NAMES[c]} -> {ch}" for c, ch in DATA_TYPES.items())
        raise InputError(f"{where}: ordinate specific data type {code} "
                         f"({_TYPE_NAMES.get(code, 'not in the specification')}) is not a "
                         f"record channel; known: {known}")
    direction = int(head.get("rsp_dir", 0))
    if abs(direction) in (4, 5, 6):
        raise InputError(f"{where}: response direction {direction} is a rotation; a record "
                         f"holds translations (direction 0 or +-1..3)")
    if int(head.get("ord_data_type", 0)) in (5, 6):
        raise InputError(f"{where}: ordinate data type {head['ord_data_type']} is complex; a "
                         f"time response is real (2 or 4)")
    if int(head.get("abscissa_spacing", 0)) != 1:
        raise InputError(f"{where}: abscissa spacing {head.get('abscissa_spacing')} (uneven); "
                         f"only evenly spaced time axes (1) are read")
    t0, dt, n = float(head["abscissa_min"]), float(head["abscissa_inc"]), int(head["num_pts"])
    if not (np.isfinite(t0) and np.isfinite(dt) and dt > 0):
        raise InputError(f"{where}: abscissa minimum {t0!r} and increment {dt!r}: the "
                         f"increment must be a positive time step [s]")
    data = np.asarray(_read_set(uff, p, k, 58)["data"])
    if np.iscomplexobj(data):
        raise InputError(f"{where}: holds complex values; a time response is real")
    if data.shape != (n,):
        raise InputError(f"{where}: holds {data.size} values, its header (num_pts) says {n}")
    channel = DATA_TYPES[code]
    return {"dataset": k, "channel": channel, "node": int(head.get("rsp_node", 0)),
            "direction": direction, "data_type": code, "axis": (t0, dt, n),
            "data": data.astype(np.float64) / factors[_UNIT_FACTOR[channel]]}


def _axis(axis: tuple[float, float, int]) -> str:
    t0, dt, n = axis
    return f"{n} samples from t = {t0!r} s every {dt!r} s"
