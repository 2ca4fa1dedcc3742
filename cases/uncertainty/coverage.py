"""Do the propagated intervals hold the truth?  Repeated seeded rig identifications of the boom's joints.

For each seed, the three joints of :mod:`cases.boom` are tested on the virtual rig with
fresh instrument noise (a new seed of the instruments and of the run) and identified; the
boom assembled from them gives 90 % intervals of its first flexible modal frequencies in
1 g and in orbit, by the delta method and by Monte Carlo, from the fits' covariance.  The
same boom with the rig's true joints gives the truth.  Over many seeds a calibrated
covariance puts the truth inside a 90 % interval in 90 % of the seeds, and the intervals'
width matches the scatter of the estimates (``width / (2 z_0.95 sd_seeds)`` near 1).
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from cases.boom import (
    BASE_MASS,
    JOINTS,
    LAYOUT,
    NODE_MASSES,
    RIG_FS,
    RIG_MASS,
    TUBE_C,
    TUBE_K,
    G,
    declared_chain,
)
from joints.identify.pipeline import identify
from joints.io.jointfile import ParameterCovariance
from joints.laws.surface import Surface
from joints.laws.terms import Linear
from joints.measure.instruments import paper_instruments
from joints.rig import Rig, run_rig
from joints.rig.drives import RampedSine
from structure.boom import Boom, Link
from structure.uncertainty.delta import delta_method
from structure.uncertainty.montecarlo import monte_carlo
from structure.uncertainty.outputs import earth_orbit_outputs
from structure.uncertainty.params import boom_parameters

#: the outputs checked: first two flexible modes in both states
OUTPUTS = ("earth.mode[1].frequency", "earth.mode[2].frequency",
           "orbit.mode[1].frequency", "orbit.mode[2].frequency")
Z95 = 1.6448536269514722


def build_boom(laws: dict[str, Surface]) -> Boom:
    """The :mod:`cases.boom` boom with the given joint laws (by joint name)."""
    links = []
    for name in LAYOUT:
        if name == "tube":
            links.append(Link(Surface((Linear(k=TUBE_K, c=TUBE_C),)), kind="linear"))
        else:
            links.append(Link(laws[name], kind="joint"))
    return Boom(NODE_MASSES, tuple(links), base="free", base_mass=BASE_MASS, g=G)


def identify_seed(seed: int, quick: bool = True, cutoff: float = 1000.0,
                  deconvolve: bool = True
                  ) -> tuple[dict[str, Surface], dict[str, ParameterCovariance], dict[str, Surface]]:
    """The three joints identified from rig records of one seed: laws, covariances, truths.

    The rig runs and the instruments are those of :func:`cases.boom.identify_joints`, with
    their seeds moved by ``seed`` (seed 0 is not the study's own seeds); ``cutoff`` [Hz] is
    the instruments' anti-alias filter (the study's 1 kHz at 2 kHz sampling biases a
    stiffening joint's linear stiffness by about +0.37 %, measured without noise; 3 kHz by
    +0.04 %).  With ``deconvolve`` the filter is declared, as a lab knows its instruments'
    filters, and removed from the channels before the fit
    (:func:`joints.measure.calibration.nominal_calibration`; the channels are synchronous
    and exact here, so nothing else is corrected).  Measured on the same 40 seeds, removing
    the filter takes the bias of the 1 g modes from -0.39 / -0.31 to -0.26 / -0.19 seed
    standard deviations and of the first orbit mode from +0.81 to -0.36 (the second: +0.01
    to -0.46), and widens the scatter of the orbit modes by 1.5x (the bumper joint's linear
    stiffness, on which they rest, scatters more once the noise near the Nyquist frequency
    is raised by the deconvolution); the propagated intervals follow (delta-method width
    over scatter 0.92 / 0.94 / 1.17 / 1.28 for the 1 g and orbit modes kept, 1.02 / 1.01 /
    1.06 / 1.13 removed; coverage 0.875 / 0.90 / 0.85 / 0.95 kept, 0.95 / 0.90 / 0.825 /
    0.875 removed).  Over 200 seeds the biases of the filter kept grow to -0.76 / -0.69 /
    +0.64 / +0.09 and its delta-method coverage is 0.80 / 0.80 / 0.80 / 0.89 (widths 0.97 /
    0.96 / 1.03 / 1.06); removed: biases -0.57 / -0.50 / -0.34 / -0.33, coverage 0.855 /
    0.86 / 0.855 / 0.87 by the delta method and 0.85 / 0.86 / 0.86 / 0.865 by Monte Carlo
    (400 draws on every seed), widths 1.00-1.07 of the scatter.  The remaining distance from
    90 % is that bias (the noise rounding the friction ramp and the contact corner), not the
    width.  ``deconvolve`` is the default, as in the boom study
    (:func:`cases.boom.declared_chain`): it is the setting that covers.
    """
    duration = 1.0 if quick else 4.0
    ramp = 1.0 if quick else 2.0
    grid = 12 if quick else 20
    laws, covs, truths = {}, {}, {}
    for i, (name, spec) in enumerate(JOINTS.items()):
        rig = Rig(mass=RIG_MASS).attach(*spec["elements"])
        inst = paper_instruments(100_000 + 10 * seed + i, max_delay=0.0, gain_error=0.0,
                                 cutoff=cutoff)
        run = run_rig(rig, RampedSine(amplitude=spec["drive"], frequency=20.0, ramp_period=ramp),
                      inst, fs=RIG_FS, duration=duration, seed=200_000 + 10 * seed + i)
        cal = declared_chain(run.record, inst) if deconvolve else None
        ident = identify(run.record, mass=RIG_MASS, terms=spec["terms"], grid=grid,
                         fit_cells=False, calibration=cal, refine_delay=False)
        assert ident.joint.surface is not None and ident.joint.covariance is not None
        laws[name] = ident.joint.surface
        covs[name] = ident.joint.covariance
        truths[name] = run.truth.surface
    return laws, covs, truths


def _link_covariances(covs: dict[str, ParameterCovariance]) -> dict[int, ParameterCovariance]:
    return {j: covs[name] for j, name in enumerate(LAYOUT, start=1) if name != "tube"}


@dataclass(frozen=True)
class SeedResult:
    """One seed: the estimates, and the delta and Monte Carlo intervals, per output.

    ``params`` (optional): per joint and parameter (``"0.linear.k"``), the estimate, its
    reported standard error and the rig's true value [SI units].
    """

    seed: int
    estimate: dict[str, float]
    delta: dict[str, tuple[float, float]]
    mc: dict[str, tuple[float, float]] | None
    params: dict[str, dict[str, tuple[float, float, float]]] | None = None


def parameter_table(laws: dict[str, Surface], covs: dict[str, ParameterCovariance],
                    truths: dict[str, Surface]) -> dict[str, dict[str, tuple[float, float, float]]]:
    """Per joint and covariance row: (estimate, reported std, true value) [SI units].

    A parameter the rig's truth does not have (a term it does not contain) is true at 0.
    """
    out: dict[str, dict[str, tuple[float, float, float]]] = {}
    for name, cov in covs.items():
        true = {f"{t.type}.{p}": float(getattr(t, p)) for t in truths[name].terms
                for p in t.PARAMS}
        rows = {}
        for i, label in enumerate(cov.names):
            if label == "test_mass":
                continue
            term, typ, par = label.split(".")
            est = float(getattr(laws[name].terms[int(term)], par))
            rows[label] = (est, float(np.sqrt(max(cov.matrix[i, i], 0.0))),
                           true.get(f"{typ}.{par}", 0.0))
        out[name] = rows
    return out


def run_seed(seed: int, quick: bool = True, mc_draws: int = 0,
             cutoff: float = 1000.0, deconvolve: bool = True) -> SeedResult:
    """Identify, propagate, and return the intervals of :data:`OUTPUTS` for one seed."""
    laws, covs, truths = identify_seed(seed, quick, cutoff, deconvolve)
    boom = build_boom(laws)
    params = boom_parameters(boom, _link_covariances(covs))
    fn = functools.partial(earth_orbit_outputs, n_modes=2)
    d = delta_method(fn, boom, params)
    est = {k: float(d.nominal[k]) for k in OUTPUTS}
    dint = {k: d.interval(k) for k in OUTPUTS}
    mint = None
    if mc_draws:
        mc = monte_carlo(fn, boom, mc_draws, seed=seed, params=params)
        mint = {k: mc.interval(k) for k in OUTPUTS}
    return SeedResult(seed, est, dint, mint, parameter_table(laws, covs, truths))


def truth() -> dict[str, float]:
    """The outputs of the boom with the rig's true joints."""
    truths = {name: Rig(mass=RIG_MASS).attach(*spec["elements"]).surface
              for name, spec in JOINTS.items()}
    out = earth_orbit_outputs(build_boom(truths), n_modes=2)
    return {k: float(out[k]) for k in OUTPUTS}


