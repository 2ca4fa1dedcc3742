"""Read, validate and write measured records: CSV, NPZ, MATLAB ``.mat``; read UFF 58.

File layout (docs/record.md): one column per channel, named

* single joint rig: ``t, force, x, v, a`` -- ``t`` and ``force`` are required, and at least
  one motion channel (``x``, ``v`` or ``a``); absent motion channels are derived later by
  :func:`joints.measure.channels.complete`;
* boom: ``t``, then ``force[i], x[i], v[i], a[i]`` for nodes ``i = 1..N`` (1 next to the base),
  and optionally ``link_force[j]`` (the response CSV of ``forcestate simulate``).  ``x_i`` is
  accepted for ``x[i]`` (MATLAB names cannot hold brackets), and NPZ / MAT files may instead
  hold one 2-D array per channel, shaped ``(n_samples, N)``.  A node without a ``force[i]``
  column carries no external force (its column is zero, ``meta["forced_nodes"]`` lists the
  others); a motion channel is given for every node or for none.

CSV: the first line that is not a comment (``#``) or blank is the header of column names;
data rows follow, comma separated, comment lines allowed anywhere.  NPZ: arrays with the same
names (loaded with ``allow_pickle=False``: no code runs on load).  MAT (v4 to v7, via
``scipy.io.loadmat``): variables with the same names, column or row vectors.  Other names
are ignored (listed in ``meta["ignored_columns"]``).  UFF (``.uff``, ``.unv``, read only):
one dataset 58 / 58b time response per channel, mapped by :mod:`joints.io.uff` (channel from the
data type, node from the response node, dataset 164 units applied).

Every problem raises :class:`~joints.errors.InputError` naming the file, the column, the row
(the 1-based data row; for CSV also the line number of the file) and the bad value: a file that
does not exist, an unknown extension, an empty file, a missing or duplicate column, a
non-numeric cell, NaN or inf, columns of unequal length, time not strictly increasing, fewer
than :data:`MIN_SAMPLES` samples.

Speed: the CSV body is parsed in one call of numpy's C reader (``np.loadtxt`` on the open
file; a Python parser only runs after a failure, to name the bad cell); NPZ is ``np.load``.
``benchmarks/bench_recordio.py`` measures both: for 10^6 rows x 5 columns at 17 digits,
``load_record`` took 1.03-1.17 x the time of a bare ``np.loadtxt`` (1.06-1.64 s, shared cores),
which beat reading the whole body with ``np.fromstring`` (1.3-1.6 x slower) and
``np.genfromtxt`` (4.2-5.4 x slower) in numpy 2.4; for 10^7 samples from NPZ, 1.2-2.4 x a bare
``np.load`` (0.5-0.6 s), a fraction of one derivative of the same record.

Examples
--------
>>> import numpy as np, tempfile, pathlib
>>> from joints.io.record import Record
>>> t = np.arange(8) * 1e-3
>>> rec = Record(t=t, force=np.sin(t), x=np.cos(t))
>>> path = pathlib.Path(tempfile.mkdtemp()) / "rig.csv"
>>> save_record(rec, path)
>>> back = load_record(path)
>>> bool(np.array_equal(back.x, rec.x)), back.v is None
(True, True)
"""

from __future__ import annotations

import json
import math
import os
import re
import warnings
import zipfile
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from joints.errors import InputError
from joints.io import uff
from joints.io.files import atomic_open
from joints.io.record import BOOM_CHANNELS, CHANNELS, BoomRecord, Record

Array = NDArray[np.float64]

#: The fewest samples a record may have: the shortest derivative stencil of
#: :mod:`joints.measure.channels` (Savitzky-Golay, polynomial order 4) spans 5 samples.
MIN_SAMPLES = 5
SUFFIXES = (".csv", ".npz", ".mat")  # written and read
HDF5_SUFFIXES = (".h5", ".hdf5")   # optional extra forcestate[hdf5]
TDMS_SUFFIXES = (".tdms",)          # optional extra forcestate[tdms]
READ_SUFFIXES = (*SUFFIXES, *HDF5_SUFFIXES, *TDMS_SUFFIXES, *uff.SUFFIXES)
MOTION = ("x", "v", "a")
UNITS = {"t": "s", "force": "N", "x": "m", "v": "m/s", "a": "m/s^2", "link_force": "N"}

