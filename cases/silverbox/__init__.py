"""Silverbox (real measurements): from a linear model at 5 mV, name what it misses and predict every level."""

from __future__ import annotations

import math
import os
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from cases.study import Progress, say
from joints.errors import ForcestateError, InputError
from joints.identify.fit import SurfaceFit, fit_surface
from joints.io.files import atomic_open, write_json, write_text
from joints.io.jointfile import TestMass
from joints.io.record import Record
from joints.laws.surface import Surface
from joints.laws.table import Table
from joints.laws.terms import Term
from joints.plots.maps import save_png
from structure.discover.compare import Comparison, compare, rig_boom
from structure.discover.loop import Discovery, discover
from structure.plots import discover as dp

Array = NDArray[np.float64]

#: input RMS levels [mV] of the five measurements (SOURCE.md)
LEVELS = (5, 20, 50, 100, 150)
#: sample rate [Hz], samples per period, periods recorded
FS = 2441.40625
N_PERIOD = 8192
N_PERIODS = 30
#: periods dropped at the start: they hold the start-up transient (SOURCE.md: "the first
#: periods hold the start-up transient"; the periods after the second agree to 0.2-2 %)
DROP = 2
#: the linear model is identified at the lowest level (nearly linear), the workflow runs on
#: the highest (where the missing effect shows most)
LINEAR_LEVEL = 5
DISCOVER_LEVEL = 150
#: velocity and acceleration keep the spectrum up to here [Hz]: the excited band ends at
#: 300 Hz; up to twice that the output's distortion stands well above the noise of the
#: averaged period (median power over noise > 800 at 150 mV), beyond it the noise takes
#: over and differentiation (x w^2) would amplify it
F_MAX = 600.0
#: band-limited upsampling of the periodic records before simulating: the simulation
#: interpolates the measured force linearly between samples, which at 2441 Hz would
#: distort a 300 Hz multisine by a few percent
UPSAMPLE = 4
UPSAMPLE_QUICK = 2
#: the NRMSE the study aims for at every level not used for fitting
TARGET = 0.05

#: the NRMSE target of the refined models at every level (periodic steady state)
REFINE_TARGET = 0.01
#: levels the refined models are identified on: one, and several
REFINE_ONE = (150,)
REFINE_SEVERAL = (5, 50, 150)
#: terms the refined models add to the discovered ones: the damping rate that each level
#: asks for on its own rises with the level and levels off (``damping_by_level``), which
#: no power of v holds; two saturating dampers (each a rate cs at rest levelling off
#: beyond vs) give it that shape
REFINE_EXTRA = ("saturating_damping", "saturating_damping")
#: RK4 steps per sample of the refinement and the scores (0.15 rad per step at 2441 Hz
#: needs ~1; 4 leave the integration error far below the noise)
REFINE_SUBSTEPS = 4

DATA_ENV = "FORCESTATE_SILVERBOX"
BUNDLE = Path(__file__).parent / "data" / "silverbox_periods.npz"


@dataclass(frozen=True, eq=False)
class Level:
    """One excitation level: the average of its steady-state periods.

    Parameters
    ----------
    level : int   input RMS [mV]
    u : ndarray (N_PERIOD,)  [V]   input voltage (stands for the applied force)
    y : ndarray (N_PERIOD,)  [V]   output voltage (stands for the displacement)
    u_noise, y_noise : float  [V]   standard error of the averaged period (from the scatter
        between periods, averaged over the period)
    source : str   where the data came from
    y_dc_std, y_dc_range : float  [V]   standard deviation and range of the output's mean
        over each of the averaged periods (how far the output's zero wanders within the
        record; NaN where unknown)
    u_dc_range : float  [V]   the same range of the input's mean
    """

    level: int
    u: Array
    y: Array
    u_noise: float
    y_noise: float
    source: str
    y_dc_std: float = math.nan
    y_dc_range: float = math.nan
    u_dc_range: float = math.nan


def _raw_dir() -> Path | None:
    """The folder of the original ``.mat`` files, if it can be found."""
    env = os.environ.get(DATA_ENV)
    cands = [Path(env)] if env else []
    cands.append(Path(__file__).resolve().parents[2].parent / "shared" / "data"
                 / "silverbox_multilevel")
    for c in cands:
        if (c / f"SNJP_um_full_FNSI_{LEVELS[0]}.mat").exists():
            return c
    return None


