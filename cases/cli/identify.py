"""``forcestate identify``: a test record in, a joint file out (surface, table, mass)."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

from cases.cli.args import number
from joints.errors import InputError

EPILOG = """\
examples:
  forcestate identify rig.csv --mass 2.0 --terms linear,coulomb -o joint.json
  forcestate identify rig.npz --calibration cal.npz --cal-mass 1.0 --terms auto \\
      -o joint.json --plot figures/
  forcestate identify rig.csv -o joint.json --json      # mass estimated with the joint
  forcestate identify rig.csv --terms linear,cubic --refine -o joint.json

Without --mass the applied force is fitted as F = M a + f(x, v): the mass comes out with its
standard error and is written to the joint file as test_mass.  --terms auto compares models
on held-out time blocks and prints why the winner won.  Terms: linear, cubic, coulomb,
stribeck, deadband, quadratic_damping, constant, quadratic_stiffness (comma separated; auto
tries stribeck in place of a coulomb term it has chosen).  Every run checks whether the
force-state map is single-valued (memory: within-cell scatter against noise, loops against
state) and warns when it is not; --terms auto then also scores linear + jenkins and
linear + maxwell, and where the map shows hysteresis linear + iwan and linear + bouc_wen,
fitted along the measured path (a law with more parameters wins only when clearly better);
--terms linear,jenkins, linear,maxwell, linear,iwan or linear,bouc_wen fits one of them
directly.  --refine then
adjusts the fitted surface (and an estimated mass) on the simulation error of the record
(forcestate refine); the joint file holds the refined surface and the force-state table."""


def _grid(text: str) -> int | tuple[int, int]:
    """``"20"`` or ``"20x16"`` -> cells in x and v."""
    parts = text.lower().split("x")
    try:
        nums = [int(p) for p in parts]
    except ValueError:
        raise InputError(f"--grid must be an integer >= 2 or NXxNV (e.g. 20x16), got {text!r}"
                         ) from None
    if len(nums) not in (1, 2) or any(n < 2 for n in nums):
        raise InputError(f"--grid must be an integer >= 2 or NXxNV (e.g. 20x16), got {text!r}")
    if any(n > MAX_GRID for n in nums):
        raise InputError(f"--grid: at most {MAX_GRID} cells along an axis, got {text!r}")
    return nums[0] if len(nums) == 1 else (nums[0], nums[1])


#: most map cells along one axis (the table a joint file carries grows with their square)
MAX_GRID = 500


def _mass(text: str | None, flag: str) -> float | None:
    if text is None:
        return None
    try:
        m = float(text)
    except ValueError:
        raise InputError(f"{flag} must be a mass in kg, got {text!r}") from None
    if not (m > 0 and m < float("inf")):
        raise InputError(f"{flag} must be a positive, finite mass in kg, got {text!r}")
    return m


def _band(text: str | None) -> tuple[float, float] | None:
    """``"FMIN:FMAX"`` [Hz] -> (FMIN, FMAX)."""
    if text is None:
        return None
    parts = text.split(":")
    try:
        lo, hi = (float(p) for p in parts)
    except ValueError:
        raise InputError(f"--band must be FMIN:FMAX in Hz (e.g. 0:150), got {text!r}") from None
    if not (0 <= lo < hi < float("inf")):
        raise InputError(f"--band must be FMIN:FMAX with 0 <= FMIN < FMAX [Hz], got {text!r}")
    return lo, hi


def _terms(text: str) -> Any:
    from joints.identify.fit import resolve_terms

    if text.strip() == "auto":
        return "auto"
    names = [s.strip() for s in text.split(",") if s.strip()]
    if not names:
        raise InputError(f"--terms must list term types or be 'auto', got {text!r}")
    try:
        resolve_terms(names)
    except InputError as exc:
        raise InputError(f"--terms: {exc}") from None
    return names


def _print_table(ident: Any, out: Path) -> None:
    fit = ident.fit
    print(f"joint written to {out}")
    print(f"  {'term':<18s} {'parameter':<8s} {'value':>14s} {'std':>11s}  unit")
    for t in fit.surface.terms:
        for p in t.PARAMS:
            sd = t.std.get(p)
            sds = f"{sd:11.3g}" if sd is not None else f"{'(held)':>11s}"
            print(f"  {t.type:<18s} {p:<8s} {getattr(t, p):14.6g} {sds}  {t.UNITS[p]}")
    if ident.mass_estimated:
        print(f"  {'test mass':<18s} {'M':<8s} {fit.mass.value:14.6g} {fit.mass.std:11.3g}  kg")
    else:
        print(f"  test mass M = {ident.mass:g} kg (given)")
    print(f"  fit: rms {fit.rms:.4g} N, R^2 {fit.r2:.6f}, {fit.n} samples, "
          f"condition {fit.cond:.3g}, {fit.message}")
    for step in ident.steps:
        if step.kind == "sync":
            print(f"  sync: {step.text}")
        elif step.kind in ("derivatives", "kinks"):
            print(f"  {step.text}")
    m = ident.fsmap
    print(f"  map: {m.shape[0]} x {m.shape[1]} cells, {int(m.valid.sum())} with >= "
          f"{m.min_count} samples")
    if ident.memory is not None:
        for line in ident.memory.lines():
            print(f"  {line}")
        if ident.memory_choice is not None:
            print(f"  {ident.memory_choice.explanation}")
    if ident.selection is not None:
        print(f"  terms: {ident.selection.explanation}")
        print("    (the blocks are consecutive stretches of the record: each model is fitted on "
              "all blocks but one and scored on the one left out, in turn; whole stretches, "
              "not scattered samples, so that neighbouring, correlated samples never score "
              "their own fit)")
    for w in _quality(ident):
        print(f"  warning: {w}")


#: R^2 below which a fit is called poor
POOR_R2 = 0.9


def _quality(ident: Any) -> list[str]:
    """Plain warnings on a fit that should not be trusted: poor R^2, negative stiffness."""
    from joints.linearize.linearization import tangent

    out = []
    fit = ident.fit
    if fit.r2 < POOR_R2:
        out.append(f"poor fit: R^2 = {fit.r2:.3g} (below {POOR_R2}): the terms explain only "
                   f"{max(fit.r2, 0.0):.0%} of the force; try --terms auto, other terms, "
                   f"--calibration, or check the channels and their units")
    if any(t.N_STATES for t in fit.surface.terms):
        # a memory law has no force at a state alone: its slope from rest (initial loading)
        k = float(fit.surface.dfdx(0.0, 0.0))
    else:
        k = tangent(fit.surface, 0.0, 0.0).k
    if k is not None and k < 0:
        out.append(f"negative stiffness: df/dx = {k:.4g} N/m at x = 0, v = 0, which is "
                   f"unstable (a mass on it runs away); check the sign of the force and "
                   f"displacement channels and the test mass")
    return out


def _write_plots(ident: Any, folder: Path) -> list[str]:
    from joints.plots.maps import plot_projection, plot_residual_map, plot_surface, save_png

    label = " + ".join(t.type for t in ident.fit.surface.terms)
    written = []
    arts = plot_surface(ident.fsmap, fitted=ident.fit.surface,
                        title=f"force-state map (wire frame: fitted {label})")
    save_png(arts[0].axes.figure, folder / "surface.png")
    arts = plot_projection(ident.fsmap, fitted=ident.fit.surface,
                           samples=(ident.record.x, ident.f_net),
                           title="projection on the v = 0 plane")
    save_png(arts[0].axes.figure, folder / "projection.png")
    arts = plot_residual_map(ident.residual, title=f"residual of the fitted {label}")
    save_png(arts[0].axes.figure, folder / "residual.png")
    written += [str(folder / n) for n in ("surface.png", "projection.png", "residual.png")]
    return written


PLOTS = ("surface.png", "projection.png", "residual.png")


def _run(args: argparse.Namespace) -> int:
    from joints.identify.pipeline import identify
    from joints.io.files import Staging, refuse_clobber
    from joints.io.jointfile import save_joint
    from joints.io.recordio import load_record, parse_columns

    # every argument is checked before the record is read, and nothing is written until
    # the identification succeeded; then every output at once
    grid = _grid(args.grid)
    mass = _mass(args.mass, "--mass")
    cal_mass = _mass(args.cal_mass, "--cal-mass")
    terms = _terms(args.terms)
    fs = number("--fs", args.fs, positive=True, unit="Hz")
    columns = parse_columns(args.columns)
    band = _band(args.band)
    antialias = None
    if args.antialias is not None:
        from joints.measure.antialias import parse_filter

        try:
            antialias = parse_filter(args.antialias)
        except InputError as exc:
            raise InputError(f"--antialias: {exc}") from None
    if args.calibration is not None and cal_mass is None:
        raise InputError("--calibration needs --cal-mass (the proof mass in kg)")
    if args.cal_mass is not None and args.calibration is None:
        raise InputError("--cal-mass is given without --calibration")
    if args.min_count < 1:
        raise InputError(f"--min-count must be >= 1, got {args.min_count}")
    if not args.refine and (args.segments is not None or args.segment_length is not None):
        raise InputError("--segments and --segment-length need --refine")
    from cases.cli.refine import _segments

    n_seg, seg_len = _segments(args)
    out = Path(args.output)
    if out.is_dir():
        raise InputError(f"-o {out}: is a folder; give the joint file's name (e.g. joint.json)")
    if args.plot is not None and Path(args.plot).exists() and not Path(args.plot).is_dir():
        raise InputError(f"--plot {args.plot}: exists and is not a folder")
    refuse_clobber({"record": args.record, "calibration record": args.calibration,
                    "boom file": args.boom},
                   {"-o": out}, {"--plot": (args.plot, lambda rel: rel in PLOTS)})
    if args.link is not None or args.boom is not None:
        if args.refine:
            raise InputError("--refine is for a single-joint record (not with --boom)")
        if args.plot is not None:
            raise InputError("--plot is for a single-joint record (not with --boom)")
        return _run_boom_link(args, grid, terms, out)
    record = load_record(args.record, fs=fs, columns=columns)
    cells = grid * grid if isinstance(grid, int) else grid[0] * grid[1]
    if cells > record.n:
        raise InputError(f"--grid {args.grid}: {cells} cells for {record.n} samples; most "
                         f"cells would be empty (use at most about sqrt(n) per axis)")
    calibration = None
    if args.calibration is not None:
        from joints.measure.calibration import calibrate

        assert cal_mass is not None  # --calibration needs --cal-mass (checked above)
        calibration = calibrate(load_record(args.calibration, fs=fs, columns=columns), cal_mass,
                                antialias=antialias)
    elif antialias is not None:
        from joints.measure.calibration import nominal_calibration

        calibration = nominal_calibration([c for c in ("force", "x", "v", "a")
                                           if getattr(record, c) is not None],
                                          antialias=antialias)
    progress = None
    if not args.json and sys.stderr.isatty():
        def progress(msg: str) -> None:
            print(f"  .. {msg}", file=sys.stderr, flush=True)
    handed = [record]   # handed over: identify frees the raw record once it is prepared
    del record
    ident = identify(handed.pop(), mass=mass, calibration=calibration, terms=terms, grid=grid,
                     min_count=args.min_count, drift=not args.no_drift,
                     derivatives=args.derivatives, band=band, progress=progress,
                     refine_delay=args.calibration is not None)
    for w in ident.warnings:
        print(f"warning: {w}", file=sys.stderr)
    ref = None
    if args.refine:
        from cases.cli.refine import refined_joint
        from structure.refine.fit import refine

        if progress is not None:
            progress("refining on the simulation error")
        ref = refine(ident.fit.surface, ident.mass, ident.record,
                     estimate_mass=ident.mass_estimated, n_segments=n_seg,
                     segment_length=seg_len)
        ident = ident.replace(joint=refined_joint(ident.joint, ref))
    plots: list[str] = []
    with Staging() as st:
        if args.plot is not None:
            names = _write_plots(ident, st.folder(args.plot))
            plots = [str(Path(args.plot) / Path(n).name) for n in names]
        save_joint(ident.joint, st.file(out))
    if args.json:
        summary = ident.summary()
        summary["joint_file"] = str(args.output)
        summary["plots"] = plots
        summary["warnings"] = _quality(ident)
        if ref is not None:
            summary["refine"] = ref.to_dict()
        print(json.dumps(summary, allow_nan=False))
    else:
        _print_table(ident, out)
        if ref is not None:
            from cases.cli.refine import format_refinement

            print("  refined on the simulation error (the joint file holds these):")
            print(format_refinement(ref))
        for p in plots:
            print(f"  figure {p}")
    return 0


def _run_boom_link(args: argparse.Namespace, grid: Any, terms: Any, out: Path) -> int:
    """The in-situ map of one link of a boom record: the boom file gives the masses."""
    from joints.identify.fit import fit_surface
    from joints.io.files import Staging
    from joints.io.jointfile import Joint, save_joint
    from joints.io.recordio import load_boom_record, parse_columns
    from joints.measure.channels import complete
    from structure.boomfile import load_boom
    from structure.discover.insitu import insitu

    if args.link is None or args.boom is None:
        raise InputError("a boom record needs both --boom BOOM.toml and --link J")
    if args.mass is not None or args.calibration is not None:
        raise InputError("--mass and --calibration are for a single-joint record; with --boom "
                         "the boom file gives the masses")
    if terms == "auto":
        raise InputError("--terms auto is for a single-joint record; with --boom give the "
                         "terms (e.g. --terms linear,coulomb)")
    boom = load_boom(args.boom)
    if not 1 <= args.link <= boom.n_nodes:
        raise InputError(f"--link {args.link}: the boom has links 1..{boom.n_nodes}")
    fs = number("--fs", args.fs, positive=True, unit="Hz")
    record = load_boom_record(args.record, fs=fs, columns=parse_columns(args.columns))
    if any(getattr(record, c) is None for c in ("v", "a")):
        record = complete(record)
    s = insitu(boom, record)
    j = args.link - 1
    if not s.observable[j]:
        raise InputError(f"--link {args.link}: on a free base the base's motion is not in the "
                         f"record, so link 1 is not observable")
    res = fit_surface(s.d[:, j], s.w[:, j], s.force[:, j], terms)
    joint = Joint(surface=res.surface, meta={"source": str(args.record), "boom": str(args.boom),
                                             "link": args.link, "fit": {"r2": res.r2,
                                                                        "rms": res.rms}})
    with Staging() as st:
        save_joint(joint, st.file(out))
    if args.json:
        print(json.dumps({"joint_file": str(out), "link": args.link, **res.to_dict()},
                         allow_nan=False))
    else:
        print(f"joint of link {args.link} written to {out}")
        for t in res.surface.terms:
            for p in t.PARAMS:
                print(f"  {t.type:<18s} {p:<8s} {getattr(t, p):14.6g}  {t.UNITS[p]}")
        print(f"  fit: rms {res.rms:.4g} N, R^2 {res.r2:.6f}")
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    """Add the ``identify`` verb."""
    p = sub.add_parser(
        "identify", help="identify a joint from a test record by force-state mapping",
        description="Map the net force F - M a over the state (x, v), fit a surface of named "
                    "terms with uncertainties, and write the joint file (surface, lookup table, "
                    "estimated test mass).",
        epilog=EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("record", help="test record (CSV, NPZ, MAT, UFF 58) with t, force and x / v / a")
    p.add_argument("--mass", metavar="M", help="test mass M [kg]; estimated when omitted")
    p.add_argument("--calibration", metavar="CAL",
                   help="calibration record of a proof mass (delays and gains of the channels)")
    p.add_argument("--cal-mass", metavar="M0", help="proof mass of the calibration record [kg]")
    p.add_argument("--antialias", metavar="bessel:ORDER:CUTOFF[:NORM]",
                   help="the anti-alias filter of every channel (cutoff in Hz; norm mag, phase "
                        "or delay, default mag), removed from the channels before the fit: a "
                        "filter common to every channel biases a nonlinear law")
    p.add_argument("--terms", default="linear",
                   help="comma-separated term types, or 'auto' (default: linear)")
    p.add_argument("--grid", default="20", help="map cells: N or NXxNV (default 20, the paper's)")
    p.add_argument("--min-count", type=int, default=5, metavar="N",
                   help="cells with fewer samples are masked (default 5)")
    p.add_argument("--derivatives", default="auto", choices=("auto", "savgol", "fir", "periodic"),
                   help="how missing v, a are derived: auto (chosen for the record's band: FFT "
                        "for whole periods, Savitzky-Golay within fs/10, else a designed "
                        "zero-phase FIR up to 0.8 of Nyquist), or one of them (default auto)")
    p.add_argument("--band", metavar="FMIN:FMAX",
                   help="the record's content band [Hz] for the derivatives (default: "
                        "estimated from the spectra of the measured channels)")
    p.add_argument("--no-drift", action="store_true",
                   help="do not remove accelerometer drift")
    p.add_argument("-o", "--output", required=True, metavar="JOINT.json",
                   help="joint file to write")
    p.add_argument("--plot", metavar="DIR", help="write surface, projection and residual PNGs")
    p.add_argument("--fs", metavar="HZ",
                   help="sample rate [Hz] of a record without a time column (t = i / fs)")
    p.add_argument("--columns", metavar="NAME=COL,..",
                   help="map the file's column names to the record's (e.g. force=F1,x=disp)")
    p.add_argument("--boom", metavar="BOOM.toml",
                   help="with a boom record: the boom file (its masses) for the map of --link")
    p.add_argument("--link", type=int, metavar="J",
                   help="with a boom record and --boom: the link whose force-state map is fitted")
    p.add_argument("--refine", action="store_true",
                   help="then refine the surface (and an estimated mass) on the simulation "
                        "error of the record (see 'forcestate refine --help')")
    p.add_argument("--segments", metavar="N", help="with --refine: number of segments")
    p.add_argument("--segment-length", metavar="T", help="with --refine: segment length [s]")
    p.add_argument("--json", action="store_true", help="print the result as one JSON object")
    p.set_defaults(func=_run)
