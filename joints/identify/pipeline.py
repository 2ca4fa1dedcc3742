"""The identification pipeline: a test record in, a joint (surface, table, mass) out.

Steps, in the paper's order:

1. **calibration** (optional): shift each channel by its delay and scale it by its gain, as
   found from a proof-mass calibration record (:func:`joints.measure.calibration.apply_calibration`);
2. **drift**: remove the secular drift of the accelerometer against the displacement
   (:func:`joints.measure.channels.remove_drift`; only when both ``x`` and ``a`` were measured);
3. **channels**: derive the missing velocity or acceleration (:func:`joints.measure.channels.complete`);
4. **terms**: given, or chosen on held-out data (``terms="auto"``, :mod:`joints.identify.select`);
5. **fit**: the surface on the raw samples (:func:`joints.identify.fit.fit_surface`); without a
   mass the applied force is fitted as ``F = M a + f(x, v)`` and the mass comes out with the
   joint;
6. **map**: the net force ``F - M a`` over a grid of (x, v) (:mod:`joints.identify.fsmap`), its
   lookup table, the paper's fit to the cell means, and the map of the fit's residual.

Examples
--------
>>> import numpy as np
>>> from joints.io.record import Record
>>> t = np.arange(0.0, 4.0, 1e-3)
>>> x = 2e-3 * np.sin(np.pi * t / 4) * np.sin(2 * np.pi * 5 * t)
>>> v = np.gradient(x, t); a = np.gradient(v, t)
>>> rec = Record(t, 2.0 * a + 9000.0 * x + 3.0 * v, x, v, a)
>>> ident = identify(rec, mass=2.0, terms=["linear"], drift=False, grid=10)
>>> round(ident.joint.surface.terms[0].k)
9000
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from joints.checks import positive
from joints.errors import InputError, NumericalError
from joints.identify.fit import SurfaceFit, TermSpec, fit_map, fit_surface, resolve_terms
from joints.identify.fsmap import (
    DEFAULT_GRID,
    DEFAULT_MIN_COUNT,
    ForceStateMap,
    force_state_map,
    net_force,
)
from joints.identify.select import Selection, select_terms
from joints.io.jointfile import Joint, ParameterCovariance
from joints.io.record import Record
from joints.limits import release_fft_plans

Array = NDArray[np.float64]
Progress = Callable[[str], None] | None


@dataclass(frozen=True)
class Step:
    """One thing the pipeline did: a stable key for programs and a sentence for people.

    Parameters
    ----------
    kind : str   one of ``"calibration"``, ``"sync"`` (the delay of x refined on the record),
        ``"drift"``, ``"derivatives"`` (the differentiator chosen), ``"derived"`` (channels
        derived), ``"selection"`` (terms chosen), ``"kinks"``, ``"mass"`` (estimated with the
        joint), ``"fit"``, ``"map_fit"`` (the fit to the cell means failed), ``"memory"``
        (the memory diagnostic's verdict), ``"memory_choice"`` (memory laws scored with
        ``terms="auto"``), ``"memory_fit"`` (a memory law fitted along the path)
    text : str   what was done, in words (the joint file's ``meta.steps`` holds these)
    """

    kind: str
    text: str

    def __str__(self) -> str:
        return self.text


@dataclass(frozen=True, eq=False)
class Identification:
    """Everything :func:`identify` found.

    Parameters
    ----------
    joint : Joint              surface, table and (when estimated) test mass, ready to save
    fit : SurfaceFit           the fit to the raw samples (the joint's surface)
    fsmap : ForceStateMap      net force over the (x, v) grid
    map_fit : SurfaceFit or None   the paper's fit to the cell means (None if it failed)
    residual : ForceStateMap   mean residual of ``fit`` per cell
    selection : Selection or None  the term choice, with ``terms="auto"``
    record : Record            the corrected, completed record that was fitted
    f_net : ndarray (n,)  [N]  net force ``F - M a`` of ``record``
    mass : float  [kg]         the test mass used for the net force
    mass_estimated : bool      True when ``mass`` came out of the fit
    steps : tuple of Step      what the pipeline did, in order
    warnings : tuple of str    what the user must be told (the CLI prints them on stderr)
    memory : MemoryDiagnostic or None   is the map single-valued, what memory it shows
        (:mod:`joints.identify.memory`; None when it could not be run)
    memory_choice : MemoryChoice or None   with ``terms="auto"`` on a map that is not
        single-valued: the memory laws scored on held-out blocks
    """

    joint: Joint
    fit: SurfaceFit
    fsmap: ForceStateMap
    map_fit: SurfaceFit | None
    residual: ForceStateMap
    selection: Selection | None
    record: Record
    f_net: Array
    mass: float
    mass_estimated: bool
    steps: tuple[Step, ...] = field(default=())
    warnings: tuple[str, ...] = field(default=())
    memory: Any = None
    memory_choice: Any = None

    def replace(self, **changes: Any) -> Identification:
        """A copy with fields changed (``dataclasses.replace``)."""
        return dataclasses.replace(self, **changes)

    def summary(self) -> dict[str, Any]:
        """JSON-ready summary: terms with values and std, mass, fit quality, map, steps."""
        d = self.fit.to_dict()
        d["mass"] = {"value": self.mass, "unit": "kg", "estimated": self.mass_estimated,
                     "std": self.fit.mass.std if self.fit.mass is not None else 0.0}
        d["map"] = {"grid": list(self.fsmap.shape), "valid_cells": int(self.fsmap.valid.sum()),
                    "min_count": self.fsmap.min_count, "n": self.fsmap.n,
                    "x_range": list(self.fsmap.x_range), "v_range": list(self.fsmap.v_range)}
        if self.map_fit is not None:
            d["map_fit"] = {"terms": [t.to_dict() for t in self.map_fit.surface.terms],
                            "rms": self.map_fit.rms, "r2": self.map_fit.r2}
        if self.selection is not None:
            d["selection"] = self.selection.to_dict()
        if self.memory is not None:
            d["memory"] = self.memory.to_dict()
            if self.memory_choice is not None:
                d["memory"]["choice"] = self.memory_choice.to_dict()
        d["steps"] = [s.text for s in self.steps]
        d["warnings"] = list(self.warnings)
        return d


def fit_covariance(fit: SurfaceFit) -> ParameterCovariance:
    """The fit's covariance named as in the joint file (``"0.linear.k"``, ``"test_mass"``).

    The fit names a parameter ``"<type>.<param>"`` (``"<type>#2.<param>"`` for a second term
    of one type) and the mass ``"mass"``; the joint file names the term by its index.
    """
    index: dict[str, int] = {}
    seen: dict[str, int] = {}
    for i, t in enumerate(fit.surface.terms):
        seen[t.type] = seen.get(t.type, 0) + 1
        index[t.type if seen[t.type] == 1 else f"{t.type}#{seen[t.type]}"] = i
    names = []
    for label in fit.names:
        if label == "mass":
            names.append("test_mass")
            continue
        tname, _, par = label.partition(".")
        i = index[tname]
        names.append(f"{i}.{fit.surface.terms[i].type}.{par}")
    return ParameterCovariance(tuple(names), 0.5 * (fit.cov + fit.cov.T))


def _positive_mass(mass: Any, name: str) -> float:
    return positive(name, mass, "kg")


def prepare(record: Record, calibration: Any = None, drift: bool = True, *,
            refine_delay: bool = True, derivatives: str = "auto",
            band: tuple[float, float] | None = None,
            warnings: list[str] | None = None) -> tuple[Record, list[Step]]:
    """Steps 1-3 of the pipeline: calibration, accelerometer drift, missing channels.

    Parameters
    ----------
    record : Record
    calibration : joints.measure.calibration.Calibration, optional
    drift : bool   remove the accelerometer's drift (when x and a are both measured)
    refine_delay : bool   with a calibration, refine the delay of x on this record from
        ``v = dx/dt`` (:func:`joints.measure.sync.refine_x_delay`) when x and v are both measured
    derivatives : str   differentiator for missing channels: ``"auto"``, ``"savgol"``,
        ``"fir"`` or ``"periodic"`` (:mod:`joints.measure.differentiators`)
    band : (float, float) or None  [Hz]   the record's content band (None: estimated)
    warnings : list or None   receives what the user should be told (content beyond the
        differentiator's band, ...)

    Returns
    -------
    (Record, list of Step)   the record ready to map, and the steps taken
    """
    return _prepare([record], calibration, drift, refine_delay=refine_delay,
                    derivatives=derivatives, band=band, warnings=warnings)


#: records from this length [samples] up have scipy.fft's cached plans released between the
#: pipeline's steps (8 bytes a sample per cached length: 4 MB here; the release costs ~50 ms)
RELEASE_PLANS_FROM = 500_000


def _release_plans(n: int) -> None:
    if n >= RELEASE_PLANS_FROM:
        release_fft_plans()


def _prepare(box: list[Record], calibration: Any = None, drift: bool = True, *,
             refine_delay: bool = True, derivatives: str = "auto",
             band: tuple[float, float] | None = None,
             warnings: list[str] | None = None) -> tuple[Record, list[Step]]:
    """:func:`prepare` of the record in ``box``, taken out of it: a caller that holds no
    other reference (:func:`identify`) has the raw record freed as soon as the calibrated
    one replaces it, not after the drift removal (measured at 10^7 samples: 32 bytes per
    sample less at the drift removal's peak)."""
    record = box.pop()
    steps: list[Step] = []
    if record.n < 2:
        raise InputError(f"{record.source}: a record needs at least 2 samples, got {record.n}")
    if calibration is not None:
        from joints.measure.calibration import apply_calibration_owned

        n0 = record.n
        if refine_delay:
            from joints.measure.sync import refine_x_delay

            calibration, sync = refine_x_delay(record, calibration)
        _release_plans(record.n)
        held = [record]
        del record
        record = apply_calibration_owned(held, calibration)
        _release_plans(record.n)
        q = getattr(calibration, "quality", {}) or {}
        how = (f", {q['method']} fit, reduced chi-square {q['chi2_red']:.3g}"
               if "method" in q and "chi2_red" in q else "")
        steps.append(Step("calibration", f"calibration applied (delays and gains{how}; "
                          f"{n0 - record.n} end samples trimmed)"))
        if warnings is not None:
            warnings.extend(q.get("warnings", []))
        if refine_delay and sync.applied:
            steps.append(Step("sync", sync.message))
    if drift and record.a is not None and record.x is not None:
        from joints.measure.channels import remove_drift

        record = remove_drift(record)
        _release_plans(record.n)
        steps.append(Step("drift", "accelerometer drift removed against d2x/dt2"))
    missing = [c for c in ("x", "v", "a") if getattr(record, c) is None]
    if missing:
        from joints.measure.channels import complete

        record = complete(record, derivatives=derivatives, band=band)
        note = record.meta.get("derivatives")
        if note is not None:
            err = ", ".join(f"{k} {v:.2g}" for k, v in note["error"].items())
            trim = record.meta.get("trimmed_samples", [0, 0])[0]
            steps.append(Step("derivatives", f"derivatives: {note['method']} ({note['reason']}), "
                              f"band {note['f_band']:.4g} Hz"
                              + (" (given)" if band is not None else " (estimated)")
                              + f", worst amplitude error over it {err}"
                              + (f", {trim} end samples trimmed" if trim else "")))
            if warnings is not None:
                warnings.extend(note["warnings"])
        steps.append(Step("derived", f"derived channel(s) {', '.join(missing)}"))
    return record, steps


def measured_noise(raw: Record, prepared: Record) -> tuple[float, float]:
    """Noise standard deviations of ``x`` [m] and ``v`` [m/s] as the fit sees them.

    A measured channel's from the white floor of its raw spectrum
    (:func:`joints.measure.differentiators.channel_band`); a velocity derived from ``x``
    carries the noise of ``x`` times the differentiator's noise gain; an integrated channel
    is taken as noise-free (integration smooths).  Channels deconvolved from a declared
    anti-alias filter carry its :func:`joints.measure.antialias.noise_gain`.
    """
    return _noise_from_floors(_raw_floors(raw), prepared)


#: the noise floors are read from at most this many leading samples (white noise: a
#: million samples give its level to a fraction of a percent, at a bounded cost)
FLOOR_SAMPLES = 1 << 20


def _raw_floors(raw: Record) -> tuple[float | None, float | None]:
    """White noise standard deviations of the raw ``x`` and ``v`` (None: not measured), from
    the first ``FLOOR_SAMPLES`` samples."""
    from joints.measure.channels import uniform_dt
    from joints.measure.differentiators import channel_band

    dt = uniform_dt(raw.t, raw.source)

    def floor(y: Array | None) -> float | None:
        if y is None:
            return None
        if y.size < 64:
            return 0.0
        return channel_band(y[:FLOOR_SAMPLES], dt)[2]

    return floor(raw.x), floor(raw.v)


def _noise_from_floors(floors: tuple[float | None, float | None],
                       prepared: Record) -> tuple[float, float]:
    fx, fv = floors
    sx = fx if fx is not None else 0.0
    if fv is not None:
        sv = fv
    else:
        note = prepared.meta.get("derivatives", {})
        gain = note.get("noise_gain", {}).get("d1") if fx is not None else None
        sv = sx * float(gain) if gain is not None else 0.0
    removed = prepared.meta.get("calibration", {}).get("antialias_removed")
    if removed is not None:
        # the channels were deconvolved from a declared anti-alias filter: their noise too
        from joints.measure.antialias import filter_from_dict, noise_gain
        from joints.measure.channels import uniform_dt

        dt = uniform_dt(prepared.t, prepared.source)
        gain = noise_gain(filter_from_dict(removed, prepared.source), dt)
        sx, sv = sx * gain, (sv * gain if fv is not None else sv)
    return sx, sv


def identify(record: Record, mass: float | None = None, calibration: Any = None,
             terms: Sequence[TermSpec] | str = ("linear",), grid: int | tuple[int, int]
             = DEFAULT_GRID, *, min_count: int = DEFAULT_MIN_COUNT, drift: bool = True,
             fill: str = "nearest", extrapolation: str = "clamp", fit_cells: bool = True,
             refine_delay: bool = True, derivatives: str = "auto",
             band: tuple[float, float] | None = None, smooth_kinks: bool = True,
             progress: Progress = None) -> Identification:
    """Identify a joint from a test record by force-state mapping.

    Parameters
    ----------
    record : Record   ``t`` [s], ``force`` [N] and at least one of ``x`` [m], ``v`` [m/s],
        ``a`` [m/s^2]
    mass : float, optional  [kg]   the test mass M; None: estimated with the joint
    calibration : Calibration, optional   from :func:`joints.measure.calibration.calibrate`
    terms : term types, Terms, or ``"auto"``   the surface to fit (default: linear)
    grid : int or (int, int)   cells of the force-state map (default 20 x 20)
    min_count : int   cells with fewer samples are masked in the map and table
    drift : bool      remove accelerometer drift
    refine_delay : bool   with a calibration, refine the delay of x on the record itself
        from ``v = dx/dt`` (:mod:`joints.measure.sync`)
    derivatives : str   how missing v, a are derived: ``"auto"`` (chosen for the record's
        band), ``"savgol"``, ``"fir"`` or ``"periodic"``
    band : (float, float) or None  [Hz]   the record's content band (None: estimated from
        the spectra of the measured channels)
    smooth_kinks : bool   fit deadband corners and friction steps as the noise of the
        measured x and v smooths them (:func:`joints.identify.fit.smoothed_basis`; the noise
        from the spectral floor of the raw channels), so that the sharp law comes out unbiased
    fill, extrapolation : str   how the table fills sparse cells and extrapolates
    fit_cells : bool  also fit the cell means (the paper's way), for comparison
    progress : callable(str), optional   told about each step

    Returns
    -------
    Identification
    """
    say = progress or (lambda _msg: None)
    if mass is not None:
        mass = _positive_mass(mass, "mass")
    auto = isinstance(terms, str) and terms.strip() == "auto"
    memory_law = None
    if not auto:
        from joints.identify.memory import given_memory_law

        memory_law, terms = given_memory_law(terms)
        resolve_terms(terms)  # fail on an unknown term before any work
    from joints.measure.differentiators import METHODS

    if derivatives not in METHODS:
        raise InputError(f"derivatives must be one of {', '.join(METHODS)}, got "
                         f"{derivatives!r}")
    force_state_map(np.array([0.0, 1.0]), np.array([0.0, 1.0]), np.zeros(2), grid,
                    min_count=min_count)  # fail on a bad grid before any work
    say("preparing channels")
    warnings: list[str] = []
    source = record.source
    # the raw record is not needed after this: its noise floors are read first, so that a
    # caller that hands the record over (``identify(load_record(...))``) frees it here
    floors = _raw_floors(record)
    box = [record]
    del record
    rec, steps = _prepare(box, calibration, drift, refine_delay=refine_delay,
                          derivatives=derivatives, band=band, warnings=warnings)
    x, v, a, F = rec.x, rec.v, rec.a, rec.force
    assert x is not None and v is not None and a is not None

    selection = None
    if auto:
        say("choosing terms on held-out time blocks")
        if mass is None:
            selection = select_terms(x, v, F, a=a)
        else:
            selection = select_terms(x, v, net_force(F, a, mass))
        terms = list(selection.terms)
        steps.append(Step("selection", f"terms chosen: {selection.explanation}"))

    noise = None
    if smooth_kinks and any(t.type in ("deadband", "coulomb") for t in resolve_terms(terms)[0]):
        noise = _noise_from_floors(floors, rec)
        steps.append(Step("kinks", "kinks: deadband corners and friction steps fitted as smoothed "
                          f"by the noise of x ({noise[0] * 1e6:.3g} um) and v "
                          f"({noise[1] * 1e3:.3g} mm/s)"))
    say("fitting the surface to the samples")
    if mass is None:
        fit = fit_surface(x, v, F, terms, a=a, noise=noise)
        assert fit.mass is not None
        if not fit.mass.value > 0:
            raise NumericalError(
                f"{source}: the estimated mass {fit.mass.value:.4g} kg is not "
                "positive; the record does not determine the mass (give --mass, or drive "
                "nearer resonance)")
        m_used, estimated = fit.mass.value, True
        steps.append(Step("mass", f"mass estimated with the joint: {fit.mass.value:.6g} "
                          f"+- {fit.mass.std:.2g} kg"))
    else:
        fit = None
        m_used, estimated = mass, False
    f_net = net_force(F, a, m_used)
    if fit is None:
        fit = fit_surface(x, v, f_net, terms, noise=noise)
    steps.append(Step("fit", f"surface fitted to {fit.n} samples: rms {fit.rms:.4g} N, "
                             f"R^2 {fit.r2:.6f}"))

    say("mapping the net force")
    fsmap = force_state_map(x, v, f_net, grid, min_count=min_count, mass=m_used)
    map_fit = None
    if fit_cells:
        try:
            map_fit = fit_map(fsmap, [t.type for t in fit.surface.terms])
        except (NumericalError, InputError) as exc:
            steps.append(Step("map_fit", f"fit to the cell means failed: {exc}"))
    from joints.identify import memory as mem

    diag, choice = None, None
    # the fitted surface at the samples: the diagnostic's baseline and the residual map's
    baseline: Array | None = fit.surface.force(x, v)
    try:
        sx, sv = _noise_from_floors(floors, rec)
        diag = mem.memory_diagnostic(rec.t, x, v, f_net, noise=(None, sx or None, sv or None),
                                     baseline=baseline)
    except (NumericalError, InputError) as exc:
        steps.append(Step("memory", f"memory diagnostic not run: {exc}"))
    _release_plans(rec.n)
    if diag is not None:
        steps.append(Step("memory", diag.lines()[0]))
        if not diag.single_valued:
            warnings.append(diag.warning)
    law_fit = None
    if memory_law is not None:
        say(f"fitting linear + {memory_law} along the measured path")
        law_fit = mem.fit_memory(rec.t, x, v, F if mass is None else f_net, memory_law, a=a,
                                 mass=mass)
    elif auto and diag is not None and not diag.single_valued:
        say("scoring memory laws on held-out time blocks")
        assert selection is not None
        base_rms = next((c.rms for c in selection.ranking if c.terms == selection.terms),
                        float("inf"))
        choice = mem.compare_memory(rec.t, x, v, F if mass is None else f_net, base_rms, a=a,
                                    mass=mass, kind=diag.kind)
        steps.append(Step("memory_choice", choice.explanation))
        law_fit = choice.fit
    if law_fit is not None:
        baseline = None
        fit, map_fit = mem.as_surface_fit(law_fit, F if mass is None else f_net), None
        if law_fit.mass is not None:
            m_used, estimated = law_fit.mass, True
        f_net = net_force(F, a, m_used)
        steps.append(Step("memory_fit", "memory law fitted along the path: "
                          + mem.describe_fit(law_fit)))
        fsmap = force_state_map(x, v, f_net, grid, min_count=min_count, mass=m_used)
        # the law along the smoothed states it was fitted on (a Bouc-Wen state ratchets on
        # the noise of x)
        f_law = mem.memory_force(fit.surface, rec.t, x, v, smooth=True)
        residual = force_state_map(x, v, f_net - f_law, fsmap.shape, min_count=fsmap.min_count,
                                   x_range=fsmap.x_range, v_range=fsmap.v_range, mass=m_used)
    else:
        # residual_map(fsmap, x, v, f_net, fit.surface), with the surface's force at hand
        assert baseline is not None
        baseline = np.subtract(f_net, baseline, out=baseline)
        residual = force_state_map(x, v, baseline, fsmap.shape, min_count=fsmap.min_count,
                                   x_range=fsmap.x_range, v_range=fsmap.v_range, mass=m_used)
        del baseline
    table = fsmap.to_table(fill=fill, extrapolation=extrapolation)
    meta: dict[str, Any] = {
        "source": str(source), "samples": int(rec.n), "grid": list(fsmap.shape),
        "min_count": fsmap.min_count, "mass_used": m_used, "mass_estimated": estimated,
        "fit": {"rms": fit.rms, "r2": fit.r2, "cond": fit.cond, "std_method": fit.std_method,
                "message": fit.message},
        "steps": [s.text for s in steps],
    }
    if "derivatives" in rec.meta:
        meta["derivatives"] = rec.meta["derivatives"]
    if warnings:
        meta["warnings"] = list(warnings)
    if selection is not None:
        meta["selection"] = selection.explanation
    if diag is not None:
        meta["memory"] = diag.to_dict()
    joint = Joint(surface=fit.surface, table=table,
                  test_mass=fit.mass if estimated else None, meta=meta,
                  covariance=fit_covariance(fit))
    return Identification(joint, fit, fsmap, map_fit, residual, selection, rec, f_net, m_used,
                          estimated, tuple(steps), tuple(warnings), diag, choice)