def _average(u: Array, y: Array, level: int, source: str) -> Level:
    if u.size != N_PERIOD * N_PERIODS or y.size != u.size:
        raise InputError(f"{source}: expected {N_PERIODS} periods of {N_PERIOD} samples, got "
                         f"{u.size} and {y.size}")
    U = u.reshape(N_PERIODS, N_PERIOD)[DROP:]
    Y = y.reshape(N_PERIODS, N_PERIOD)[DROP:]
    k = U.shape[0]
    dc = Y.mean(1)
    return Level(level, U.mean(0), Y.mean(0), float(U.std(0, ddof=1).mean() / math.sqrt(k)),
                 float(Y.std(0, ddof=1).mean() / math.sqrt(k)), source,
                 float(dc.std(ddof=1)), float(np.ptp(dc)), float(np.ptp(U.mean(1))))


def load_levels(data: str | os.PathLike[str] | None = None) -> dict[int, Level]:
    """The five levels as averaged steady-state periods.

    Reads the original files ``SNJP_um_full_FNSI_L.mat`` / ``SNJP_ym_full_FNSI_L.mat``
    (``scipy.io.loadmat``) from ``data``, else from ``$FORCESTATE_SILVERBOX``, else from the
    shared data folder beside the repository; without them, the bundled period averages
    (``cases/silverbox/data``, made from the same files by :func:`make_bundle`).
    """
    folder = Path(data) if data is not None else _raw_dir()
    out: dict[int, Level] = {}
    if folder is not None:
        from scipy.io import loadmat

        for L in LEVELS:
            fu = folder / f"SNJP_um_full_FNSI_{L}.mat"
            fy = folder / f"SNJP_ym_full_FNSI_{L}.mat"
            for f in (fu, fy):
                if not f.exists():
                    raise InputError(f"{f}: Silverbox file does not exist")
            u = np.asarray(loadmat(fu)["um"], float).ravel()
            y = np.asarray(loadmat(fy)["ym"], float).ravel()
            out[L] = _average(u, y, L, str(folder))
        return out
    if not BUNDLE.exists():
        raise InputError(f"the Silverbox data were not found: set {DATA_ENV} to the folder of "
                         f"the SNJP_*.mat files (or restore {BUNDLE})")
    with np.load(BUNDLE, allow_pickle=False) as z:
        for L in LEVELS:
            dc = (float(z[f"y{L}_dc_std"]), float(z[f"y{L}_dc_range"]),
                  float(z[f"u{L}_dc_range"])) if f"y{L}_dc_std" in z.files else (math.nan,) * 3
            out[L] = Level(L, z[f"u{L}"], z[f"y{L}"], float(z[f"u{L}_noise"]),
                           float(z[f"y{L}_noise"]), f"{BUNDLE.name} (period averages)", *dc)
    return out


def make_bundle(levels: dict[int, Level], path: str | os.PathLike[str] = BUNDLE) -> None:
    """Write the period averages that ship with the study (atomic)."""
    arrays: dict[str, Any] = {}
    for L, lv in levels.items():
        arrays.update({f"u{L}": lv.u, f"y{L}": lv.y, f"u{L}_noise": lv.u_noise,
                       f"y{L}_noise": lv.y_noise, f"y{L}_dc_std": lv.y_dc_std,
                       f"y{L}_dc_range": lv.y_dc_range, f"u{L}_dc_range": lv.u_dc_range})
    with atomic_open(path, "wb") as fh:
        np.savez_compressed(fh, **arrays)


