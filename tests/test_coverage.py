"""Do 90 % intervals propagated from a fit's covariance hold the truth 90 % of the time?

The fast check: a cubic joint identified from synthetic records with strongly correlated
(AR(1)) force noise, over 80 seeds, carried to the modal frequencies of a one-mass boom
in 1 g and in orbit by the delta method.  The slow check runs the boom study's joints
identified on the virtual rig (``benchmarks/coverage_uncertainty.py`` runs it on 200).
"""

import numpy as np
import pytest

from joints.identify.fit import fit_surface
from joints.io.jointfile import ParameterCovariance
from joints.laws.surface import Surface
from joints.laws.terms import Cubic, Linear
from structure.boom import Boom, Link
from structure.uncertainty import boom_parameters, delta_method
from structure.uncertainty.outputs import earth_orbit_outputs

K, C, K3, M = 8000.0, 2.0, 4.0e9, 1.5
Z95 = 1.6448536269514722


def _fit(seed: int, n: int = 20000, fs: float = 2000.0, rho: float = 0.95):
    rng = np.random.default_rng(seed)
    t = np.arange(n) / fs
    f_drive = 3.0 + 7.0 * t / t[-1]
    x = 2e-3 * np.sin(2 * np.pi * np.cumsum(f_drive) / fs)
    v = np.gradient(x, t)
    e = rng.normal(0.0, 0.2, n)
    noise = np.empty(n)
    noise[0] = e[0]
    for i in range(1, n):  # AR(1): neighbouring samples' noise is correlated (rho)
        noise[i] = rho * noise[i - 1] + e[i]
    f = K * x + C * v + K3 * x**3 + noise
    return fit_surface(x, v, f, ["linear", "cubic"])


def _boom(terms) -> Boom:
    return Boom((M,), (Link(Surface(terms)),), g=9.81)


def test_delta_intervals_from_the_fit_hold_the_truth_about_90_percent():
    true = earth_orbit_outputs(_boom((Linear(k=K, c=C), Cubic(k3=K3))), n_modes=1)
    keys = ("earth.mode[1].frequency", "orbit.mode[1].frequency")
    hits = {k: 0 for k in keys}
    est = {k: [] for k in keys}
    widths = {k: [] for k in keys}
    n_seeds = 80
    for seed in range(n_seeds):
        fit = _fit(seed)
        assert fit.std_method == "blocks"
        boom = _boom(fit.surface.terms)
        names = tuple(f"{'0.linear' if n.startswith('linear') else '1.cubic'}.{n.split('.')[1]}"
                      for n in fit.names)
        params = boom_parameters(boom, {1: ParameterCovariance(names, fit.cov)})
        d = delta_method(lambda b: earth_orbit_outputs(b, n_modes=1), boom, params)
        for k in keys:
            lo, hi = d.interval(k)
            hits[k] += lo <= true[k] <= hi
            est[k].append(float(d.nominal[k]))
            widths[k].append(hi - lo)
    for k in keys:
        cover = hits[k] / n_seeds
        # 80 seeds: a true 90 % coverage gives 0.9 +- 0.034 (1 sd); 0.75 is 4.5 sd below
        assert 0.75 <= cover <= 0.99, (k, cover)
        ratio = np.mean(widths[k]) / (2 * Z95 * np.std(est[k], ddof=1))
        # the spread over 80 seeds is known to ~8 %: within 1.5x either way
        assert 1 / 1.5 < ratio < 1.5, (k, ratio)


@pytest.mark.slow
def test_rig_identified_boom_joints_cover_the_1g_modes():
    from cases.uncertainty.coverage import assess, run_seed, truth

    res = assess([run_seed(s, quick=True) for s in range(30)], truth())
    for k in ("earth.mode[1].frequency", "earth.mode[2].frequency",
              "orbit.mode[1].frequency", "orbit.mode[2].frequency"):
        row = res["outputs"][k]
        # 30 seeds: 0.9 +- 0.055.  The orbit modes rest on the bumper joint's linear k, whose
        # standard error needs the full Hessian (its k, gap and contact stiffness trade along
        # one valley where the filtered contact corner leaves a systematic residual)
        assert 0.75 <= row["delta"]["coverage"] <= 1.0, (k, row)
        assert 1 / 1.5 < row["delta"]["width_over_spread"] < 1.5, (k, row)
