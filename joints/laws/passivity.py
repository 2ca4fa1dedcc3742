"""Energy consistency of a joint law over its valid range: does it ever pump energy in?

A passive joint dissipates: over any closed cycle the work it absorbs is non-negative,
``E = closed integral f dx >= 0``, and its tangent damping ``c = df/dv`` is not negative.  A
fitted law (noise, an over-flexible surface, a table's scatter) can break both, and a
simulation with it then gains energy and may blow up.  :func:`check_energy` looks over the
law's valid range for

* harmonic orbits ``x = x0 + A cos(w t)`` inside the range whose dissipated energy per cycle
  (the secant's ``E = pi c_eq w A^2``) is negative, and
* regions of states where the tangent damping is negative,

and returns each as a warning naming where.  For a table the significance of a negative value
is judged against its uncertainty from the cell statistics (``sigmas`` standard deviations).

Examples
--------
>>> from joints.laws.surface import Surface
>>> from joints.laws.terms import Linear, QuadraticDamping
>>> rng = ((-0.002, 0.002), (-0.2, 0.2))
>>> check_energy(Surface((Linear(k=8000.0, c=2.0),), valid=rng)).ok
True
>>> bad = check_energy(Surface((Linear(k=8000.0, c=2.0), QuadraticDamping(c2=-20.0)), valid=rng))
>>> bad.ok, len(bad.negative_damping) > 0
(False, True)
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from joints.errors import InputError
from joints.laws.table import Table
from joints.linearize.linearization import Law, _check_law, secant, tangent, valid_range

Array = NDArray[np.float64]


@dataclass(frozen=True)
class Region:
    """A connected region of states where the tangent damping is negative.

    Parameters
    ----------
    x : (float, float)  [m]     extent in displacement
    v : (float, float)  [m/s]   extent in velocity
    worst : float  [N s/m]      most negative tangent damping in it
    n_states : int              grid states in it
    """

    x: tuple[float, float]
    v: tuple[float, float]
    worst: float
    n_states: int

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready form."""
        return {"x": list(self.x), "v": list(self.v), "worst": self.worst, "n_states": self.n_states}


@dataclass(frozen=True)
class Orbit:
    """A harmonic orbit whose energy per cycle was checked.

    Parameters
    ----------
    x0 : float  [m]
    amplitude : float  [m]
    frequency : float  [Hz]
    energy_per_cycle : float  [J]
    energy_std : float  [J]
    """

    x0: float
    amplitude: float
    frequency: float
    energy_per_cycle: float
    energy_std: float

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready form (NaN written as null)."""
        def clean(v: float) -> float | None:
            return v if math.isfinite(v) else None
        return {"x0": self.x0, "amplitude": self.amplitude, "frequency": self.frequency,
                "energy_per_cycle": clean(self.energy_per_cycle), "energy_std": clean(self.energy_std)}


@dataclass(frozen=True)
class EnergyCheck:
    """Result of :func:`check_energy`.

    Parameters
    ----------
    ok : bool   no negative dissipation and no negative tangent damping found
    x_range, v_range : (float, float)  [m], [m/s]   the range checked
    n_orbits : int   orbits whose energy per cycle was computed
    min_energy_orbit : Orbit or None   the orbit with the least energy per cycle
    negative_energy : tuple of Orbit   orbits that gain energy (beyond their uncertainty)
    negative_damping : tuple of Region   regions of significantly negative tangent damping
    warnings : tuple of str   one per finding, naming where
    """

    ok: bool
    x_range: tuple[float, float]
    v_range: tuple[float, float]
    n_orbits: int
    min_energy_orbit: Orbit | None
    negative_energy: tuple[Orbit, ...]
    negative_damping: tuple[Region, ...]
    warnings: tuple[str, ...]

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready form."""
        return {"ok": self.ok, "x_range": list(self.x_range), "v_range": list(self.v_range),
                "n_orbits": self.n_orbits,
                "min_energy_orbit": (None if self.min_energy_orbit is None
                                     else self.min_energy_orbit.to_dict()),
                "negative_energy": [o.to_dict() for o in self.negative_energy],
                "negative_damping": [r.to_dict() for r in self.negative_damping],
                "warnings": list(self.warnings)}