def _upsample(s: Array, r: int) -> Array:
    """Band-limited interpolation of one period by ``r`` (zero-padded spectrum)."""
    if r == 1:
        return s.copy()
    S = np.fft.rfft(s)
    S[-1] = 0.0          # the Nyquist bin of an even period has no defined phase
    P = np.zeros(s.size * r // 2 + 1, complex)
    P[:S.size] = S
    return np.fft.irfft(P * r, n=s.size * r)


def level_record(lv: Level, upsample: int = UPSAMPLE, f_max: float = F_MAX) -> Record:
    """A rig record of one averaged period: force = u, x = y, and v, a spectrally.

    Over a whole period of a periodic band-limited signal the derivative is exact in the
    frequency domain: ``V = i w Y``, ``A = -w^2 Y`` for the bins up to ``f_max``; the record
    is then interpolated by ``upsample`` in the same way (zero-padded spectra).

    Parameters
    ----------
    lv : Level
    upsample : int   samples per original sample
    f_max : float  [Hz]   bandwidth of v and a
    """
    n = lv.y.size
    f = np.fft.rfftfreq(n, 1.0 / FS)
    w = 2.0 * np.pi * f
    Y = np.fft.rfft(lv.y)
    Y[f > f_max] = 0.0
    Y[-1] = 0.0
    v = np.fft.irfft(1j * w * Y, n=n)
    a = np.fft.irfft(-(w ** 2) * Y, n=n)
    u, x, v, a = (_upsample(s, upsample) for s in (lv.u, lv.y, v, a))
    t = np.arange(u.size) / (FS * upsample)
    return Record(t=t, force=u, x=x, v=v, a=a, source=f"Silverbox {lv.level} mV",
                  meta={"level_mV": lv.level, "upsample": upsample, "f_max": f_max,
                        "source": lv.source})



def _mass(fit: SurfaceFit) -> TestMass:
    """The mass the fit estimated (every fit here estimates it from the acceleration)."""
    if fit.mass is None:
        raise ForcestateError("silverbox: the force-state fit did not estimate the mass")
    return fit.mass


def _terms(law: Surface | Table) -> tuple[Term, ...]:
    """The terms of a law (a fitted surface in this study)."""
    if not isinstance(law, Surface):
        raise ForcestateError(f"silverbox: the model's law is a {type(law).__name__}, not a surface")
    return law.terms


def _nrms(c: Comparison) -> float:
    """NRMS of the output y (the displacement): the measured channel."""
    return float(c.gap.x)


def run(out: Path, quick: bool = False, progress: Progress = None) -> dict[str, Any]:
    """Run the study into ``out``; returns the summary written to ``summary.json``.

    Parameters
    ----------
    out : Path   output folder (created)
    quick : bool   half a period, coarser upsampling, two steps, one held-out level
    progress : callable(str), optional
    """
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    t_start = time.perf_counter()
    say(progress, "loading the five levels (averaged steady-state periods)")
    levels = load_levels()
    r = UPSAMPLE_QUICK if quick else UPSAMPLE
    recs = {L: level_record(lv, r) for L, lv in levels.items()}
    if quick:
        # half a period: still the whole band, a few seconds of simulation
        recs = {L: rec.slice(0, rec.n // 2) for L, rec in recs.items()}
    predict = (50,) if quick else LEVELS
    dpi = 60 if quick else 130

    # 1. the linear model at the lowest level: F = m a + k x + c v + f0 (offsets are real:
    #    the input has a DC part), the "mass" estimated with the rest
    lin_rec = recs[LINEAR_LEVEL]
    say(progress, f"identifying the linear model at {LINEAR_LEVEL} mV")
    lin = fit_surface(lin_rec.require("x"), lin_rec.require("v"), lin_rec.force, ["linear", "constant"],
                      a=lin_rec.a)
    model = rig_boom(lin.surface, _mass(lin).value, source=f"linear model ({LINEAR_LEVEL} mV)")

    # 2. the workflow at the highest level
    say(progress, f"discovering what the linear model misses at {DISCOVER_LEVEL} mV")
    d = discover(model, recs[DISCOVER_LEVEL], estimate_mass=True,
                 max_steps=2 if quick else 4, substeps=1, progress=progress)

    # 3. predict every level by simulation with its measured input, before and after
    rows: list[dict[str, Any]] = []
    for L in predict:
        say(progress, f"predicting {L} mV")
        before = compare(model, recs[L], substeps=1)
        after = compare(d.boom, recs[L], substeps=1)
        used = L in (LINEAR_LEVEL, DISCOVER_LEVEL)
        rows.append({"level_mV": L, "used_for_fitting": used,
                     "nrms_before": _nrms(before), "nrms_after": _nrms(after),
                     "gap_before": before.gap.overall, "gap_after": after.gap.overall,
                     "within_target": _nrms(after) <= TARGET,
                     "_cmp": (before, after)})
    held_out = [row for row in rows if not row["used_for_fitting"]]
    named = [s.effect for s in d.accepted]
    figs = _figures(d, rows, out, dpi, quick)
    # 4. force-state fit, then simulation-error refinement, at one level and at several;
    #    every level predicted in its periodic steady state
    say(progress, "refining on the simulation error (one level, several levels)")
    found = [t.type for t in _terms(d.boom.links[0].law)]
    refined = refine_levels(levels, found, quick)
    figs.append(_refine_figure(refined, levels, out, dpi))
    say(progress, "the damping each level asks for on its own")
    damping = damping_by_level(levels, found, quick)
    law_sd = refined[1]["_law"]
    figs.append(_damping_figure(damping, law_sd, out, dpi))
    for row in damping:
        row["c_eq_model"] = equivalent_damping(law_sd, row["v_amplitude"])
    for row in refined:
        del row["_law"]
    summary: dict[str, Any] = {
        "study": "silverbox", "quick": quick, "source": levels[LINEAR_LEVEL].source,
        "upsample": r, "f_max": F_MAX, "periods_averaged": N_PERIODS - DROP,
        "samples": recs[DISCOVER_LEVEL].n,
        "linear_model": {"level_mV": LINEAR_LEVEL,
                         "terms": [t.to_dict() for t in lin.surface.terms],
                         "mass": {"value": _mass(lin).value, "std": _mass(lin).std}},
        "discover_level_mV": DISCOVER_LEVEL,
        "named": named, "names_cubic": "cubic" in named,
        "steps": [s.to_dict(rig=True) | {"links": None} for s in d.accepted],
        "stopped": d.to_dict()["stopped"],
        "final_model": {"terms": [t.to_dict() for t in _terms(d.boom.links[0].law)],
                        "mass": d.boom.masses[0]},
        "message": d.message,
        "levels": [{k: v for k, v in row.items() if k != "_cmp"} for row in rows],
        "target": TARGET,
        "held_out_within_target": all(row["within_target"] for row in held_out),
        "worst_held_out_nrms": max((row["nrms_after"] for row in held_out), default=None),
        "refined": refined, "refine_target": REFINE_TARGET, "damping_by_level": damping,
        "output_mean": [{"level_mV": L, "rms_y": float(np.sqrt(np.mean(lv.y ** 2))),
                         "mean_y": float(lv.y.mean()), "noise_y": lv.y_noise,
                         "dc_std": lv.y_dc_std, "dc_range": lv.y_dc_range,
                         "u_dc_range": lv.u_dc_range}
                        for L, lv in levels.items()],
        "figures": figs, "seconds": time.perf_counter() - t_start,
    }
    summary = _finite(summary)
    write_json(out / "summary.json", summary)
    write_text(out / "report.md", _report(summary))
    return summary


def _finite(obj: Any) -> Any:
    """``obj`` with every non-finite float (an undetermined std) as None (JSON has no NaN)."""
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, dict):
        return {k: _finite(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_finite(v) for v in obj]
    return obj


def _levels_scores(law: Any, mass: float, recs: dict[int, Record]) -> dict[int, dict[str, float]]:
    """Every level's periodic steady state scored; the error split into its mean and the rest.

    ``nrmse**2 == dc**2 + ac**2`` with ``dc = |mean(e)| / rms(y)`` (the error of the output's
    zero) and ``ac = std(e) / rms(y)``.
    """
    from structure.refine.score import score

    period = N_PERIOD / FS
    out = {}
    for L, rec in recs.items():
        s = score(rig_boom(law, mass), rec, periodic=period, substeps=REFINE_SUBSTEPS)
        e = s.x_sim[:, 0] - s.x_meas[:, 0]
        rm = float(np.sqrt(np.mean(s.x_meas[:, 0] ** 2)))
        out[L] = {"nrmse": s.channel("x").nrmse, "dc": abs(float(e.mean())) / rm,
                  "ac": float(e.std()) / rm, "success": s.success}
    return out


def _fit_recs(recs: dict[int, Record], use: tuple[int, ...]) -> list[Record]:
    return [recs[L].replace(meta={**recs[L].meta, "derived": {"v": "spectral", "a": "spectral"}})
            for L in use]


def _fit_refine(recs: dict[int, Record], use: tuple[int, ...], terms: list[str],
                max_nfev: int) -> tuple[SurfaceFit, Any]:
    """Force-state fit of ``terms`` on the levels ``use`` (mass estimated), then refinement."""
    from structure.refine.fit import refine

    fit_recs = _fit_recs(recs, use)
    cat = {c: np.concatenate([getattr(r, c) for r in fit_recs]) for c in ("x", "v", "a", "force")}
    fs = fit_surface(cat["x"], cat["v"], cat["force"], terms, a=cat["a"])
    ref = refine(fs.surface, _mass(fs).value, fit_recs, estimate_mass=True, interp="periodic",
                 substeps=REFINE_SUBSTEPS, max_nfev=max_nfev)
    return fs, ref


def damping_by_level(levels: dict[int, Level], terms: list[str], quick: bool = False
                     ) -> list[dict[str, Any]]:
    """The linear damping rate each level asks for on its own.

    The law ``terms`` (linear damping only) is fitted and refined on each level alone; its
    ``c`` is then the damping that level's simulated output needs.  A rate that changes
    with the level is a damping the law lacks; it is compared with the equivalent damping
    (the describing function at each level's velocity amplitude ``sqrt(2) rms(v)``) of a
    law that has it.
    """
    recs = {L: level_record(lv, 1) for L, lv in levels.items()}
    out = []
    for L in ((5, 150) if quick else LEVELS):
        _, ref = _fit_refine(recs, (L,), terms, 10 if quick else 30)
        lin = [t for t in _terms(ref.law) if t.type == "linear"]
        if not lin:
            raise ForcestateError("silverbox: the damping evidence needs a linear term")
        v = recs[L].require("v")
        out.append({"level_mV": L, "c": lin[0].params["c"],
                    "c_std": float(lin[0].std.get("c", math.nan)), "k": lin[0].params["k"],
                    "v_amplitude": float(math.sqrt(2.0) * np.sqrt(np.mean((v - v.mean()) ** 2)))})
    return out


def equivalent_damping(law: Surface, v_amp: float, n: int = 2048) -> float:
    """First-harmonic damping [N s/m] of a law's velocity terms at the velocity amplitude ``v_amp``.

    ``c_eq = (1 / (pi V)) int_0^2pi f_v(V sin th) sin th dth`` with ``f_v`` the force of the
    terms that depend on the velocity only (at ``x = 0``).
    """
    th = (np.arange(n) + 0.5) * (2.0 * np.pi / n)
    vv = v_amp * np.sin(th)
    f = np.zeros(n)
    for t in law.terms:
        if t.type in ("linear", "quadratic_damping", "saturating_damping", "coulomb"):
            f += t.force(np.zeros(n), vv) if t.type != "linear" else t.params["c"] * vv
    return float(np.sum(f * np.sin(th)) * (2.0 / n) / v_amp)


def refine_levels(levels: dict[int, Level], terms: list[str], quick: bool = False
                  ) -> list[dict[str, Any]]:
    """Force-state fit then refinement at one level and at several; NRMSE at every level.

    The force-state fit is ``F = m a + f(x, v)`` (mass estimated) on the fitted levels'
    samples; the refinement (``structure.refine.fit.refine``) adjusts the terms and the mass
    on the simulated output of those levels (the records' v is the spectral derivative of
    y: only y is measured, so only y is fitted); every level is then simulated into its
    periodic steady state with its own measured input and its last period compared with the
    measured one (``structure.refine.score``), NRMSE = rms(error) / rms(y), split into the
    error of the mean (``dc``) and the rest (``ac``).

    Models: the discovered ``terms`` on :data:`REFINE_ONE`, the same with
    :data:`REFINE_EXTRA` (the damping that changes with the speed) on :data:`REFINE_ONE`
    and, unless ``quick``, on :data:`REFINE_SEVERAL`.
    """
    recs = {L: level_record(lv, 1) for L, lv in levels.items()}
    if quick:
        recs = {L: recs[L] for L in (5, 150)}
    models: list[tuple[str, tuple[int, ...], list[str]]] = [
        ("discovered terms", REFINE_ONE, list(terms)),
        ("with saturating damping", REFINE_ONE, list(terms) + list(REFINE_EXTRA))]
    if not quick:
        models.append(("with saturating damping", REFINE_SEVERAL, list(terms) + list(REFINE_EXTRA)))
    out = []
    for label, use, tt in models:
        fs, ref = _fit_refine(recs, use, tt, 10 if quick else 50)
        before = _levels_scores(fs.surface, _mass(fs).value, recs)
        after = _levels_scores(ref.law, ref.mass, recs)
        out.append({"label": label, "levels_fitted_mV": list(use), "terms": tt,
                    "force_state": {"terms": [t.to_dict() for t in fs.surface.terms],
                                    "mass": _mass(fs).value},
                    "refined": {"terms": [t.to_dict() for t in _terms(ref.law)],
                                "mass": ref.mass, "mass_std": ref.mass_std,
                                "objective": [ref.objective_start, ref.objective_end]},
                    "nrmse_before": {str(L): v["nrmse"] for L, v in before.items()},
                    "nrmse_after": {str(L): v["nrmse"] for L, v in after.items()},
                    "dc_after": {str(L): v["dc"] for L, v in after.items()},
                    "ac_after": {str(L): v["ac"] for L, v in after.items()},
                    "worst_other_after": max((v["nrmse"] for L, v in after.items()
                                              if L not in use), default=None),
                    "_law": ref.law})
    return out


def _refine_figure(refined: list[dict[str, Any]], levels: dict[int, Level], out: Path,
                   dpi: int) -> str:
    import matplotlib.pyplot as plt

    fig, (ax, bx) = plt.subplots(1, 2, figsize=(12.0, 4.2), width_ratios=(1.6, 1.0))
    names = list(refined[0]["nrmse_before"])
    xs = np.arange(len(names))
    w = 0.8 / (2 * len(refined))
    for i, r in enumerate(refined):
        lab = "+".join(str(L) for L in r["levels_fitted_mV"]) + f" mV, {r['label']}"
        ax.bar(xs + (2 * i) * w - 0.4 + w / 2, [100 * r["nrmse_before"][L] for L in names], w,
               label=f"{lab}: force-state fit", alpha=0.45, color=f"C{i}")
        ax.bar(xs + (2 * i + 1) * w - 0.4 + w / 2, [100 * r["nrmse_after"][L] for L in names],
               w, label=f"{lab}: refined", color=f"C{i}")
    ax.axhline(100 * REFINE_TARGET, color="k", lw=0.8, ls="--", label="1 %")
    ax.set_xticks(xs, [f"{L} mV" for L in names])
    ax.set_ylabel("NRMSE of y, periodic steady state [%]")
    ax.set_title("Silverbox: every level predicted by models identified on some")
    ax.legend(fontsize=6.5)
    best = refined[1]
    lv = [levels[int(L)] for L in names]
    rms = np.array([float(np.sqrt(np.mean(v.y ** 2))) for v in lv])
    bx.bar(xs - 0.2, [100 * best["dc_after"][L] for L in names], 0.4, label="error of the mean (dc)",
           color="C3")
    bx.bar(xs + 0.2, [100 * best["ac_after"][L] for L in names], 0.4, label="the rest (ac)",
           color="C0")
    bx.plot(xs, 100 * np.array([v.y_noise for v in lv]) / rms, "k_", ms=18, mew=2,
            label="noise of the averaged period")
    bx.plot(xs, 100 * np.array([v.y_dc_range for v in lv]) / rms, "v", color="C3", mfc="none",
            label="range of the output's mean over the periods")
    bx.axhline(100 * REFINE_TARGET, color="k", lw=0.8, ls="--")
    bx.set_xticks(xs, [f"{L} mV" for L in names])
    bx.set_ylabel("share of rms(y) [%]")
    bx.set_title("+".join(str(L) for L in best["levels_fitted_mV"]) + " mV model with saturating "
                 "damping: its error split", fontsize=9)
    bx.legend(fontsize=6.5)
    fig.tight_layout()
    save_png(fig, out / "nrmse_refined.png", dpi=dpi)
    return "nrmse_refined.png"


def _damping_figure(damp: list[dict[str, Any]], law: Surface, out: Path, dpi: int) -> str:
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.5, 3.8))
    V = np.array([d["v_amplitude"] for d in damp])
    ax.errorbar(V, [1e4 * d["c"] for d in damp], yerr=[1e4 * d["c_std"] for d in damp], fmt="o",
                label="linear damping refined on each level alone")
    for d in damp:
        ax.annotate(f"{d['level_mV']} mV", (d["v_amplitude"], 1e4 * d["c"]), fontsize=7,
                    xytext=(4, -10), textcoords="offset points")
    vv = np.geomspace(0.5 * V.min(), 1.5 * V.max(), 80)
    ax.plot(vv, [1e4 * equivalent_damping(law, v) for v in vv], "-",
            label="equivalent damping of the model with saturating damping")
    ax.set_xscale("log")
    ax.set_xlabel("velocity amplitude sqrt(2) rms(dy/dt) [V/s]")
    ax.set_ylabel("damping [1e-4 V s/V]")
    ax.set_title("Silverbox: the damping rises with the speed and levels off")
    ax.legend(fontsize=7)
    fig.tight_layout()
    save_png(fig, out / "damping_levels.png", dpi=dpi)
    return "damping_levels.png"


def _figures(d: Discovery, rows: list[dict[str, Any]], out: Path, dpi: int,
             quick: bool) -> list[str]:
    units = ("output y [mV]", "dy/dt [V/s]", "residual [V]")
    names = []
    for k, step in enumerate(d.steps, start=1):
        if quick and k > 1:
            break
        ev = step.evidence[0]
        if ev.residual is None or ev.ranking is None:
            raise ForcestateError(f"silverbox: step {k} has no residual map or ranking")
        before = d.boom_before if k == 1 else d.steps[k - 2].boom_after
        terms = ", ".join(t.type for t in _terms(before.links[0].law))
        fig = dp.residual_figure(ev.residual, units=units, v_factor=1e3,
                                 title=f"Silverbox {DISCOVER_LEVEL} mV, step {k}: residual of "
                                       f"the model with {terms} "
                                       f"({ev.residual.explained:.0%} a function of the state)")
        save_png(fig, out / f"residual_step{k}.png", dpi=dpi)
        ax = dp._axes(None, size=(7.0, 0.45 * len(ev.ranking.candidates) + 1.4))
        dp.plot_ranking(ev.ranking, ax, title=f"step {k}: candidate effects")
        save_png(ax.figure, out / f"ranking_step{k}.png", dpi=dpi)
        names += [f"residual_step{k}.png", f"ranking_step{k}.png"]
    ax = dp._axes(None, size=(7.5, 3.8))
    dp.plot_gap_levels([f"{row['level_mV']} mV" + (" *" if row["used_for_fitting"] else "")
                        for row in rows], [row["nrms_before"] for row in rows],
                       [row["nrms_after"] for row in rows], ax, limit=TARGET,
                       title="simulated output vs measured (* used for fitting)",
                       ylabel="NRMS error of the output y")
    save_png(ax.figure, out / "nrms_levels.png", dpi=dpi)
    names.append("nrms_levels.png")
    for row in rows:
        if row["used_for_fitting"] and len(rows) > 1:
            continue
        before, after = row["_cmp"]
        fig = dp.overlay_figure(before, after, node=1, scale=1e3, unit="mV",
                                ylabel="output y [mV]",
                                title=f"Silverbox {row['level_mV']} mV (not used for fitting): "
                                      "measured output, linear model, discovered model")
        name = f"overlay_{row['level_mV']}mV.png"
        save_png(fig, out / name, dpi=dpi)
        names.append(name)
    return names


def _fmt(v: float | None, spec: str, per: float = 1.0) -> str:
    """``v / per`` formatted, or "n/a" for a value the data did not give."""
    return "n/a" if v is None else format(v / per, spec)


def _report(s: dict[str, Any]) -> str:
    lm = s["linear_model"]
    lin_terms = ", ".join(", ".join(f"{k} = {v:.5g}" for k, v in t.items()
                                    if k not in ("type", "std")) for t in lm["terms"])
    lines = ["# Silverbox: what the linear model misses", "",
             "Real measurements of the Silverbox, an electronic circuit that behaves as a "
             "mass-spring-damper with a hardening spring (J.P. Noël; SOURCE.md in the data "
             "folder): input voltage u (the force), output voltage y (the displacement), "
             f"multisine 0.3-300 Hz at five levels (5-150 mV RMS), {N_PERIODS} periods of "
             f"{N_PERIOD} samples at {FS} Hz. Units are volts throughout (the 'mass' is in "
             "V s^2/V).", "",
             f"Preparation: the first {DROP} periods (start-up transient) dropped, the other "
             f"{s['periods_averaged']} averaged; velocity and acceleration by spectral "
             f"differentiation over the whole period (bins up to {s['f_max']:g} Hz); the "
             f"period interpolated by {s['upsample']} (zero-padded spectrum) so that the "
             "simulation, which interpolates the measured input linearly, sees the multisine "
             f"undistorted. Data: {s['source']}.", "",
             f"1. Linear model at {lm['level_mV']} mV: F = m a + k x + c v + f0 with "
             f"{lin_terms}, m = {lm['mass']['value']:.5g} (std {lm['mass']['std']:.2g}).",
             f"2. The workflow at {s['discover_level_mV']} mV (mass refitted with the joint): "
             f"named **{', '.join(s['named']) or 'nothing'}**.",
             "3. Every level simulated with its own measured input from its measured start.",
             "", f"Verdict: {s['message']}", "",
             "| step | effect | params | gap before | gap after | evidence |",
             "|---|---|---|---|---|---|"]
    for i, st in enumerate(s["steps"], 1):
        p = ", ".join(f"{k} = {v:.5g}" for k, v in st["params"].items())
        lines.append(f"| {i} | {st['effect']} | {p} | {st['gap_before']:.4g} | "
                     f"{st['gap_after']:.4g} | {st.get('evidence', '')} |")
    lines += ["", "Final model: " + ", ".join(
        f"{t['type']} ({', '.join(f'{k} = {v:.5g}' for k, v in t.items() if k not in ('type', 'std'))})"
        for t in s["final_model"]["terms"]) + f", m = {s['final_model']['mass']:.5g}", "",
        "## Prediction of every level (NRMS error of the output y)", "",
        "| level | used for fitting | linear model | discovered model | "
        f"within {s['target']:.0%} |", "|---|---|---|---|---|"]
    for row in s["levels"]:
        lines.append(f"| {row['level_mV']} mV | {'yes' if row['used_for_fitting'] else 'no'} | "
                     f"{row['nrms_before']:.2%} | {row['nrms_after']:.2%} | "
                     f"{'yes' if row['within_target'] else 'no'} |")
    lines += ["", f"Every level not used for fitting within {s['target']:.0%}: "
              f"**{'yes' if s['held_out_within_target'] else 'no'}** (worst "
              f"{s['worst_held_out_nrms']:.2%}).", ""]
    lines += ["## Force-state fit, then refinement on the simulated output", "",
              "Each model: the force-state fit F = m a + f(x, v) on the named levels (mass "
              "estimated), then the simulation-error refinement of its terms and mass on those "
              "levels; every level simulated into its periodic steady state with its own "
              "measured input, the last period compared (NRMSE = rms(error) / rms(y), where "
              "rms(y) includes the output's mean).", ""]
    dl = s["damping_by_level"]
    if dl:
        lines += ["### What the discovered model lacks: a damping that changes with the speed", "",
                  "The discovered law (linear damping only), refined on each level alone, asks "
                  "for a damping rate that rises with the level and levels off; the model with "
                  "two saturating dampers (`saturating_damping`, f = cs vs tanh(v / vs), on top "
                  "of the linear one) has that shape (its equivalent damping at each level's "
                  "velocity amplitude):", "",
                  "| level | velocity amplitude [V/s] | c refined on the level alone | std | "
                  "equivalent c of the model |", "|---|---|---|---|---|"]
        for d in dl:
            lines.append(f"| {d['level_mV']} mV | {d['v_amplitude']:.3g} | {d['c']:.5g} | "
                         f"{_fmt(d['c_std'], '.2g')} | {d['c_eq_model']:.5g} |")
        lines.append("")
    names = list(s["refined"][0]["nrmse_before"])
    lines += ["| fitted on | terms | stage | " + " | ".join(f"{L} mV" for L in names) + " |",
              "|---|---|---|" + "---|" * len(names)]
    for r in s["refined"]:
        lab = " + ".join(str(L) for L in r["levels_fitted_mV"]) + " mV"
        for stage, key in (("force-state fit", "nrmse_before"), ("refined", "nrmse_after")):
            lines.append(f"| {lab} | {r['label']} | {stage} | " + " | ".join(
                f"{v:.2%}" for v in r[key].values()) + " |")
    lines += ["", f"Target {s['refine_target']:.0%} at every level not fitted; the worst "
              "level not fitted after refinement: " + ", ".join(
                  f"{' + '.join(map(str, r['levels_fitted_mV']))} mV ({r['label']}) "
                  f"{r['worst_other_after']:.2%}" for r in s["refined"]
                  if r["worst_other_after"] is not None) + ".", ""]
    best = s["refined"][1]
    om = {str(o["level_mV"]): o for o in s["output_mean"]}
    lines += ["### What is left", "",
              f"The refined model with saturating damping fitted on "
              f"{' + '.join(map(str, best['levels_fitted_mV']))} mV: its error split into the "
              "error of the output's mean (dc) and the rest (ac), NRMSE^2 = dc^2 + ac^2, beside "
              "the noise of the averaged period and the range over which the output's own mean "
              "wanders from period to period within the record (all as shares of rms(y)):", "",
              "| level | NRMSE | dc | ac | noise | range of the mean of y within the record | "
              "of u |", "|---|---|---|---|---|---|---|"]
    for L in names:
        o = om.get(L)
        if o is None:
            continue
        lines.append(f"| {L} mV | {best['nrmse_after'][L]:.2%} | {best['dc_after'][L]:.2%} | "
                     f"{best['ac_after'][L]:.2%} | {o['noise_y'] / o['rms_y']:.2%} | "
                     f"{_fmt(o['dc_range'], '.2%', o['rms_y'])} | "
                     f"{_fmt(o['u_dc_range'], '.2%', o['rms_y'])} |")
    lines += ["", "The dc column is the model's error of the output's mean.  The constant force "
              "and the quadratic spring of the law already hold a constant offset of the "
              "output's zero (a shifted cubic spring is a polynomial with all four powers), so "
              "what remains is an offset that differs from record to record.  Within each record "
              "the mean of y wanders from period to period over the range shown, farther than "
              "the input's mean does (last column, same units): the output's zero drifts by "
              "itself, and a model of the circuit cannot say where it sits in a record "
              "taken at another time.", ""]
    lines += [f"![{f}]({f})" for f in s["figures"]]
    return "\n".join(lines) + "\n"