_INDEXED = re.compile(r"^(force|x|v|a|link_force)(?:\[\s*(\d+)\s*\]|_(\d+))$")
_META_PREFIX = "# meta:"


@dataclass(frozen=True)
class _Table:
    """The raw columns of one file, before they become a record.

    ``where(row)`` tells where 0-based data row ``row`` is in the file, for messages.
    """

    path: str
    fmt: str
    columns: dict[str, Array]
    where: Callable[[int], str]
    meta: dict[str, Any] = field(default_factory=dict)


# ----------------------------------------------------------------------------- reading


def load_record(path: str | os.PathLike[str], *, fs: float | None = None,
                columns: dict[str, str] | None = None) -> Record:
    """Load and validate a single-joint record (``t, force, x, v, a``).

    Parameters
    ----------
    path : path-like
        ``.csv``, ``.npz``, ``.mat``, ``.h5`` / ``.hdf5`` (extra ``forcestate[hdf5]``),
        ``.tdms`` (extra ``forcestate[tdms]``) or ``.uff`` / ``.unv`` (UFF 58) file.
    fs : float, optional  [Hz]   sample rate of a file without a ``t`` column:
        ``t = i / fs`` from 0
    columns : dict, optional   record name -> the file's column name (``{"force": "F1"}``)

    Returns
    -------
    Record
        ``t`` [s], ``force`` [N], and those of ``x`` [m], ``v`` [m/s], ``a`` [m/s^2] the file
        holds (the others None); ``source`` is the path, ``meta`` holds ``format``,
        ``columns``, ``ignored_columns`` and any notes stored by :func:`save_record`.

    Raises
    ------
    InputError
        Naming the file, column, row and value (see the module docstring).
    """
    table = _read_table(path, boom=False, fs=fs, columns=columns)
    cols = table.columns
    if "force" not in cols and any(_INDEXED.match(n) for n in cols):
        raise InputError(f"{table.path}: missing column 'force'; the columns "
                         f"{_names(cols)} look like a boom record (with identify: --boom "
                         f"BOOM.toml --link J maps one link of it)")
    _require(table, ("t", "force"))
    motion = [c for c in MOTION if c in cols]
    if not motion:
        raise InputError(f"{table.path}: needs at least one motion column of 'x', 'v', 'a'; "
                         f"found {_names(cols)}")
    used = ("t", "force", *motion)
    for name in used:
        if cols[name].ndim != 1:
            raise InputError(f"{table.path}: column {name!r} must be a vector, got shape "
                             f"{cols[name].shape}")
    _validate(table, used)
    meta = {**table.meta, "format": table.fmt, "columns": list(used),
            "ignored_columns": [n for n in cols if n not in used]}
    return Record(t=cols["t"], force=cols["force"], source=table.path, meta=meta,
                  **{c: cols.get(c) for c in CHANNELS if c != "force"})


