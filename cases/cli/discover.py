"""``forcestate discover``: find what a model is missing, add it, and show the gap shrink."""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path
from typing import TYPE_CHECKING, Any

from joints.errors import InputError

if TYPE_CHECKING:
    from joints.io.record import BoomRecord, Record

EPILOG = """\
examples:
  forcestate discover joint.json rig.csv --mass 2.0 -o report/
  forcestate discover joint.json rig.npz -o report/ --json     # mass from the joint file
  forcestate discover boom.toml boom_test.csv -o report/ --max-steps 2

MODEL is a joint file (a single joint on the rig; --mass gives the test mass, otherwise the
joint file's test_mass is used and refitted with the joint) or a boom TOML.  MEASURED is the
record driven by the force the model is simulated with (rig: t,force,x,v,a; boom: t and
force[i], x[i], v[i], a[i] per node; missing v, a are derived).

The gap is the normalised RMS error of displacement and velocity, sqrt((g_x^2 + g_v^2) / 2)
with g_x = rms(x_sim - x_meas) / rms(x_meas) (the NRMSE of x), over the record and per time
window.  Each step ranks the candidate effects (coulomb, stribeck, cubic, deadband,
quadratic_damping, quadratic_stiffness, constant, linear, maxwell) on every link's residual
force-state map,
adds the winner, refits the link and re-simulates; it stops when nothing explains the
residual better than noise.

REPORT_DIR gets report.json ({"steps": [{"effect", "link" (boom only), "params",
"gap_before", "gap_after", ...}], ...}), the updated model (joint.json, or boom.toml with
joints/link<j>.json), and figures (residual maps, ranking, overlay, gap per window)."""


#: fewest samples in one time window of the gap
MIN_WINDOW_SAMPLES = 10


def _inputs(args: argparse.Namespace, boom: Any = None) -> dict[str, Any]:
    ins: dict[str, Any] = {"model": args.model, "measured record": args.measured}
    if boom is not None:
        ins.update({f"joint file of link {j}": lk.source for j, lk in enumerate(boom.links, 1)
                    if lk.source not in ("inline", "<memory>", "rig") and Path(lk.source).exists()})
    return ins


def _owns(rel: str) -> bool:
    """The files discover writes in its report folder."""
    return (rel in ("report.json", "joint.json", "boom.toml") or rel.endswith(".png")
            or rel.startswith("joints/"))


def _progress(args: argparse.Namespace):
    if args.json or not sys.stderr.isatty():
        return None
    return lambda msg: print(f"  .. {msg}", file=sys.stderr, flush=True)


