"""Residual force-state maps: the measured net force minus the model's force, over (x, v).

Where a model fails in state space: the residual of every sample,

    r = f_net - f_model(x, v),      f_net = F - M a   (the paper's Eq. 3),

averaged over the paper's grid of the state plane (:func:`joints.identify.fsmap.force_state_map`).
A correct model leaves only noise: cell means scattered about zero by ``std / sqrt(count)``.
A missing effect leaves a shape (a step across v = 0, a cubic in x, ...) that
:mod:`joints.effects.library` names.  The split of the residual variance into a part that is a
function of the state and the scatter within cells tells the two apart:

    var(r) = between + within,   between = sum_c n_c (mean_c - mean)^2 / n,
    systematic^2 = max(0, between - sum_c std_c^2 / n)

(the subtraction removes the noise of the cell means themselves).  The within-cell scatter
is the noise floor plus whatever the state does not determine (a memory effect, a drift).

Examples
--------
>>> import numpy as np
>>> from joints.laws.surface import Surface
>>> from joints.laws.terms import Linear, Coulomb
>>> t = np.linspace(0.0, 2.0, 4001)
>>> x, v = 0.01 * np.sin(2 * np.pi * 5 * t), 0.01 * 2 * np.pi * 5 * np.cos(2 * np.pi * 5 * t)
>>> f_net = Surface((Linear(k=8000.0), Coulomb(fc=4.0))).force(x, v)
>>> rm = residual_map(x, v, f_net, Surface((Linear(k=8000.0),)), grid=10)
>>> round(rm.rms, 3), rm.explained > 0.9
(4.0, True)
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from joints.errors import InputError
from joints.identify.fsmap import DEFAULT_GRID, DEFAULT_MIN_COUNT, ForceStateMap, force_state_map
from joints.io.jointfile import JointLaw

Array = NDArray[np.float64]


def residual_force(x: ArrayLike, v: ArrayLike, f_net: ArrayLike, law: JointLaw | None) -> Array:
    """Residual ``r = f_net - law.force(x, v)`` [N] of every sample (``law=None``: f_net).

    Parameters
    ----------
    x : array (n,)  [m]
    v : array (n,)  [m/s]
    f_net : array (n,)  [N]   measured net force ``F - M a``
    law : joint law with ``force(x, v)`` (Surface, Table) or None
    """
    xa, va, fa = (np.asarray(a, dtype=float) for a in (x, v, f_net))
    if not (xa.ndim == 1 and xa.shape == va.shape == fa.shape):
        raise InputError(f"residual: x, v and f_net must be 1-D of equal length, got shapes "
                         f"{xa.shape}, {va.shape}, {fa.shape}")
    return fa - (0.0 if law is None else law.force(xa, va))


@dataclass(frozen=True, eq=False)
class ResidualMap:
    """The residual of a model over the state plane.

    Parameters
    ----------
    map : ForceStateMap   cell count, mean and std of the residual [N]
    x, v : ndarray (n,)  [m], [m/s]   the states of the samples
    residual : ndarray (n,)  [N]   residual of every sample
    rms : float  [N]   rms of the residual samples
    systematic_rms : float  [N]   the part that is a function of the state (module docstring)
    noise_rms : float  [N]   pooled scatter within cells
    link : int or None   the boom link (1-based) the map belongs to, None for a rig
    label : str   what the map shows, for figures
    """

    map: ForceStateMap
    x: Array
    v: Array
    residual: Array
    rms: float
    systematic_rms: float
    noise_rms: float
    link: int | None = None
    label: str = "residual"

    @property
    def explained(self) -> float:
        """Share of the residual variance that is a function of the state (0..1)."""
        return (self.systematic_rms / self.rms) ** 2 if self.rms > 0 else 0.0

    def to_dict(self) -> dict[str, Any]:
        """Scalar summary, JSON-ready."""
        return {"link": self.link, "rms": self.rms, "systematic_rms": self.systematic_rms,
                "noise_rms": self.noise_rms, "explained": self.explained,
                "grid": list(self.map.shape), "n": int(self.residual.size)}


def residual_map(x: ArrayLike, v: ArrayLike, f_net: ArrayLike, law: JointLaw | None, *,
                 grid: int | tuple[int, int] = DEFAULT_GRID, min_count: int = DEFAULT_MIN_COUNT,
                 link: int | None = None, label: str = "residual") -> ResidualMap:
    """Residual force-state map of a law against measured net force.

    Parameters
    ----------
    x : array (n,)  [m]        displacement (a link's relative displacement in a boom)
    v : array (n,)  [m/s]      velocity (relative velocity)
    f_net : array (n,)  [N]    measured net force (a link's in-situ force)
    law : joint law or None    the model; None maps the net force itself
    grid : int or (int, int)   cells in x and v (default the paper's 20 x 20)
    min_count : int            cells with fewer samples are masked
    link : int, optional       1-based boom link, kept as a label
    label : str                what the map shows

    Returns
    -------
    ResidualMap
    """
    xa, va = np.asarray(x, dtype=float), np.asarray(v, dtype=float)
    r = residual_force(xa, va, f_net, law)
    fmap = force_state_map(xa, va, r, grid, min_count=min_count)
    rms = float(np.sqrt(np.mean(r * r)))
    valid = fmap.valid
    n = r.size
    mean_all = float(r.mean())
    cnt = fmap.count[valid].astype(float)
    between = float(np.sum(cnt * (fmap.mean[valid] - mean_all) ** 2) / n)
    # the residual's own mean counts as systematic too (a uniform offset is an effect)
    between += mean_all ** 2
    sd = np.nan_to_num(fmap.std[valid])
    noise_of_means = float(np.sum(sd ** 2) / n)
    systematic = math.sqrt(max(0.0, between - noise_of_means))
    within = float(np.sum((cnt - 1.0).clip(min=0) * sd ** 2) / max(np.sum(cnt - 1.0), 1.0))
    return ResidualMap(fmap, xa, va, r, rms, min(systematic, rms), math.sqrt(within), link, label)