def load_boom_record(path: str | os.PathLike[str], *, fs: float | None = None,
                     columns: dict[str, str] | None = None) -> BoomRecord:
    """Load and validate a boom record (``t``, then ``force[i], x[i], v[i], a[i]``).

    Also reads the response CSV of ``forcestate simulate`` (``t, x[i], v[i], link_force[j]``).

    Parameters
    ----------
    path : path-like
        ``.csv``, ``.npz``, ``.mat``, or ``.uff`` / ``.unv`` (UFF 58, nodes numbered as
        :mod:`joints.io.uff` says) file.
    fs, columns : optional   as for :func:`load_record`

    Returns
    -------
    BoomRecord
        Arrays ``(n_samples, N)`` [SI units], absent channels None.

    Raises
    ------
    InputError
        Naming the file, column, row and value; also for a motion channel given for some
        nodes only, or a node number below 1.
    """
    table = _read_table(path, boom=True, fs=fs, columns=columns)
    cols = table.columns
    _require(table, ("t",))
    # (channel, node) -> column name; node None for a whole 2-D array
    found: dict[str, dict[int, str]] = {c: {} for c in BOOM_CHANNELS}
    whole: dict[str, str] = {}
    for name, arr in cols.items():
        m = _INDEXED.match(name)
        if m:
            node = int(m.group(2) or m.group(3))
            if node < 1:
                raise InputError(f"{table.path}: column {name!r}: nodes are numbered from 1")
            chan = m.group(1)
            if node in found[chan]:
                raise InputError(f"{table.path}: columns {found[chan][node]!r} and {name!r} "
                                 f"are both {chan}[{node}]")
            if arr.ndim != 1:
                raise InputError(f"{table.path}: column {name!r} must be a vector, got shape "
                                 f"{arr.shape}")
            found[chan][node] = name
        elif name in BOOM_CHANNELS:
            whole[name] = name
    for chan in whole:
        if found[chan]:
            raise InputError(f"{table.path}: channel {chan!r} is given both as one array "
                             f"{chan!r} and as columns {sorted(found[chan].values())}")
    n_t = cols["t"].shape[0]
    n_nodes = max([max(f) for f in found.values() if f]
                  + [_as_matrix(table, c, n_t).shape[1] for c in whole], default=0)
    if not any(found[c] or c in whole for c in MOTION):
        raise InputError(f"{table.path}: needs motion columns x[i], v[i] or a[i]; "
                         f"found {_names(cols)}")
    used = ["t"]
    arrays: dict[str, Array | None] = {}
    meta: dict[str, Any] = dict(table.meta)
    for chan in BOOM_CHANNELS:
        if chan in whole:
            mat = _as_matrix(table, chan, n_t)
            if mat.shape[1] != n_nodes:
                raise InputError(f"{table.path}: channel {chan!r} has {mat.shape[1]} nodes, "
                                 f"the record has {n_nodes}")
            table.columns[chan] = mat
            used.append(chan)
            arrays[chan] = mat
            continue
        nodes = found[chan]
        if not nodes:
            arrays[chan] = None
            continue
        missing = [i for i in range(1, n_nodes + 1) if i not in nodes]
        if missing and chan != "force":
            raise InputError(
                f"{table.path}: column {chan}[{missing[0]}] is missing while "
                f"{', '.join(sorted(nodes.values(), key=_node_key))} are present; give "
                f"{chan} for every node 1..{n_nodes} or for none")
        names = [nodes[i] for i in sorted(nodes)]
        used.extend(names)
        arrays[chan] = None  # filled after validation
        if chan == "force":
            meta["forced_nodes"] = sorted(nodes)
    _validate(table, used)
    for chan in BOOM_CHANNELS:
        if chan in whole or not found[chan]:
            continue
        mat = np.zeros((n_t, n_nodes))
        for i, name in found[chan].items():
            mat[:, i - 1] = table.columns[name]
        arrays[chan] = mat
    meta.update(format=table.fmt, columns=used,
                ignored_columns=[n for n in cols if n not in used])
    return BoomRecord(t=cols["t"], source=table.path, meta=meta, **arrays)


def _node_key(name: str) -> int:
    m = _INDEXED.match(name)
    return int(m.group(2) or m.group(3)) if m else 0


def _names(cols: dict[str, Any]) -> str:
    shown = list(cols)[:12]
    more = f", ... ({len(cols)} in all)" if len(cols) > 12 else ""
    return ("[" + ", ".join(repr(n) for n in shown) + more + "]") if cols else "no columns"


def _require(table: _Table, names: tuple[str, ...]) -> None:
    for name in names:
        if name not in table.columns:
            raise InputError(f"{table.path}: missing column {name!r}; found "
                             f"{_names(table.columns)}")


def _as_matrix(table: _Table, name: str, n_t: int) -> Array:
    """A whole-channel array as ``(n_samples, N)``; MATLAB users may store it transposed."""
    arr = table.columns[name]
    if arr.ndim == 1:
        arr = arr[:, None]
    if arr.ndim != 2:
        raise InputError(f"{table.path}: channel {name!r} must be 2-D (n_samples, n_nodes), "
                         f"got shape {arr.shape}")
    if arr.shape[0] != n_t and arr.shape[1] == n_t:
        arr = arr.T
    return arr


