"""The result of an uncertainty propagation: per output its nominal value, mean, std and quantiles."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

Array = NDArray[np.float64]


def _json(a: Array) -> Any:
    """A float, or nested lists, with NaN as None (JSON has no NaN)."""
    arr = np.asarray(a, float)
    if arr.ndim == 0:
        v = float(arr)
        return v if np.isfinite(v) else None
    return [_json(x) for x in arr]


@dataclass(frozen=True, eq=False)
class Propagation:
    """Uncertainty of a boom analysis's outputs, propagated from its joints' covariance.

    Parameters
    ----------
    method : str   "delta" (linear, about the identified values) or "monte_carlo"
    nominal : dict of str -> ndarray   the outputs at the identified values
    mean, std : dict of str -> ndarray   per output (for "delta": the nominal value and
        ``sqrt(J cov J^T)``)
    quantiles : dict of float -> dict of str -> ndarray   e.g. ``quantiles[0.05]["mode[1].frequency"]``
        (for "delta": of the normal distribution ``N(nominal, std^2)``)
    parameters : tuple of str   the joint parameters propagated (``link[J].<type>.<param>``)
    n_samples : int   draws evaluated (Monte Carlo; 0 for delta)
    failures : tuple of str   messages of draws whose analysis failed (Monte Carlo)
    jacobian : ndarray (m, p) or None   d output / d parameter (delta, scalar outputs in the
        order of ``nominal``)
    seed : int or None
    samples : dict of str -> ndarray (n_ok, ...) or None   the per-draw outputs (Monte Carlo
        with ``keep=True``)
    """

    method: str
    nominal: dict[str, Array]
    mean: dict[str, Array]
    std: dict[str, Array]
    quantiles: dict[float, dict[str, Array]]
    parameters: tuple[str, ...]
    n_samples: int = 0
    failures: tuple[str, ...] = ()
    jacobian: Array | None = field(default=None, repr=False)
    seed: int | None = None
    samples: dict[str, Array] | None = field(default=None, repr=False)

    @property
    def outputs(self) -> list[str]:
        """Output names."""
        return list(self.nominal)

    def interval(self, name: str, lo: float = 0.05, hi: float = 0.95) -> tuple[float, float]:
        """The ``[lo, hi]`` quantile interval of a scalar output."""
        return float(self.quantiles[lo][name]), float(self.quantiles[hi][name])

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready: per output its nominal, mean, std and quantiles (``"q05"``, ``"q95"``)."""
        outs: dict[str, Any] = {}
        for name in self.nominal:
            d = {"nominal": _json(self.nominal[name]), "mean": _json(self.mean[name]),
                 "std": _json(self.std[name])}
            for q, vals in self.quantiles.items():
                d[f"q{round(100 * q):02d}"] = _json(vals[name])
            outs[name] = d
        return {"method": self.method, "parameters": list(self.parameters),
                "n_samples": self.n_samples, "n_failed": len(self.failures),
                "failures": list(self.failures[:20]), "seed": self.seed, "outputs": outs}