def _range(law: Law, x_range: Any, v_range: Any) -> tuple[tuple[float, float], tuple[float, float]]:
    rng = valid_range(law)
    xr = x_range if x_range is not None else (None if rng is None else rng[0])
    vr = v_range if v_range is not None else (None if rng is None else rng[1])
    if xr is None or vr is None:
        raise InputError("energy check: the law states no valid range; give x_range and v_range")
    out = []
    for name, r in (("x_range", xr), ("v_range", vr)):
        try:
            lo, hi = float(r[0]), float(r[1])
        except (TypeError, ValueError, IndexError):
            raise InputError(f"energy check: {name} must be (min, max), got {r!r}") from None
        if not (math.isfinite(lo) and math.isfinite(hi) and lo < hi):
            raise InputError(f"energy check: {name} must be finite with min < max, got {r!r}")
        out.append((lo, hi))
    return out[0], out[1]


def _damping_grid(law: Law, xr: tuple[float, float], vr: tuple[float, float], n: int,
                  sigmas: float) -> tuple[Array, Array, Array, NDArray[np.bool_]]:
    """States (x, v), tangent damping c there, and where c is significantly negative."""
    if isinstance(law, Table):
        # the table's own cells, slopes by the local fit with their uncertainty
        ix = np.flatnonzero((law.x >= xr[0]) & (law.x <= xr[1]))
        iv = np.flatnonzero((law.v >= vr[0]) & (law.v <= vr[1]))
        # a large table: every k-th cell, at most n per axis (each slope is a local fit)
        ix = ix[::max(1, math.ceil(ix.size / n))]
        iv = iv[::max(1, math.ceil(iv.size / n))]
        xs, vs = law.x[ix], law.v[iv]
        c = np.full((xs.size, vs.size), np.nan)
        neg = np.zeros(c.shape, bool)
        for a, i in enumerate(ix):
            for b, j in enumerate(iv):
                if not law.valid[i, j]:
                    continue
                t = tangent(law, float(law.x[i]), float(law.v[j]))
                c[a, b] = t.c
                margin = sigmas * t.c_std if math.isfinite(t.c_std) else 0.0
                neg[a, b] = t.c < -margin and t.c < 0.0
        return xs, vs, c, neg
    xs = np.linspace(xr[0], xr[1], n)
    vs = np.linspace(vr[0], vr[1], n)
    X, V = np.meshgrid(xs, vs, indexing="ij")
    c = np.asarray(law.dfdv(X, V), float)
    scale = float(np.max(np.abs(c))) if c.size else 0.0
    return xs, vs, c, c < -1e-12 * scale


def _regions(xs: Array, vs: Array, c: Array, neg: NDArray[np.bool_]) -> list[Region]:
    from scipy.ndimage import label

    lab, n = label(neg)
    out = []
    for r in range(1, n + 1):
        ii, jj = np.nonzero(lab == r)
        out.append(Region((float(xs[ii.min()]), float(xs[ii.max()])),
                          (float(vs[jj.min()]), float(vs[jj.max()])), float(np.min(c[ii, jj])), int(ii.size)))
    return sorted(out, key=lambda g: g.worst)