def _validate(table: _Table, used: list[str] | tuple[str, ...]) -> None:
    """Equal lengths, enough samples, finite values, strictly increasing time."""
    cols, path = table.columns, table.path
    n = cols["t"].shape[0]
    for name in used:
        m = cols[name].shape[0]
        if m != n:
            raise InputError(f"{path}: column {name!r} has {m} rows, column 't' has {n}")
    if n < MIN_SAMPLES:
        raise InputError(f"{path}: only {n} sample{'s' if n != 1 else ''}; a record needs "
                         f"at least {MIN_SAMPLES}")
    for name in used:
        arr = cols[name]
        finite = np.isfinite(arr)
        if not finite.all():
            row = int(np.flatnonzero(~finite.reshape(n, -1).all(axis=1))[0])
            if arr.ndim == 1:
                what, bad = f"column {name!r}", arr[row]
            else:
                node = int(np.flatnonzero(~finite[row])[0])
                what, bad = f"column {name!r} (node {node + 1})", arr[row, node]
            raise InputError(f"{path}: {what}, {table.where(row)}: value {bad} is not finite")
        # sums of squares (fits, RMS) must stay finite: refuse values whose squares overflow
        limit = math.sqrt(np.finfo(np.float64).max / max(arr.size, 1))
        peak = float(np.max(np.abs(arr))) if arr.size else 0.0
        if peak > limit:
            raise InputError(f"{path}: column {name!r} holds |value| up to {peak:.3g}; its "
                             f"squares overflow (limit {limit:.3g} for {arr.size} values): "
                             f"rescale the channel to SI units")
    t = cols["t"]
    increasing = t[1:] > t[:-1]  # no float temporary: this runs on every load
    if not increasing.all():
        i = int(np.flatnonzero(~increasing)[0]) + 1
        raise InputError(f"{path}: column 't' is not strictly increasing at {table.where(i)}: "
                         f"t = {float(t[i])!r} follows t = {float(t[i - 1])!r}")


def _read_table(path: str | os.PathLike[str], *, boom: bool, fs: float | None = None,
                columns: dict[str, str] | None = None) -> _Table:
    """The columns of a file, renamed by ``columns``, with ``t`` made from ``fs``."""
    table = _read_raw(path, boom=boom)
    if columns:
        table = _rename(table, columns)
    if fs is not None:
        if not (isinstance(fs, (int, float)) and math.isfinite(fs) and fs > 0):
            raise InputError(f"--fs must be a sample rate > 0 Hz, got {fs!r}")
        if "t" in table.columns:
            raise InputError(f"{table.path}: has a time column 't'; --fs is for a file "
                             f"without one (drop --fs, or map another column to t)")
        if not table.columns:
            raise InputError(f"{table.path}: no columns")
        n = next(iter(table.columns.values())).shape[0]
        cols = {"t": np.arange(n) / float(fs), **table.columns}
        table = _Table(table.path, table.fmt, cols, table.where, table.meta)
    return table


def _rename(table: _Table, columns: dict[str, str]) -> _Table:
    """Columns renamed: ``columns`` maps the record's name to the file's."""
    cols = dict(table.columns)
    renamed: dict[str, Array] = {}
    for name, src in columns.items():
        if src not in cols:
            raise InputError(f"{table.path}: --columns {name}={src}: the file has no column "
                             f"{src!r}; found {_names(table.columns)}")
        renamed[name] = cols.pop(src)
    clash = sorted(set(renamed) & set(cols))
    if clash:
        raise InputError(f"{table.path}: --columns maps onto {clash[0]!r}, which the file "
                         f"also has")
    return _Table(table.path, table.fmt, {**renamed, **cols}, table.where, table.meta)


