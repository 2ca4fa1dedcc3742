"""The air dashpot identified as one Maxwell law from its planar fits at several drives.

A planar fit of the force-state map at one drive frequency sees the dashpot as the plane it
looks like there, ``k_eff x + c_eff v`` (the paper's Table 2).  The dashpot itself is one law
with memory, a Maxwell element (air column ``k`` in series with the orifice ``c``,
:class:`joints.laws.memory.Maxwell`), whose describing function is

    k_eq(w) = k (w tau)^2 / (1 + (w tau)^2),   c_eq(w) = c / (1 + (w tau)^2),   tau = c / k.

The damper's own ``k_eff`` and ``c_eff`` (the planar fit's ``k`` and ``c`` minus the
spring-mass fit's at the same drive, as the paper did) at every drive are fitted together by
weighted least squares (each weighted by its planar fit's standard error) for ``k`` and
``c``: two numbers from all the drives, which then predict every drive, and any other.

A drive is not one frequency.  The ramped sine's envelope spreads it, and each ramp's start
and end ring the rig at its own natural frequency; the dashpot's equivalent plane moves with
frequency, so the planar fit of a record sees a blend.  Given a record's path
(:class:`PlanarPath`: its displacement and the columns of its planar fit), the law predicts
the planar values of that record exactly: the plane, in the fit's own least squares, of the
Maxwell force along the measured path.  Without one, the describing function at the drive
frequency stands in.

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
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy.optimize import least_squares

from joints.errors import InputError, NumericalError
from joints.laws.memory import Maxwell


def _model(p: np.ndarray, w: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    k, c = p
    wt2 = (w * c / k) ** 2
    return k * wt2 / (1.0 + wt2), c / (1.0 + wt2)


@dataclass(frozen=True, eq=False)
class PlanarPath:
    """What a planar fit of one record sees of a law with memory.

    ``t`` [s] the (uniform) sample times, ``x`` [m] the displacement, and ``rows`` the rows
    of the planar fit's pseudo-inverse that give its ``k`` and its ``c`` (the fit's other
    columns, a friction term's, are in the pseudo-inverse).
    """

    t: np.ndarray
    x: np.ndarray
    rows: np.ndarray

    @classmethod
    def of(cls, t: np.ndarray, x: np.ndarray, v: np.ndarray,
           others: Sequence[np.ndarray] = ()) -> PlanarPath:
        """The path of a record: times ``t`` [s], ``x`` [m], ``v`` [m/s], and the planar
        fit's columns besides x and v (each as long as ``x``: its other terms' basis).

        Raises
        ------
        InputError
            Fewer than 10 samples, lengths that differ, or times not uniform to 1e-6.
        """
        t, x, v = (np.asarray(a, float) for a in (t, x, v))
        if not (t.size == x.size == v.size) or t.size < 10:
            raise InputError(f"planar path: t, x, v must have one length of >= 10 samples, "
                             f"got {t.size}, {x.size}, {v.size}")
        dt = np.diff(t)
        h = float(np.mean(dt))
        if not (h > 0 and np.max(np.abs(dt - h)) <= 1e-6 * h):
            raise InputError("planar path: the sample times are not uniform")
        cols = [x, v, *(np.asarray(o, float) for o in others)]
        if any(c.shape != x.shape for c in cols):
            raise InputError("planar path: every column must be as long as x")
        A = np.column_stack(cols)
        rows = np.linalg.pinv(A)[:2]
        return cls(t, x, np.ascontiguousarray(rows))

    def plane(self, k: float, c: float) -> tuple[float, float]:
        """The planar fit's ``k`` [N/m] and ``c`` [N s/m] of a Maxwell element (``k``
        [N/m] in series with ``c`` [N s/m]) driven along this path from rest: its force is
        integrated exactly for a displacement linear between the samples."""
        from joints.identify.memory import maxwell_state

        kp, cp = self.rows @ (k * maxwell_state(self.t, self.x, c / k))
        return float(kp), float(cp)


def _predict(p: np.ndarray, w: np.ndarray, paths: Sequence[PlanarPath | None]
             ) -> tuple[np.ndarray, np.ndarray]:
    """Each drive's planar k and c of the law p = (k, c): along its path where there is one,
    else its describing function at w."""
    km, cm = _model(p, w)
    for i, path in enumerate(paths):
        if path is not None:
            km[i], cm[i] = path.plane(float(p[0]), float(p[1]))
    return km, cm


def fit_maxwell(points: Sequence[Mapping[str, Any]]) -> dict[str, Any]:
    """One Maxwell law from the damper's ``k_eff`` and ``c_eff`` at several drives.

    Parameters
    ----------
    points : sequence of dict   per drive: ``f`` [Hz], ``k`` and ``k_std`` [N/m] (the damper's
        own stiffness and its standard error), ``c`` and ``c_std`` [N s/m], and optionally
        ``path`` (a :class:`PlanarPath` of the drive's record: the law is then compared with
        the plane it gives along that record, not with its describing function)

    Returns
    -------
    dict   ``k`` [N/m], ``c`` [N s/m], ``tau`` [s], their standard errors ``k_std``,
        ``c_std``, ``chi2_red`` (reduced chi-square; None with no redundancy),
        ``dof``, ``term`` (the :class:`Maxwell` law) and ``drives``: per drive the planar
        values, the Maxwell law's ``k_eq`` and ``c_eq`` there (along the record's path where
        there is one, ``basis`` "path"; else its describing function, "describing function"),
        its describing function at the drive frequency (``k_df``, ``c_df``), the relative
        differences and the differences in units of the planar fit's standard error
        (``k_z``, ``c_z``)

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

    paths: list[PlanarPath | None] = [p.get("path") for p in pts]

    def res(q: np.ndarray) -> np.ndarray:
        p = np.exp(q) * p0
        km, cm = _predict(p, w, paths)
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
    km, cm = _predict(p, w, paths)
    kd, cd = _model(p, w)
    drives = []
    for i, pt in enumerate(pts):
        drives.append({"f": pt["f"], "k_planar": float(k_eff[i]), "k_planar_std": pt.get("k_std"),
                       "c_planar": float(c_eff[i]), "c_planar_std": pt.get("c_std"),
                       "k_eq": float(km[i]), "c_eq": float(cm[i]),
                       "k_df": float(kd[i]), "c_df": float(cd[i]),
                       "basis": "path" if paths[i] is not None else "describing function",
                       "k_rel": float(km[i] / k_eff[i] - 1.0),
                       "c_rel": float(cm[i] / c_eff[i] - 1.0),
                       "k_z": float((km[i] - k_eff[i]) / sk[i]),
                       "c_z": float((cm[i] - c_eff[i]) / sc[i])})
    term = Maxwell(k=float(p[0]), c=float(p[1]))
    return {"k": float(p[0]), "c": float(p[1]), "tau": float(p[1] / p[0]),
            "k_std": float(math.sqrt(cov[0, 0])), "c_std": float(math.sqrt(cov[1, 1])),
            "chi2_red": chi2 / dof if dof > 0 else None, "dof": dof, "term": term,
            "drives": drives}
