"""The air dashpot identified as one Maxwell law from its planar fits at several drives.

A planar fit of the force-state map at one drive frequency sees the dashpot as the plane it
looks like there, ``k_eff x + c_eff v`` (the paper's Table 2).  The dashpot itself is one law
with memory, a Maxwell element (air column ``k`` in series with the orifice ``c``,
:class:`joints.laws.memory.Maxwell`), whose describing function is

    k_eq(w) = k (w tau)^2 / (1 + (w tau)^2),   c_eq(w) = c / (1 + (w tau)^2),   tau = c / k.

The damper's own ``k_eff`` (the planar fit's ``k`` minus the spring-mass fit's at the same
drive, as the paper did) and ``c_eff`` at every drive are fitted together by weighted least
squares (each weighted by its planar fit's standard error) for ``k`` and ``c``: two numbers
from all the drives, which then predict every drive, and any other.

Examples
--------
>>> pts = [{"f": f, "k": 3000.0 * (wt := (6.2832 * f * 0.002)) ** 2 / (1 + wt**2), "k_std": 5.0,
...         "c": 6.0 / (1 + wt**2), "c_std": 0.02} for f in (5.0, 20.0, 50.0)]
>>> m = fit_maxwell(pts)
>>> round(m["k"]), round(m["c"], 3)
(3000, 6.0)
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np
from scipy.optimize import least_squares

from joints.errors import NumericalError
from joints.laws.memory import Maxwell


def _model(p: np.ndarray, w: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    k, c = p
    wt2 = (w * c / k) ** 2
    return k * wt2 / (1.0 + wt2), c / (1.0 + wt2)


def fit_maxwell(points: Sequence[dict[str, float]]) -> dict[str, Any]:
    """One Maxwell law from the damper's ``k_eff`` and ``c_eff`` at several drives.

    Parameters
    ----------
    points : sequence of dict   per drive: ``f`` [Hz], ``k`` and ``k_std`` [N/m] (the damper's
        own stiffness and its standard error), ``c`` and ``c_std`` [N s/m]

    Returns
    -------
    dict   ``k`` [N/m], ``c`` [N s/m], ``tau`` [s], their standard errors ``k_std``,
        ``c_std``, ``chi2_red`` (reduced chi-square; None with no redundancy),
        ``dof``, ``term`` (the :class:`Maxwell` law) and ``drives``: per drive the planar
        values, the Maxwell law's ``k_eq`` and ``c_eq`` there, their relative differences and
        the differences in units of the planar fit's standard error (``k_z``, ``c_z``)

    Raises
    ------
    NumericalError
        No drive, or a fit that ends at a non-positive spring or orifice.
    """
    pts = [p for p in points if p.get("k") is not None and p.get("c") is not None]
    if not pts:
        raise NumericalError("Maxwell fit of the dashpot: no drive with a planar fit")
    w = np.array([2.0 * math.pi * p["f"] for p in pts])
    k_eff = np.array([p["k"] for p in pts], dtype=float)
    c_eff = np.array([p["c"] for p in pts], dtype=float)
    # weights: the planar fits' standard errors, floored at 1e-3 of the value (a fit that
    # reports no error must not take all the weight)
    sk = np.maximum(np.array([p.get("k_std") or 0.0 for p in pts]), 1e-3 * np.abs(k_eff) + 1e-12)
    sc = np.maximum(np.array([p.get("c_std") or 0.0 for p in pts]), 1e-3 * np.abs(c_eff) + 1e-12)

    # start: each drive gives tau = k_eff / (c_eff w^2) exactly; take their median
    taus = k_eff / (c_eff * w**2)
    tau0 = float(np.median(taus[np.isfinite(taus) & (taus > 0)])) if np.any(taus > 0) else 1e-3
    wt2 = (w * tau0) ** 2
    c0 = float(np.median(c_eff * (1.0 + wt2)))
    p0 = np.array([c0 / tau0, c0])

    def res(q: np.ndarray) -> np.ndarray:
        p = np.exp(q) * p0
        km, cm = _model(p, w)
        return np.concatenate([(km - k_eff) / sk, (cm - c_eff) / sc])

    sol = least_squares(res, np.zeros(2), method="lm", x_scale=1.0)
    p = np.exp(sol.x) * p0
    if not (np.all(np.isfinite(p)) and np.all(p > 0)):
        raise NumericalError(f"Maxwell fit of the dashpot ended at k = {p[0]:.4g} N/m, "
                             f"c = {p[1]:.4g} N s/m")
    dof = 2 * len(pts) - 2
    chi2 = float(np.sum(sol.fun**2))
    # covariance in log parameters, then to (k, c); scaled by chi2_red when redundant
    J = sol.jac
    cov_q = np.linalg.pinv(J.T @ J)
    scale = chi2 / dof if dof > 0 else 1.0
    cov = np.diag(p) @ cov_q @ np.diag(p) * scale
    km, cm = _model(p, w)
    drives = []
    for i, pt in enumerate(pts):
        drives.append({"f": pt["f"], "k_planar": float(k_eff[i]), "k_planar_std": pt.get("k_std"),
                       "c_planar": float(c_eff[i]), "c_planar_std": pt.get("c_std"),
                       "k_eq": float(km[i]), "c_eq": float(cm[i]),
                       "k_rel": float(km[i] / k_eff[i] - 1.0),
                       "c_rel": float(cm[i] / c_eff[i] - 1.0),
                       "k_z": float((km[i] - k_eff[i]) / sk[i]),
                       "c_z": float((cm[i] - c_eff[i]) / sc[i])})
    term = Maxwell(k=float(p[0]), c=float(p[1]))
    return {"k": float(p[0]), "c": float(p[1]), "tau": float(p[1] / p[0]),
            "k_std": float(math.sqrt(cov[0, 0])), "c_std": float(math.sqrt(cov[1, 1])),
            "chi2_red": chi2 / dof if dof > 0 else None, "dof": dof, "term": term,
            "drives": drives}