def parse_columns(text: str | None) -> dict[str, str] | None:
    """``"force=F1,x=disp"`` -> ``{"force": "F1", "x": "disp"}`` (the ``--columns`` option).

    Raises
    ------
    InputError
        For an item that is not NAME=COLUMN, or a name given twice.
    """
    if text is None:
        return None
    out: dict[str, str] = {}
    for item in (s.strip() for s in text.split(",")):
        if not item:
            continue
        name, eq, src = (x.strip() for x in item.partition("="))
        if not eq or not name or not src:
            raise InputError(f"--columns: expected NAME=COLUMN (e.g. force=F1,x=disp), "
                             f"got {item!r}")
        if not _is_channel_name(name):
            raise InputError(f"--columns: {name!r} is not a record channel (t, force, x, v, "
                             f"a, or force[i], x[i], ... for a boom)")
        if name in out:
            raise InputError(f"--columns: {name!r} is given twice")
        out[name] = src
    if not out:
        raise InputError(f"--columns: nothing to map in {text!r}")
    return out


def _read_raw(path: str | os.PathLike[str], *, boom: bool) -> _Table:
    """The columns of a file; ``boom`` only matters to UFF, whose names come from nodes."""
    from joints.io.files import check_input_file
    from joints.limits import memory_budget

    p = Path(path)
    suffix = p.suffix.lower()
    if suffix not in READ_SUFFIXES:
        if not p.exists():
            raise InputError(f"{p}: no such file")
        raise InputError(f"{p}: unknown extension {p.suffix!r}; a record is one of "
                         f"{', '.join(READ_SUFFIXES)}")
    # a parsed CSV takes about as much memory as its text; a binary file about its size
    check_input_file(p, "record", max_bytes=memory_budget())
    if suffix == ".csv":
        return _read_csv(p)
    if suffix == ".npz":
        return _read_npz(p)
    if suffix == ".mat":
        return _read_mat(p)
    if suffix in HDF5_SUFFIXES:
        return _read_hdf5(p)
    if suffix in TDMS_SUFFIXES:
        return _read_tdms(p)
    columns, meta = uff.read_columns(p, boom=boom)
    return _Table(str(p), "uff", columns, lambda row: f"sample {row + 1}", meta)


def _optional(module: str, extra: str, p: Path) -> Any:
    import importlib

    try:
        return importlib.import_module(module)
    except ImportError:
        raise InputError(f"{p}: reading {p.suffix} files needs the optional extra "
                         f"'forcestate[{extra}]' (pip install 'forcestate[{extra}]', which "
                         f"installs {module.split('.')[0]})") from None


def _read_hdf5(p: Path) -> _Table:
    """Every numeric dataset of the file (in any group) is a column named by its own name."""
    h5py = _optional("h5py", "hdf5", p)
    items: list[tuple[str, Any]] = []
    meta: dict[str, Any] = {}
    try:
        with h5py.File(p, "r") as fh:
            def visit(name: str, obj: Any) -> None:
                if isinstance(obj, h5py.Dataset):
                    key = name.rsplit("/", 1)[-1]
                    if key == "__meta__":
                        raw = obj[()]
                        meta.update(_parse_meta(raw.decode() if isinstance(raw, bytes)
                                                else str(raw)))
                        return
                    if obj.dtype.kind not in "biufc":
                        if _is_channel_name(key):
                            raise InputError(f"{p}: dataset {name!r} is not numeric "
                                             f"(type {obj.dtype})")
                        return
                    if any(k == key for k, _ in items):
                        raise InputError(f"{p}: two datasets are named {key!r}")
                    items.append((key, obj[()]))
            fh.visititems(visit)
    except InputError:
        raise
    except (OSError, ValueError, KeyError) as exc:
        raise InputError(f"{p}: not a readable HDF5 file ({exc})") from None
    if not items:
        raise InputError(f"{p}: empty file (no numeric datasets)")
    return _Table(str(p), "hdf5", _collect(str(p), items), lambda row: f"row {row + 1}", meta)