def check_energy(law: Law, *, x_range: tuple[float, float] | None = None,
                 v_range: tuple[float, float] | None = None, n_grid: int = 41,
                 n_orbits: tuple[int, int, int] = (5, 5, 4), sigmas: float = 3.0) -> EnergyCheck:
    """Check a law for negative dissipation and negative tangent damping over its valid range.

    Orbits: centres ``x0`` at ``n_orbits[0]`` interior points of the x range, amplitudes
    ``A`` up to the largest that keeps ``x0 +- A`` in range (``n_orbits[1]`` values), peak
    velocities ``A w`` up to the largest that keeps ``|v|`` in range (``n_orbits[2]`` values).
    An orbit gains energy when ``E < -max(sigmas * std(E), 1e-9 pi A^2 (|k_eq| + |c_eq| w))``
    (the second term is far above the quadrature error, so a lossless law is not flagged).
    Damping: ``df/dv`` on an ``n_grid`` x ``n_grid`` grid of states (surfaces), or the local-fit
    slope at the measured cell centres (tables; every k-th cell, at most ``n_grid`` per axis),
    negative beyond ``sigmas`` standard deviations.

    Parameters
    ----------
    law : Surface, Table or JointLaw
    x_range, v_range : (float, float), optional  [m], [m/s]   default: the law's valid range
    n_grid : int   states per axis for the damping check of a surface
    n_orbits : (int, int, int)   centres, amplitudes and peak velocities of the orbits
    sigmas : float   significance of a negative value against its uncertainty

    Returns
    -------
    EnergyCheck
    """
    _check_law(law)
    xr, vr = _range(law, x_range, v_range)
    if int(n_grid) < 2 or any(int(n) < 1 for n in n_orbits):
        raise InputError(f"energy check: n_grid >= 2 and n_orbits >= 1 each, got {n_grid}, {n_orbits}")
    warnings: list[str] = []
    xs, vs, c, neg = _damping_grid(law, xr, vr, int(n_grid), float(sigmas))
    regions = _regions(xs, vs, c, neg)
    for g in regions:
        warnings.append(f"tangent damping df/dv < 0 (down to {g.worst:.4g} N s/m) over x in "
                        f"[{g.x[0]:.4g}, {g.x[1]:.4g}] m, v in [{g.v[0]:.4g}, {g.v[1]:.4g}] m/s: "
                        f"the law pumps energy into motion there")
    orbits: list[Orbit] = []
    bad: list[Orbit] = []
    v_max = min(-vr[0], vr[1])
    if v_max <= 0.0:
        warnings.append(f"v range [{vr[0]:g}, {vr[1]:g}] m/s does not hold v = 0: no harmonic orbit checked")
    else:
        nc, na, nv = (int(n) for n in n_orbits)
        for x0 in xr[0] + (xr[1] - xr[0]) * (np.arange(1, nc + 1) / (nc + 1)):
            a_max = min(x0 - xr[0], xr[1] - x0)
            for A in a_max * np.arange(1, na + 1) / na:
                for V in v_max * np.arange(1, nv + 1) / nv:
                    freq = V / (2.0 * math.pi * A)
                    q = secant(law, float(x0), float(A), float(freq))
                    assert q.energy_per_cycle is not None  # a secant always has it
                    E = float(q.energy_per_cycle)
                    e_std = float(q.energy_std) if q.energy_std is not None else 0.0
                    o = Orbit(float(x0), float(A), float(freq), E, e_std)
                    orbits.append(o)
                    w = 2.0 * math.pi * freq
                    floor = 1e-9 * math.pi * A**2 * (abs(q.k) + abs(q.c) * w)
                    margin = max(sigmas * e_std if math.isfinite(e_std) else 0.0, floor)
                    if E < -margin:
                        bad.append(o)
    if bad:
        xs0 = [o.x0 for o in bad]
        amps = [o.amplitude for o in bad]
        fr = [o.frequency for o in bad]
        worst = min(bad, key=lambda o: o.energy_per_cycle)
        warnings.append(f"{len(bad)} of {len(orbits)} harmonic orbits gain energy (x0 in [{min(xs0):.4g}, "
                        f"{max(xs0):.4g}] m, A in [{min(amps):.4g}, {max(amps):.4g}] m, frequency in "
                        f"[{min(fr):.4g}, {max(fr):.4g}] Hz; worst {worst.energy_per_cycle:.4g} J per cycle "
                        f"at x0={worst.x0:.4g} m, A={worst.amplitude:.4g} m, {worst.frequency:.4g} Hz)")
    least = min(orbits, key=lambda o: o.energy_per_cycle) if orbits else None
    return EnergyCheck(not regions and not bad, xr, vr, len(orbits), least, tuple(bad), tuple(regions),
                       tuple(warnings))
