"""A sweep's results: the tidy table, the failures, the summary, and figures of the swept outputs.

``results.csv`` has one row per evaluation and output: ``point`` (0-based grid point),
``sample`` (the Monte Carlo draw, only with draws), one column per swept parameter,
``output`` and ``value`` (full precision).  ``results.parquet`` holds the same table when
pyarrow is installed.  ``failures.csv``: ``point``, (``sample``), ``parameters`` (the swept
values as ``name=value; ...``), ``message``.  Everything is written into a temporary
folder beside the output folder, which replaces it only when complete: an interrupted
sweep leaves no partial output.
"""

from __future__ import annotations

import csv
import io
import math
import os
import re
import shutil
import tempfile
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import numpy as np

from joints.io.files import write_json, write_text
from structure.sweep.run import Outcome
from structure.sweep.spec import SweepSpec

#: figures of at most this many outputs
MAX_FIGURES = 12


def _fmt(v: Any) -> str:
    return repr(float(v)) if isinstance(v, (int, float)) else str(v)


def table_rows(spec: SweepSpec, outcomes: Sequence[Outcome]) -> tuple[list[str], list[list[Any]]]:
    """Header and rows of the tidy table."""
    mc = spec.samples > 0
    header = ["point"] + (["sample"] if mc else []) + spec.parameter_names + ["output", "value"]
    rows = []
    for o in outcomes:
        if o.outputs is None:
            continue
        vals = dict(o.task.values)
        lead = [o.task.point] + ([o.task.sample] if mc else []) + [vals[n] for n in spec.parameter_names]
        for name, v in o.outputs.items():
            rows.append(lead + [name, v])
    return header, rows


def _csv(header: list[str], rows: list[list[Any]]) -> str:
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(header)
    for r in rows:
        w.writerow([_fmt(x) if isinstance(x, float) else x for x in r])
    return buf.getvalue()


def _parquet(header: list[str], rows: list[list[Any]], path: Path) -> bool:
    try:
        import pyarrow as pa
        import pyarrow.parquet as pq
    except ImportError:
        return False
    cols = {h: [r[i] for r in rows] for i, h in enumerate(header)}
    pq.write_table(pa.table(cols), str(path))
    return True


def failure_rows(spec: SweepSpec, outcomes: Sequence[Outcome]) -> tuple[list[str], list[list[Any]]]:
    """Header and rows of ``failures.csv``."""
    mc = spec.samples > 0
    header = ["point"] + (["sample"] if mc else []) + ["parameters", "message"]
    rows = []
    for o in outcomes:
        if o.outputs is not None:
            continue
        params = "; ".join(f"{n}={_fmt(v)}" for n, v in o.task.values)
        rows.append([o.task.point] + ([o.task.sample] if mc else []) + [params, o.message])
    return header, rows


def _succeeded(outcomes: Sequence[Outcome]) -> list[tuple[dict[str, Any], dict[str, float]]]:
    """(swept values, outputs) of the evaluations that succeeded."""
    return [(dict(o.task.values), o.outputs) for o in outcomes if o.outputs is not None]


def _slug(name: str) -> str:
    return re.sub(r"[^A-Za-z0-9]+", "_", name).strip("_")


#: units of the outputs and swept fields by the last part of their names
_UNITS = {"frequency": "Hz", "peak_frequency": "Hz", "damping_ratio": "-", "x0": "m", "k": "N/m",
          "c": "N s/m", "peak": "m", "rms": "m", "peak_amplitude": "m", "offload": "-",
          "g": "m/s^2", "mass": "kg", "base_mass": "kg", "amp": "N", "freq": "Hz",
          "t_end": "s", "force": "N"}


def axis_label(name: str) -> str:
    """An output's or a swept field's name with its unit, as ``mode[1].frequency [Hz]``.

    A link parameter (``link[j].TYPE.PARAM``) takes its law's unit from the registry; a
    name whose unit is not known is returned as it is.
    """
    parts = name.split(".")
    unit = None
    if name.startswith("link[") and len(parts) == 3 and parts[1] == "force":
        unit = "N"
    elif name.startswith("link[") and len(parts) == 3:
        from joints.laws.base import TERM_TYPES

        cls = TERM_TYPES.get(parts[1])
        unit = cls.UNITS.get(parts[2]) if cls is not None else _UNITS.get(parts[2])
    if unit is None:
        unit = _UNITS.get(parts[-1])
    return f"{name} [{unit}]" if unit else name