def _load(args: argparse.Namespace) -> tuple[Any, Any, Any]:
    """(boom or None, record, joint or None): a boom TOML gives the boom, a joint file the
    joint (the rig boom is built from it by :func:`structure.discover.loop.discover_joint`)."""
    from joints.io.jointfile import load_joint
    from joints.io.recordio import load_boom_record, load_record
    from joints.measure.channels import complete
    from structure.boomfile import load_boom

    if args.mass is not None:
        try:
            args.mass = float(args.mass)
        except ValueError:
            raise InputError(f"--mass must be a number > 0 kg, got {args.mass!r}") from None
        if not (math.isfinite(args.mass) and args.mass > 0):
            raise InputError(f"--mass must be a number > 0 kg, got {args.mass!r}")
    for name in ("max_steps", "windows"):
        if getattr(args, name) < (0 if name == "max_steps" else 1):
            raise InputError(f"--{name.replace('_', '-')} must be >= "
                             f"{0 if name == 'max_steps' else 1}, got {getattr(args, name)}")
    if not (math.isfinite(args.min_gap_gain) and 0.0 <= args.min_gap_gain < 1.0):
        raise InputError(f"--min-gap-gain must be within [0, 1), got {args.min_gap_gain!r}")
    from cases.cli.args import number
    from joints.io.recordio import parse_columns

    fs = number("--fs", args.fs, positive=True, unit="Hz")
    columns = parse_columns(args.columns)
    out = Path(args.output)
    if out.exists() and not out.is_dir():
        raise InputError(f"-o {out}: exists and is not a folder (REPORT_DIR is a folder)")
    from joints.io.files import check_input_file, refuse_clobber

    refuse_clobber(_inputs(args), folders={"-o": (out, _owns)})
    check_input_file(args.model, "model file")
    model = Path(args.model)
    suffix = model.suffix.lower()
    boom = joint = None
    if suffix == ".json":
        joint = load_joint(model)
        record: Record | BoomRecord = load_record(args.measured, fs=fs, columns=columns)
        if args.mass is None and joint.test_mass is None:
            raise InputError(f"{model}: the rig's test mass is unknown: give --mass M, or a joint "
                             "file with a 'test_mass'")
    elif suffix == ".toml":
        if args.mass is not None:
            raise InputError("--mass is for a joint file on the rig; a boom TOML has its masses")
        boom = load_boom(model)
        record = load_boom_record(args.measured, fs=fs, columns=columns)
        refuse_clobber(_inputs(args, boom), folders={"-o": (out, _owns)})
    else:
        raise InputError(f"{model}: MODEL must be a joint file (.json) or a boom file (.toml)")
    if any(getattr(record, c) is None for c in ("v", "a")):
        record = complete(record)  # type: ignore[type-var]  # mypy does not split the union over R
    if args.windows > max(1, record.n // MIN_WINDOW_SAMPLES):
        raise InputError(f"--windows {args.windows}: the record has {record.n} samples; at most "
                         f"{max(1, record.n // MIN_WINDOW_SAMPLES)} windows of "
                         f">= {MIN_WINDOW_SAMPLES} samples")
    return boom, record, joint


def _write_model(out: Path, d: Any, joint: Any, model_path: Path, final: Path) -> list[str]:
    """The updated model into ``out`` (a staging folder of ``final``); returns the files
    written (relative to ``out``).  ``joint`` is the updated joint (rig) or None (boom)."""
    from joints.io.files import write_text
    from joints.io.jointfile import Joint, save_joint
    from structure.boom import Link
    from structure.boomfile import boom_to_toml

    if joint is not None:
        save_joint(joint, out / "joint.json")
        return ["joint.json"]
    written = []
    links = list(d.boom.links)
    changed = {s.link for s in d.accepted}
    for j in sorted(changed):
        rel = f"joints/link{j}.json"
        save_joint(Joint(surface=links[j - 1].law,
                         meta={"discover": {"source": str(model_path), "link": j}}), out / rel)
        links[j - 1] = Link(links[j - 1].law, kind="joint",
                            source=str((final / rel).absolute()))
        written.append(rel)
    # joint paths relative to where boom.toml ends up, not to the staging folder
    write_text(out / "boom.toml", boom_to_toml(d.boom.replace(links=tuple(links)),
                                               final.absolute()))
    return ["boom.toml", *written]


def _figures(out: Path, d: Any) -> list[str]:
    """Residual maps, rankings, overlay and gap per window; returns the PNG names."""
    from joints.plots.maps import save_png
    from structure.plots import discover as dp
    names: list[str] = []
    for k, step in enumerate(d.steps, start=1):
        for ev in step.evidence:
            if ev.residual is None:
                continue
            if len(step.evidence) > 1 and ev.link != step.link and k > 1:
                continue  # after the first step, only the link being changed
            fig = dp.residual_figure(ev.residual, title=f"step {k}: link {ev.link} residual "
                                                        f"({ev.residual.explained:.0%} a function "
                                                        "of the state)")
            name = f"residual_step{k}_link{ev.link}.png"
            save_png(fig, out / name)
            names.append(name)
            if ev.ranking is not None and (ev.link == step.link or len(step.evidence) == 1):
                ax = dp._axes(None, size=(7.0, 0.45 * len(ev.ranking.candidates) + 1.4))
                dp.plot_ranking(ev.ranking, ax, title=f"step {k}: candidates on link {ev.link}")
                name = f"ranking_step{k}_link{ev.link}.png"
                save_png(ax.figure, out / name)
                names.append(name)
    first, last = d.first, d.last
    node = d.boom.n_nodes
    fig = dp.overlay_figure(first, last if d.accepted else None, node=node,
                            title=f"node {node}: measured, model as given, and with "
                                  f"{', '.join(s.effect for s in d.accepted) or 'nothing'} added")
    save_png(fig, out / "overlay.png")
    ax = dp._axes(None)
    dp.plot_gap_windows(first.gap, last.gap if d.accepted else None, ax,
                        title="gap per time window")
    save_png(ax.figure, out / "gap_windows.png")
    return names + ["overlay.png", "gap_windows.png"]


def _finite(obj: Any, notes: list[str] | None = None, path: str = "") -> Any:
    """``obj`` with every inf / NaN replaced by null, and a note naming each in ``"notes"``."""
    top = notes is None
    notes = [] if notes is None else notes
    if isinstance(obj, float) and not math.isfinite(obj):
        notes.append(f"{path or 'value'} is {obj!r} (written as null)")
        return None
    if isinstance(obj, dict):
        out: Any = {k: _finite(v, notes, f"{path}.{k}" if path else str(k)) for k, v in obj.items()}
    elif isinstance(obj, (list, tuple)):
        out = [_finite(v, notes, f"{path}[{i}]") for i, v in enumerate(obj)]
    else:
        return obj
    if top and notes:
        out["non_finite"] = notes
    return out


def _run(args: argparse.Namespace) -> int:
    from joints.io.files import Staging, write_json
    from structure.discover.loop import discover, discover_joint

    effects = None
    if args.effects:
        from joints.effects.library import effect

        effects = [effect(e.strip()).type for e in args.effects.split(",") if e.strip()]
    boom, record, joint = _load(args)
    options = dict(effects=effects, max_steps=args.max_steps, min_gap_gain=args.min_gap_gain,
                   n_windows=args.windows, progress=_progress(args))
    if joint is not None:
        d, joint = discover_joint(joint, record, mass=args.mass, **options)
        joint.meta["discover"] = {"source": str(args.model), **joint.meta["discover"]}
    else:
        d = discover(boom, record, **options)
    out = Path(args.output)
    report = _finite(d.to_dict())
    report["model_file"] = str(args.model)
    report["measured_file"] = str(args.measured)
    with Staging() as st:
        tmp = st.folder(out)
        files = _write_model(tmp, d, joint, Path(args.model), out)
        report["files"] = {"model": files, "figures": _figures(tmp, d)}
        write_json(tmp / "report.json", report)
    if args.json:
        print(json.dumps(report, allow_nan=False))
    else:
        print(d.message)
        for i, s in enumerate(d.accepted, 1):
            where = "" if d.rig else f" link {s.link}"
            params = ", ".join(f"{k} = {v:.4g}" for k, v in s.params.items())
            gap_after = s.gap_after
            assert gap_after is not None  # an accepted step was simulated
            print(f"  step {i}: {s.effect}{where} ({params}); gap {s.gap_before.overall:.4g} -> "
                  f"{gap_after.overall:.4g}")
        print(f"wrote {out}/report.json, {', '.join(files)} and figures")
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    """Add the ``discover`` verb."""
    p = sub.add_parser("discover", help="find what a model is missing, add it, show the gap shrink",
                       description="Find what a model is missing, name it, add it, and show "
                                   "the gap between simulation and measurement shrink.",
                       epilog=EPILOG,
                       formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("model", metavar="MODEL", help="joint file (.json) or boom file (.toml)")
    p.add_argument("measured", metavar="MEASURED", help="measured record (CSV, NPZ, MAT, UFF 58)")
    p.add_argument("-o", "--output", required=True, metavar="REPORT_DIR",
                   help="folder for report.json, the updated model and the figures")
    p.add_argument("--mass", help="rig test mass [kg] (joint file only)")
    p.add_argument("--max-steps", type=int, default=4, help="most effects added (default 4)")
    p.add_argument("--min-gap-gain", type=float, default=0.1,
                   help="smallest relative cut of the gap for a step to be kept (default 0.1)")
    p.add_argument("--windows", type=int, default=10, help="time windows of the gap (default 10)")
    p.add_argument("--effects", help="candidate effects, comma separated (default: all)")
    p.add_argument("--fs", metavar="HZ",
                   help="sample rate [Hz] of a record without a time column (t = i / fs)")
    p.add_argument("--columns", metavar="NAME=COL,..",
                   help="map the file's column names to the record's (e.g. force=F1,x=disp)")
    p.add_argument("--json", action="store_true", help="print the report as one JSON object")
    p.set_defaults(func=_run)
