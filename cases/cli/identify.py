"""``forcestate identify``: a test record in, a joint file out (surface, table, mass)."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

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
deadband, quadratic_damping, constant, quadratic_stiffness (comma separated).  --refine then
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
    return nums[0] if len(nums) == 1 else (nums[0], nums[1])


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
        if step.startswith("x delay refined"):
            print(f"  sync: {step}")
        elif step.startswith("derivatives: "):
            print(f"  {step}")
        elif step.startswith("kinks: "):
            print(f"  {step}")
    m = ident.fsmap
    print(f"  map: {m.shape[0]} x {m.shape[1]} cells, {int(m.valid.sum())} with >= "
          f"{m.min_count} samples")
    if ident.selection is not None:
        print(f"  terms: {ident.selection.explanation}")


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


def _run(args: argparse.Namespace) -> int:
    from joints.identify.pipeline import identify
    from joints.io.jointfile import save_joint
    from joints.io.recordio import load_record

    # every argument is checked before the record is read, and nothing is written until
    # the identification succeeded
    grid = _grid(args.grid)
    mass = _mass(args.mass, "--mass")
    cal_mass = _mass(args.cal_mass, "--cal-mass")
    terms = _terms(args.terms)
    band = _band(args.band)
    if args.calibration is not None and cal_mass is None:
        raise InputError("--calibration needs --cal-mass (the proof mass in kg)")
    if args.cal_mass is not None and args.calibration is None:
        raise InputError("--cal-mass is given without --calibration")
    if args.min_count < 1:
        raise InputError(f"--min-count must be >= 1, got {args.min_count}")
    if not args.refine and (args.segments is not None or args.segment_length is not None):
        raise InputError("--segments and --segment-length need --refine")
    from cases.cli.refine import _segments, check_output

    n_seg, seg_len = _segments(args)
    check_output(args.output, [args.record, args.calibration])
    record = load_record(args.record)
    calibration = None
    if args.calibration is not None:
        from joints.measure.calibration import calibrate

        calibration = calibrate(load_record(args.calibration), cal_mass)
    progress = None
    if not args.json and sys.stderr.isatty():
        def progress(msg: str) -> None:
            print(f"  .. {msg}", file=sys.stderr, flush=True)
    ident = identify(record, mass=mass, calibration=calibration, terms=terms, grid=grid,
                     min_count=args.min_count, drift=not args.no_drift,
                     derivatives=args.derivatives, band=band, progress=progress)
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
    if args.plot is not None:
        plots = _write_plots(ident, Path(args.plot))
    save_joint(ident.joint, args.output)
    if args.json:
        summary = ident.summary()
        summary["joint_file"] = str(args.output)
        summary["plots"] = plots
        if ref is not None:
            summary["refine"] = ref.to_dict()
        print(json.dumps(summary, allow_nan=False))
    else:
        _print_table(ident, Path(args.output))
        if ref is not None:
            from cases.cli.refine import format_refinement

            print("  refined on the simulation error (the joint file holds these):")
            print(format_refinement(ref))
        for p in plots:
            print(f"  figure {p}")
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
    p.add_argument("--refine", action="store_true",
                   help="then refine the surface (and an estimated mass) on the simulation "
                        "error of the record (see 'forcestate refine --help')")
    p.add_argument("--segments", metavar="N", help="with --refine: number of segments")
    p.add_argument("--segment-length", metavar="T", help="with --refine: segment length [s]")
    p.add_argument("--json", action="store_true", help="print the result as one JSON object")
    p.set_defaults(func=_run)