def assess(results: Sequence[SeedResult], true: dict[str, float]) -> dict[str, Any]:
    """Coverage and width ratio per output and method."""
    out: dict[str, Any] = {"seeds": len(results), "truth": true, "outputs": {}}
    for k in OUTPUTS:
        est = np.array([r.estimate[k] for r in results])
        sd = float(np.std(est, ddof=1)) if est.size > 1 else math.nan
        row: dict[str, Any] = {"estimate_mean": float(est.mean()), "estimate_sd": sd,
                               "bias_over_sd": float((est.mean() - true[k]) / sd) if sd > 0 else None}
        for method in ("delta", "mc"):
            ints = [getattr(r, method)[k] for r in results if getattr(r, method) is not None]
            if not ints:
                continue
            lo = np.array([a for a, _ in ints])
            hi = np.array([b for _, b in ints])
            cover = float(np.mean((lo <= true[k]) & (true[k] <= hi)))
            width = float(np.mean(hi - lo))
            row[method] = {"coverage": cover, "mean_width": width,
                           "width_over_spread": width / (2 * Z95 * sd) if sd > 0 else None}
        out["outputs"][k] = row
    out["parameters"] = z_scores(results)
    return out


def z_scores(results: Sequence[SeedResult]) -> dict[str, dict[str, dict[str, float]]]:
    """Per joint parameter over the seeds that carry ``params``: the mean and the spread
    (standard deviation) of ``z = (estimate - truth) / reported std``, and the scatter of
    the estimates over their mean reported std.  A calibrated standard error gives a spread
    and a scatter ratio near 1; a mean far from 0 is a bias no standard error shows."""
    rows = [r.params for r in results if r.params]
    out: dict[str, dict[str, dict[str, float]]] = {}
    if len(rows) < 2:
        return out
    for joint, params in rows[0].items():
        out[joint] = {}
        for label in params:
            vals = np.array([r[joint][label] for r in rows if label in r.get(joint, {})])
            if vals.shape[0] < 2 or not np.all(vals[:, 1] > 0):
                continue
            z = (vals[:, 0] - vals[:, 2]) / vals[:, 1]
            out[joint][label] = {"n": int(vals.shape[0]), "z_mean": float(z.mean()),
                                 "z_sd": float(z.std(ddof=1)),
                                 "scatter_over_std": float(vals[:, 0].std(ddof=1)
                                                           / vals[:, 1].mean())}
    return out


def coverage(seeds: Sequence[int], quick: bool = True, mc_draws: int = 0,
             mapper: Callable[[Callable[[Any], Any], Sequence[Any]], list[Any]] | None = None
             ) -> dict[str, Any]:
    """Run the seeds (through ``mapper``, default in this process) and assess them."""
    fn = functools.partial(run_seed, quick=quick, mc_draws=mc_draws)
    results = mapper(fn, list(seeds)) if mapper else [fn(s) for s in seeds]
    return assess(results, truth())