def _figures(spec: SweepSpec, outcomes: Sequence[Outcome], out: Path) -> list[str]:
    """Each output over the first swept parameter (a line per value of the second); with
    draws the median and the 5-95 % band; without axes the histogram of the draws."""
    from matplotlib.figure import Figure

    from joints.plots.maps import save_png

    good = _succeeded(outcomes)
    if not good:
        return []
    names = list(dict.fromkeys(k for _, out in good for k in out))[:MAX_FIGURES]
    axes = spec.axes
    numeric = [a for a in axes if all(isinstance(v, float) for v in a.values)]
    x_ax = numeric[0] if numeric else (axes[0] if axes else None)
    others = [a for a in axes if a is not x_ax]
    group = others[0] if others else None
    files = []
    for name in names:
        fig = Figure(figsize=(6.4, 4.0), layout="constrained")
        ax = fig.add_subplot()
        if x_ax is None:
            vals = np.array([out[name] for _, out in good if name in out], float)
            vals = vals[np.isfinite(vals)]
            ax.hist(vals, bins=max(10, min(60, vals.size // 20)), color="tab:blue", alpha=0.7)
            for q, ls in ((0.05, ":"), (0.5, "-"), (0.95, ":")):
                if vals.size:
                    ax.axvline(np.quantile(vals, q), color="k", linestyle=ls, linewidth=1.0)
            ax.set_xlabel(axis_label(name))
            ax.set_ylabel("draws")
            ax.set_title(f"{name}: {vals.size} draws (lines: 5, 50, 95 %)")
        else:
            gvals = group.values if group is not None else (None,)
            for gi, gv in enumerate(gvals):
                sel = [(vals, out) for vals, out in good if name in out
                       and (group is None or vals[group.name] == gv)]
                xs = list(x_ax.values)
                per = [[out[name] for vals, out in sel if vals[x_ax.name] == xv] for xv in xs]
                pos = np.arange(len(xs)) if x_ax not in numeric else np.array(xs, float)
                col = f"C{gi % 10}"
                lab = None if group is None else f"{group.name} = {_fmt(gv)}"
                if spec.samples:
                    ok = [i for i, p in enumerate(per) if p]
                    band = np.array([np.nanquantile(np.asarray(per[i], float), [0.05, 0.5, 0.95])
                                     for i in ok])
                    if len(ok):
                        ax.fill_between(pos[ok], band[:, 0], band[:, 2], color=col, alpha=0.25,
                                        linewidth=0, label="5-95 %" if lab is None else f"{lab}, 5-95 %")
                        ax.plot(pos[ok], band[:, 1], "o-", color=col, markersize=3,
                                label="median" if lab is None else f"{lab}, median")
                else:
                    ok = [i for i, p in enumerate(per) if p]
                    ax.plot(pos[ok], [per[i][0] for i in ok], "o-", color=col, markersize=3,
                            label=lab)
            if x_ax not in numeric:
                ax.set_xticks(np.arange(len(x_ax.values)), [str(v) for v in x_ax.values])
            ax.set_xlabel(axis_label(x_ax.name))
            ax.set_ylabel(axis_label(name))
            ax.set_title(f"{name} over {x_ax.name}" + (f" ({spec.samples} draws per point)"
                                                      if spec.samples else ""))
            if group is not None or spec.samples:
                ax.legend(fontsize=7)
        ax.grid(True, linewidth=0.3, alpha=0.5)
        fname = f"sweep_{_slug(name)}.png"
        save_png(fig, out / fname, dpi=90)
        files.append(fname)
    return files


def summarise(spec: SweepSpec, outcomes: Sequence[Outcome]) -> dict[str, Any]:
    """Per output over all evaluations: mean and the 5, 50, 95 % quantiles, and counts."""
    good = _succeeded(outcomes)
    names = list(dict.fromkeys(k for _, out in good for k in out))
    stats: dict[str, Any] = {}
    for name in names:
        v = np.array([out[name] for _, out in good if name in out], float)
        v = v[np.isfinite(v)]
        if v.size:
            q = np.quantile(v, [0.05, 0.5, 0.95])
            stats[name] = {"n": int(v.size), "mean": float(v.mean()), "q05": float(q[0]),
                           "q50": float(q[1]), "q95": float(q[2])}
    return {"analysis": spec.analysis, "options": _jsonable(spec.options),
            "parameters": {a.name: list(a.values) for a in spec.axes},
            "monte_carlo": {"samples": spec.samples, "seed": spec.seed} if spec.samples else None,
            "points": spec.n_points, "evaluations": len(outcomes),
            "failed": sum(o.outputs is None for o in outcomes), "outputs": stats}


def _jsonable(d: Any) -> Any:
    if isinstance(d, dict):
        return {k: _jsonable(v) for k, v in d.items()}
    if isinstance(d, float) and not math.isfinite(d):
        return None
    return d


@contextmanager
def staged(target: str | os.PathLike[str]) -> Iterator[Path]:
    """A temporary folder beside ``target`` that replaces it on success; removed otherwise."""
    t = Path(target).resolve()
    t.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{t.name}.", suffix=".part", dir=t.parent))
    try:
        yield tmp
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    old = None
    if t.exists():
        old = t.parent / f".{t.name}.{os.getpid()}.old"
        os.replace(t, old)
    os.replace(tmp, t)
    if old is not None:
        if old.is_dir():
            shutil.rmtree(old, ignore_errors=True)
        else:
            old.unlink()


def write_results(spec: SweepSpec, outcomes: Sequence[Outcome], out: Path, *,
                  figures: bool = True, extra: dict[str, Any] | None = None) -> dict[str, Any]:
    """Write results.csv (and .parquet), failures.csv, summary.json and figures into ``out``."""
    header, rows = table_rows(spec, outcomes)
    write_text(out / "results.csv", _csv(header, rows))
    files = ["results.csv"]
    if _parquet(header, rows, out / "results.parquet"):
        files.append("results.parquet")
    fh, frows = failure_rows(spec, outcomes)
    write_text(out / "failures.csv", _csv(fh, frows))
    files.append("failures.csv")
    summary = summarise(spec, outcomes)
    summary["rows"] = len(rows)
    summary.update(extra or {})
    if figures:
        summary["figures"] = _figures(spec, outcomes, out)
        files += summary["figures"]
    summary["files"] = files + ["summary.json"]
    write_json(out / "summary.json", summary)
    return summary