def _read_tdms(p: Path) -> _Table:
    """Every channel of every group is a column named by the channel; a waveform's time axis
    (``wf_increment``) gives ``t`` when no channel is named ``t``."""
    nptdms = _optional("nptdms", "tdms", p)
    items: list[tuple[str, Any]] = []
    increment = None
    try:
        tdms = nptdms.TdmsFile.read(p)
        for group in tdms.groups():
            for ch in group.channels():
                if any(k == ch.name for k, _ in items):
                    raise InputError(f"{p}: two channels are named {ch.name!r}")
                items.append((ch.name, ch[:]))
                inc = ch.properties.get("wf_increment")
                if inc is not None and increment is None:
                    increment = float(inc)
    except InputError:
        raise
    except (OSError, ValueError, KeyError, IndexError, EOFError) as exc:
        raise InputError(f"{p}: not a readable TDMS file ({exc})") from None
    if not items:
        raise InputError(f"{p}: empty file (no channels)")
    cols = _collect(str(p), items)
    if "t" not in cols and increment is not None and increment > 0 and cols:
        n = next(iter(cols.values())).shape[0]
        cols = {"t": np.arange(n, dtype=float) * increment, **cols}
    return _Table(str(p), "tdms", cols, lambda row: f"sample {row + 1}", {})


def _is_skipped(line: str) -> bool:
    s = line.strip()
    return not s or s.startswith("#")


def _read_csv(p: Path) -> _Table:
    meta: dict[str, Any] = {}
    with open(p, "rb") as raw:
        head = raw.read(1 << 16)
    if b"\x00" in head:
        raise InputError(f"{p}: holds NUL bytes; a CSV record is text")
    try:
        head.decode("utf-8")
    except UnicodeDecodeError as exc:
        if exc.start < len(head) - 4:  # not merely a character cut at the end of the block
            raise InputError(f"{p}: is not UTF-8 text (byte {exc.start})") from None
    with open(p, encoding="utf-8-sig") as fh:
        header_line = 0
        header = None
        for header_line, line in enumerate(fh, start=1):  # noqa: B007 - used after the loop
            if line.startswith(_META_PREFIX):
                meta = _parse_meta(line[len(_META_PREFIX):])
            if not _is_skipped(line):
                header = line
                break
        if header is None:
            raise InputError(f"{p}: empty file (no header line of column names)")
        names = [s.strip().strip('"').strip("'").strip() for s in header.rstrip("\n").split(",")]
        # a header ending in a comma (a spreadsheet's export) has an empty last name: dropped
        trailing = len(names) > 1 and not names[-1]
        if trailing:
            names = names[:-1]
        for j, name in enumerate(names, start=1):
            if not name:
                raise InputError(f"{p}: line {header_line}: header column {j} has no name")
        if all(_is_number(name) for name in names):
            raise InputError(f"{p}: line {header_line} holds numbers, not column names; the "
                             f"first line that is not a comment must be the header "
                             f"(t,force,x,v,a)")
        seen: dict[str, int] = {}
        for j, name in enumerate(names, start=1):
            if name in seen:
                raise InputError(f"{p}: line {header_line}: duplicate column {name!r} "
                                 f"(header columns {seen[name]} and {j})")
            seen[name] = j
        try:
            with warnings.catch_warnings():
                # an empty body is reported below, with the file name
                warnings.simplefilter("ignore", UserWarning)
                data = np.loadtxt(fh, delimiter=",", comments="#", ndmin=2, dtype=np.float64,
                                  usecols=range(len(names)) if trailing else None)
        except ValueError as exc:
            _diagnose_csv(p, names, header_line, trailing)
            raise InputError(f"{p}: cannot read the data rows: {exc}") from None
    if data.shape[0] == 0:
        raise InputError(f"{p}: no data rows after the header (line {header_line})")
    if data.shape[1] != len(names):
        _diagnose_csv(p, names, header_line, trailing)
        raise InputError(f"{p}: rows have {data.shape[1]} cells, the header (line "
                         f"{header_line}) names {len(names)} columns")
    # columns as contiguous arrays: every later step works along time
    columns = {name: np.ascontiguousarray(data[:, j]) for j, name in enumerate(names)}

    def where(row: int) -> str:
        return f"row {row + 1} (line {_csv_line_of_row(p, header_line, row)})"

    return _Table(str(p), "csv", columns, where, meta)


