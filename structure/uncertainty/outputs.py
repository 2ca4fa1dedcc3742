"""Scalar outputs of the boom analyses, by name: what the delta method, Monte Carlo and sweeps carry.

Each function maps a boom to ``{output name: value}`` (floats, or arrays for a time
series).  Modes are numbered among the flexible ones, from 1 (the rigid-body mode of a
free base is not counted): ``mode[1].frequency`` [Hz], ``mode[1].damping_ratio``.

Examples
--------
>>> from joints.laws.surface import Surface
>>> from joints.laws.terms import Linear
>>> from structure.boom import Boom, Link
>>> b = Boom((1.0,), (Link(Surface((Linear(k=4 * 3.14159265**2, c=0.0),))),))
>>> round(modal_outputs(b, "orbit")["mode[1].frequency"], 6)
1.0
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from structure.boom import Boom
from structure.earthorbit import earth_orbit
from structure.modes import ModalResult, boom_modes


def _modes(res: ModalResult, prefix: str, n_modes: int | None) -> dict[str, float]:
    out: dict[str, float] = {}
    flex = res.flexible()
    if n_modes is not None:
        flex = flex[:n_modes]
    for r, i in enumerate(flex, start=1):
        m = res.modes[i]
        out[f"{prefix}mode[{r}].frequency"] = float(m.frequency)
        z = m.damping_ratio
        out[f"{prefix}mode[{r}].damping_ratio"] = float(z) if math.isfinite(z) else math.nan
    return out


def modal_outputs(boom: Boom, state: str = "orbit", n_modes: int | None = None,
                  amplitude: float | None = None, rule: str = "centre") -> dict[str, float]:
    """``mode[r].frequency`` [Hz] and ``mode[r].damping_ratio`` of one state.

    Parameters
    ----------
    boom : Boom
    state : str   "earth" or "orbit"
    n_modes : int, optional   only the first flexible modes
    amplitude : float, optional  [m]   secant at this link amplitude (None: tangent)
    rule : str   stick-band rule of :mod:`structure.statics`
    """
    return _modes(boom_modes(boom, state, amplitude, rule=rule), "", n_modes)


def earth_orbit_outputs(boom: Boom, n_modes: int | None = None, amplitude: float | None = None,
                        rule: str = "centre") -> dict[str, float]:
    """Both states: ``earth.mode[r].frequency``, ``orbit.mode[r].damping_ratio``, ... and per
    link ``link[j].earth.x0`` [m], ``link[j].earth.k`` [N/m], ``link[j].earth.c`` [N s/m]
    (the tangent, or the secant of the first flexible mode), and likewise for orbit."""
    eo = earth_orbit(boom, amplitude, rule=rule)
    out = _modes(eo.earth, "earth.", n_modes)
    out.update(_modes(eo.orbit, "orbit.", n_modes))
    for name, links in (("earth", eo.earth_links), ("orbit", eo.orbit_links)):
        for j, lp in enumerate(links, start=1):
            out[f"link[{j}].{name}.x0"] = float(lp.x0)
            out[f"link[{j}].{name}.k"] = float(lp.k)
            out[f"link[{j}].{name}.c"] = float(lp.c)
    return out


def response_outputs(resp: Any, series: bool = False) -> dict[str, Any]:
    """Summary metrics of a time response (:class:`structure.simulate.integrate.Response`).

    Per node ``i``: ``x[i].peak`` and ``x[i].rms`` [m] of its motion relative to the base
    (``x_i - x_0``; a free base's drift is a rigid-body motion of no interest) about its
    initial value; per link ``link[j].force.peak`` [N] (largest ``|f_j - f_j(0)|``).  With
    ``series``, also ``t`` [s] and ``x[i](t)`` [m] as arrays (for bands over time).

    Raises
    ------
    NumericalError
        When the integration did not succeed (its message).
    """
    from joints.errors import NumericalError

    if not resp.success:
        raise NumericalError(f"simulate: {resp.message}")
    x = np.asarray(resp.x, float)
    if resp.base_x is not None:
        x = x - np.asarray(resp.base_x, float)[:, None]
    dx = x - x[0]
    out: dict[str, Any] = {}
    for i in range(x.shape[1]):
        out[f"x[{i + 1}].peak"] = float(np.max(np.abs(dx[:, i])))
        out[f"x[{i + 1}].rms"] = float(np.sqrt(np.mean(dx[:, i] ** 2)))
    lf = np.asarray(resp.link_force, float)
    for j in range(lf.shape[1]):
        out[f"link[{j + 1}].force.peak"] = float(np.max(np.abs(lf[:, j] - lf[0, j])))
    if series:
        out["t"] = np.asarray(resp.t, float)
        for i in range(x.shape[1]):
            out[f"x[{i + 1}](t)"] = dx[:, i].copy()
    return out
