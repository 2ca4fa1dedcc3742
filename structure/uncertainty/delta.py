"""Linear propagation (the delta method) of joint-parameter covariance to a boom analysis.

For outputs ``y = f(theta)`` that are smooth in the joint parameters (static states,
tangent and secant link properties, modal frequencies and damping ratios)

    cov_y ~= J cov_theta J^T,        J_ij = d f_i / d theta_j,

with ``J`` from central differences of the analysis itself, each parameter stepped by
``rel_step`` of its own standard error (small against the uncertainty, so the slope is
the local one; large against rounding, since the analyses are smooth to ~1e-12).  A
parameter that must stay >= 0 and would step below 0 takes a one-sided difference.
Intervals are those of the normal distribution ``N(f(theta_hat), diag(cov_y))``.

Examples
--------
>>> from joints.laws.surface import Surface
>>> from joints.laws.terms import Linear
>>> from structure.boom import Boom, Link
>>> from structure.uncertainty.outputs import modal_outputs
>>> law = Surface((Linear(k=1000.0, c=0.0, std={"k": 10.0}),))
>>> p = delta_method(modal_outputs, Boom((1.0,), (Link(law),)))
>>> f = p.nominal["mode[1].frequency"]; s = p.std["mode[1].frequency"]
>>> round(float(s / f), 6)   # f ~ sqrt(k): relative std is half that of k
0.005
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import Any

import numpy as np
from scipy.stats import norm

from joints.errors import InputError
from structure.boom import Boom
from structure.uncertainty.params import BoomParameters, boom_parameters, with_parameters
from structure.uncertainty.result import Array, Propagation

Analysis = Callable[[Boom], Mapping[str, Any]]
QUANTILES = (0.05, 0.5, 0.95)


def _vector(d: Mapping[str, Any], names: list[str]) -> Array:
    return np.array([float(d.get(n, np.nan)) for n in names])


def delta_method(analysis: Analysis, boom: Boom, params: BoomParameters | None = None, *,
                 rel_step: float = 0.1, quantiles: tuple[float, ...] = QUANTILES) -> Propagation:
    """Propagate the joint covariance to scalar outputs linearly (module notes).

    Parameters
    ----------
    analysis : callable(Boom) -> dict of str -> float   e.g.
        :func:`structure.uncertainty.outputs.earth_orbit_outputs` (or a ``functools.partial``)
    boom : Boom   at the identified values
    params : BoomParameters, optional   default :func:`~structure.uncertainty.params.boom_parameters`
    rel_step : float   difference step, as a fraction of each parameter's std
    quantiles : tuple of float   reported quantiles (of the normal approximation)

    Returns
    -------
    Propagation   ``method="delta"``, with the Jacobian
    """
    if not 0 < rel_step <= 1:
        raise InputError(f"rel_step must be within (0, 1], got {rel_step!r}")
    p = boom_parameters(boom) if params is None else params
    f0 = analysis(with_parameters(boom, p, p.values))
    names = list(f0)
    y0 = _vector(f0, names)
    J = np.zeros((len(names), p.size))
    for j in range(p.size):
        s = p.std[j]
        if s == 0:
            continue
        h = rel_step * s
        _, ti, par = p.where[j]
        term = boom.links[p.where[j][0]].law.terms[ti]  # type: ignore[union-attr]
        lo_ok = not (par in term.NONNEGATIVE and p.values[j] - h < 0)
        up = p.values.copy()
        up[j] += h
        yp = _vector(analysis(with_parameters(boom, p, up)), names)
        if lo_ok:
            dn = p.values.copy()
            dn[j] -= h
            ym = _vector(analysis(with_parameters(boom, p, dn)), names)
            J[:, j] = (yp - ym) / (2 * h)
        else:
            J[:, j] = (yp - y0) / h
    cov = J @ p.cov @ J.T
    sd = np.sqrt(np.clip(np.diag(cov), 0.0, None))
    nominal = {n: np.asarray(y0[i]) for i, n in enumerate(names)}
    std = {n: np.asarray(sd[i]) for i, n in enumerate(names)}
    qs = {q: {n: np.asarray(y0[i] + norm.ppf(q) * sd[i]) for i, n in enumerate(names)}
          for q in quantiles}
    return Propagation("delta", nominal, dict(nominal), std, qs, p.names, jacobian=J)