def _is_number(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


def _parse_meta(text: str) -> dict[str, Any]:
    try:
        meta = json.loads(text)
    except json.JSONDecodeError:
        return {}
    return meta if isinstance(meta, dict) else {}


def _data_lines(p: Path, header_line: int):
    """(line number, text) of every data line after the header."""
    with open(p, encoding="utf-8-sig") as fh:
        for lineno, line in enumerate(fh, start=1):
            if lineno > header_line and not _is_skipped(line):
                yield lineno, line


def _csv_line_of_row(p: Path, header_line: int, row: int) -> int:
    # only called to word an error, so a second pass over the file is fine
    for i, (lineno, _) in enumerate(_data_lines(p, header_line)):
        if i == row:
            return lineno
    return -1


def _diagnose_csv(p: Path, names: list[str], header_line: int, trailing: bool = False) -> None:
    """Find the first bad cell and raise an error naming its line and column."""
    for lineno, line in _data_lines(p, header_line):
        cells = line.split("#", 1)[0].rstrip("\r\n").split(",")
        if trailing and len(cells) == len(names) + 1 and not cells[-1].strip():
            cells = cells[:-1]
        if len(cells) != len(names):
            raise InputError(f"{p}: line {lineno}: {len(cells)} cells, the header (line "
                             f"{header_line}) names {len(names)} columns")
        for name, cell in zip(names, cells, strict=True):
            try:
                float(cell)
            except ValueError:
                raise InputError(f"{p}: line {lineno}, column {name!r}: cannot read "
                                 f"{cell.strip()!r} as a number") from None


def _numeric(path: str, name: str, value: Any) -> Array | None:
    """A numeric array of a channel variable; None for something that is not one."""
    arr = np.asarray(value)
    if arr.dtype.kind in "biuf":
        arr = arr.astype(np.float64, copy=False)
    elif arr.dtype.kind == "c":
        raise InputError(f"{path}: column {name!r} is complex; a record holds real values")
    else:
        return None
    if arr.ndim == 2 and 1 in arr.shape:
        arr = arr.reshape(-1)  # MATLAB column or row vector
    if arr.ndim == 0:
        arr = arr.reshape(1)
    return arr


def _is_channel_name(name: str) -> bool:
    return name == "t" or name in BOOM_CHANNELS or bool(_INDEXED.match(name))


def _collect(path: str, items: list[tuple[str, Any]]) -> dict[str, Array]:
    columns: dict[str, Array] = {}
    for name, value in items:
        arr = _numeric(path, name, value)
        if arr is None:
            if _is_channel_name(name):
                dtype = getattr(value, "dtype", type(value).__name__)
                raise InputError(f"{path}: column {name!r} is not numeric (type {dtype})")
            continue  # other variables of a MATLAB workspace are not ours to judge
        columns[name] = arr
    return columns


def _read_npz(p: Path) -> _Table:
    fh = open(p, "rb")  # noqa: SIM115 - closed below on every path
    try:
        npz = np.load(fh, allow_pickle=False)
    except (zipfile.BadZipFile, OSError, ValueError, EOFError) as exc:
        fh.close()
        raise InputError(f"{p}: not a readable NPZ file ({exc})") from None
    if not isinstance(npz, np.lib.npyio.NpzFile):
        fh.close()
        raise InputError(f"{p}: holds a single array, not named columns (use np.savez)")
    meta: dict[str, Any] = {}
    items = []
    with fh, npz:
        if not npz.files:
            raise InputError(f"{p}: empty file (no arrays)")
        for name in npz.files:
            try:
                value = npz[name]
            except ValueError:
                raise InputError(f"{p}: column {name!r} holds Python objects, which are not "
                                 f"loaded (no pickle)") from None
            if name == "__meta__":
                meta = _parse_meta(str(value))
                continue
            items.append((name, value))
    return _Table(str(p), "npz", _collect(str(p), items), lambda row: f"row {row + 1}", meta)


def _read_mat(p: Path) -> _Table:
    import scipy.io

    try:
        mat = scipy.io.loadmat(p, squeeze_me=False)
    except NotImplementedError:
        raise InputError(f"{p}: MATLAB v7.3 (HDF5) files are not read; save with "
                         f"save(..., '-v7')") from None
    except (ValueError, OSError, TypeError, scipy.io.matlab.MatReadError) as exc:
        raise InputError(f"{p}: not a readable MATLAB file ({exc})") from None
    meta: dict[str, Any] = {}
    items = []
    for name, value in mat.items():
        if name.startswith("__"):
            continue
        if name == "meta" and np.asarray(value).dtype.kind == "U":
            meta = _parse_meta("".join(np.asarray(value).ravel().tolist()))
            continue
        items.append((name, value))
    if not items:
        raise InputError(f"{p}: empty file (no variables)")
    return _Table(str(p), "mat", _collect(str(p), items), lambda row: f"row {row + 1}", meta)


# ----------------------------------------------------------------------------- writing


def save_record(record: Record | BoomRecord, path: str | os.PathLike[str]) -> None:
    """Write a record atomically, at full precision, as CSV, NPZ or MAT (by extension).

    CSV columns are written with 17 significant digits (every float64 reads back exactly), the
    record's ``meta`` as a ``# meta: {...}`` comment line.  NPZ is uncompressed (fast to load)
    with ``meta`` as the JSON string ``__meta__``.  MAT holds column vectors ``t, force, x, v,
    a`` (a boom: one ``(n_samples, N)`` matrix per channel) and ``meta`` as a JSON string.

    Parameters
    ----------
    record : Record or BoomRecord
    path : path-like
        ``.csv``, ``.npz`` or ``.mat``.
    """
    p = Path(path)
    suffix = p.suffix.lower()
    if suffix in uff.SUFFIXES:
        raise InputError(f"{p}: UFF records are read, not written (a UFF file keeps 6 digits "
                         f"of the time axis); save as one of {', '.join(SUFFIXES)}")
    if suffix not in SUFFIXES:
        raise InputError(f"{p}: unknown extension {p.suffix!r}; a record is one of "
                         f"{', '.join(SUFFIXES)}")
    if not isinstance(record, (Record, BoomRecord)):
        raise InputError(f"record: expected a Record or a BoomRecord, got "
                         f"{type(record).__name__}")
    meta_json = json.dumps(record.meta, default=str, allow_nan=True)
    if suffix == ".mat":
        _save_mat(record, p, meta_json)
        return
    columns = _columns_of(record)
    if suffix == ".npz":
        with atomic_open(p, "wb") as fh:
            # numpy's stub lets ** fill its allow_pickle flag, so it rejects a dict of arrays
            np.savez(fh, __meta__=np.array(meta_json), **columns)  # type: ignore[arg-type]
        return
    names = list(columns)
    units = ", ".join(f"{n} [{_unit(n)}]" for n in names[:6])
    data = np.column_stack([columns[n] for n in names])
    with atomic_open(p, "w") as fh:
        fh.write(f"# forcestate record; units: {units}{', ...' if len(names) > 6 else ''}\n")
        fh.write(f"{_META_PREFIX} {meta_json}\n")
        fh.write(",".join(names) + "\n")
        np.savetxt(fh, data, delimiter=",", fmt="%.17g")


def _unit(name: str) -> str:
    m = _INDEXED.match(name)
    return UNITS[m.group(1) if m else name]


def _columns_of(record: Record | BoomRecord) -> dict[str, Array]:
    cols: dict[str, Array] = {"t": record.t}
    if isinstance(record, Record):
        for c in CHANNELS:
            if getattr(record, c) is not None:
                cols[c] = getattr(record, c)
        return cols
    for i in range(1, record.n_nodes + 1):
        for c in ("force", "x", "v", "a"):
            arr = getattr(record, c)
            if arr is not None:
                cols[f"{c}[{i}]"] = arr[:, i - 1]
    if record.link_force is not None:
        for j in range(1, record.n_nodes + 1):
            cols[f"link_force[{j}]"] = record.link_force[:, j - 1]
    return cols


def _save_mat(record: Record | BoomRecord, p: Path, meta_json: str) -> None:
    import scipy.io

    names = ("t", *(CHANNELS if isinstance(record, Record) else BOOM_CHANNELS))
    mdict: dict[str, Any] = {"meta": meta_json}
    for name in names:
        arr = getattr(record, name)
        if arr is not None:
            mdict[name] = arr[:, None] if arr.ndim == 1 else arr
    with atomic_open(p, "wb") as fh:
        scipy.io.savemat(fh, mdict, do_compression=False, oned_as="column")
