"""Reference states of a joint: the static state under a 1 g preload (Earth) and unloaded (space).

A joint that carries the weight ``P`` [N] of what hangs on it rests where its static force
balances that load (the paper's "Earth IC", Fig. 13)::

    f(x0, 0) = P_eff,     P_eff = P (1 - offload)

(``offload`` is the fraction of the weight an off-loading suspension carries).  In orbit the
load is zero ("Space IC"): ``f(x0, 0) = 0``, which is ``x0 = 0`` for a law without offset.

Friction makes the static state a *set*.  With ideal Coulomb terms (``v_slip = 0``) of total
level ``F = sum fc``, the force at rest can take any value in ``[g(x) - F, g(x) + F]``, where
``g(x) = f(x, 0)`` is the rest of the law at rest, so every ``x`` with ``|g(x) - P_eff| <= F``
(the stick band) is a static state.  It is reported as an interval, together with the
representative state used for linearization:

* ``rule="centre"`` (default): ``g(x0) = P_eff``, friction carrying nothing -- where the joint
  settles after it has been shaken (the mid-band state, and the only one a table can show);
* ``rule="loaded"``: where the joint stops when the load is applied slowly from rest: the
  unloaded state itself if friction can hold the load there, else the band end nearer it.

With microslip (``v_slip > 0``) the law has no true stick: at rest it creeps until
``g(x0) = P_eff``, so the state is a point; the band an ideal Coulomb joint would have is still
reported (``set_valued`` False).

Examples
--------
>>> from joints.laws.surface import Surface
>>> from joints.laws.terms import Linear, Coulomb
>>> s = Surface((Linear(k=8000.0), Coulomb(fc=4.0)))
>>> e = earth_state(s, preload=19.62, offload=0.5)
>>> round(e.x0, 9), [round(b, 9) for b in e.band], e.set_valued
(0.00122625, [0.00072625, 0.00172625], True)
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy.optimize import brentq

from joints.errors import InputError
from joints.laws.surface import Surface
from joints.laws.terms import Coulomb
from joints.linearize.linearization import (
    Law,
    Linearization,
    _check_law,
    _finite,
    secant,
    tangent,
    valid_range,
)

RULES = ("centre", "loaded")
#: how far an unbounded search for a static state goes [m] when the law states no valid range
SEARCH_LIMIT = 1.0e3
_SEARCH_START = 1.0e-9
_SAMPLES = 4001


@dataclass(frozen=True)
class StaticState:
    """A static (v = 0) state of a joint under a load.

    Parameters
    ----------
    x0 : float  [m]   the representative state used for linearization (see ``rule``)
    load : float  [N]   the load carried, ``f(x0, 0) = load`` (within the friction band)
    band : (float, float)  [m]   every x the joint can rest at under the load: the stick band
        of ideal friction, ``(x0, x0)`` without friction
    set_valued : bool   True when the law holds the load over a band (ideal Coulomb terms)
    friction : float  [N]   total Coulomb level (ideal and microslip terms)
    rule : str   how x0 was chosen within the band
    stable : bool   tangent stiffness at x0 is >= 0 (a static state a structure can rest at)
    message : str   notes ("" when all is well)
    """

    x0: float
    load: float
    band: tuple[float, float]
    set_valued: bool = False
    friction: float = 0.0
    rule: str = "centre"
    stable: bool = True
    message: str = ""

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready form."""
        return {"x0": self.x0, "load": self.load, "band": list(self.band), "set_valued": self.set_valued,
                "friction": self.friction, "rule": self.rule, "stable": self.stable, "message": self.message}


def _friction(law: Law) -> tuple[float, float]:
    """(ideal, microslip) total Coulomb levels [N] of a surface; a table shows neither."""
    if not isinstance(law, Surface):
        return 0.0, 0.0
    coul = [t for t in law.terms if t.type == "coulomb" and isinstance(t, Coulomb)]
    ideal = sum(t.fc for t in coul if t.v_slip == 0.0)
    slip = sum(t.fc for t in coul if t.v_slip > 0.0)
    return float(ideal), float(slip)


def _domain(law: Law, x_range: tuple[float, float] | None) -> tuple[float, float] | None:
    if x_range is not None:
        lo, hi = (_finite("x_range[0]", x_range[0]), _finite("x_range[1]", x_range[1]))
        if not lo < hi:
            raise InputError(f"x_range must have min < max, got {x_range!r}")
        return lo, hi
    rng = valid_range(law)
    return None if rng is None else (float(rng[0][0]), float(rng[0][1]))


def _grid(lo: float, hi: float, start: float) -> np.ndarray:
    """Sample points on [lo, hi]: uniform, plus geometric about ``start`` (fine near it)."""
    tiny = 1e-9 * (hi - lo)
    parts = [np.linspace(lo, hi, _SAMPLES)]
    if hi - start > tiny:
        parts.append(start + np.geomspace(tiny, hi - start, _SAMPLES // 2))
    if start - lo > tiny:
        parts.append(start - np.geomspace(tiny, start - lo, _SAMPLES // 2))
    parts.append(np.array([start]))
    return np.unique(np.clip(np.concatenate(parts), lo, hi))


def _crossings(h: Any, xs: np.ndarray) -> list[float]:
    """All roots of h found between the sample points ``xs``, refined by Brent's method."""
    ys = np.asarray(h(xs), float)
    roots = [float(x) for x in xs[ys == 0.0]]
    s = np.sign(ys)
    for i in np.flatnonzero(s[:-1] * s[1:] < 0):
        roots.append(float(brentq(h, xs[i], xs[i + 1], xtol=1e-15 * max(1.0, abs(xs[i])), rtol=1e-14)))
    return sorted(roots)


def _unbounded_domain(g: Any, load: float, band: float, start: float) -> tuple[float, float]:
    """A symmetric interval about ``start`` wide enough to hold the state and its band.

    Grows geometrically until the law exceeds ``load + band`` on the right and falls below
    ``load - band`` on the left (a restoring law), or reaches :data:`SEARCH_LIMIT`.
    """
    L = _SEARCH_START
    while L < SEARCH_LIMIT:
        if float(g(start + L)) > load + band and float(g(start - L)) < load - band:
            return start - 2.0 * L, start + 2.0 * L
        L *= 2.0
    return start - SEARCH_LIMIT, start + SEARCH_LIMIT


def static_force(law: Law, x: Any) -> Any:
    """Force [N] of a law at rest at ``x`` [m], laws with memory on their virgin loading curve
    (``x`` applied slowly from rest: the path the product takes for a 1 g state)."""
    if isinstance(law, Surface) and any(t.N_STATES for t in law.terms):
        xa = np.asarray(x, float)
        out = np.zeros(xa.shape)
        for t in law.terms:
            out = out + (t.static_force(xa) if t.N_STATES else t.force(xa, 0.0 * xa))
        return out
    return np.asarray(law.force(x, 0.0), float)


def static_state(law: Law, load: float, *, rule: str = "centre", start: float = 0.0,
                 x_range: tuple[float, float] | None = None, what: str | None = None) -> StaticState:
    """The static state of a joint carrying ``load``: ``f(x0, 0) = load`` (see module docstring).

    Parameters
    ----------
    law : Surface, Table or JointLaw
    load : float  [N]   force the joint carries at rest
    rule : str   "centre" or "loaded": which state of a friction band is the representative
    start : float  [m]   the state the load is applied from; of several roots, the nearest
    x_range : (float, float), optional  [m]   search range; default the law's valid range
        (unbounded search up to :data:`SEARCH_LIMIT` when the law states none)
    what : str, optional   the load as error messages name it (default "load <value> N")

    Raises
    ------
    InputError
        When the joint cannot carry the load within the range (the message names the load,
        the range and the force the joint can give there).
    """
    _check_law(law)
    load = _finite("load", load)
    what = what or f"load {load:g} N"
    start = _finite("start", start)
    if rule not in RULES:
        raise InputError(f"rule must be one of {RULES}, got {rule!r}")
    ideal, slip = _friction(law)

    def g(x: Any) -> Any:
        # at rest every Coulomb term (sign(0) = 0, or the microslip ramp) gives no force,
        # so the law itself is the non-friction part g(x); a law with memory is taken on its
        # virgin loading curve (the load ramped on slowly from rest: Term.static_force)
        return static_force(law, x)

    dom = _domain(law, x_range)
    bounded = dom is not None
    if dom is None:
        dom = _unbounded_domain(g, load, ideal + slip, start)
    lo, hi = dom
    start_c = min(max(start, lo), hi)
    xs = _grid(lo, hi, start_c)
    gs = g(xs)
    notes: list[str] = []
    # Loading from ``start`` moves the joint along its law towards the load (to larger x for a
    # law whose force grows with x at the start): the state is the first crossing on that
    # side.  Roots on the other side (a softening law's unstable branch) are not reached.
    memory = isinstance(law, Surface) and any(t.N_STATES for t in law.terms)
    # a law with memory: its initial loading slope (the force itself needs the states)
    k_start = float(law.dfdx(start_c, 0.0)) if memory else tangent(law, start_c, 0.0).k
    if math.isfinite(k_start) and k_start != 0.0:
        trend = math.copysign(1.0, k_start)
    else:  # flat or kinked at the start (inside a deadband): the law's trend over the range
        trend = 1.0 if gs[-1] >= gs[0] else -1.0
    need = load - float(g(start_c))
    roots = _crossings(lambda x: g(x) - load, xs)
    if need == 0.0:
        side = roots
    elif need * trend > 0.0:
        side = [r for r in roots if r >= start_c]
    else:
        side = [r for r in roots if r <= start_c]
    if side:
        centre = min(side, key=lambda r: abs(r - start_c))
    else:
        reach = xs >= start_c if need * trend > 0.0 else xs <= start_c
        miss = np.where(reach, np.abs(gs - load), np.inf)
        i = int(np.argmin(miss))
        if miss[i] > ideal:
            where = f"the valid range x in [{lo:g}, {hi:g}] m" if bounded else f"|x| <= {SEARCH_LIMIT:g} m"
            fr = f" with +-{ideal:g} N of friction" if ideal else ""
            span = gs[reach]
            most = (f"at most {float(np.max(span)):g} N" if load > float(g(start_c))
                    else f"at least {float(np.min(span)):g} N")
            raise InputError(f"{what} cannot be carried by the joint within {where}: loaded from "
                             f"x={start_c:g} m, f(x, 0) reaches {most}{fr}")
        centre = float(xs[i])
        if miss[i] > 0.0:
            notes.append("the law alone cannot reach the load in range: friction holds the rest")
    band = (centre, centre)
    if ideal > 0.0 or slip > 0.0:
        F = ideal + slip
        xb = np.unique(np.concatenate([xs, [centre]]))
        ends = _crossings(lambda x: np.abs(g(x) - load) - F, xb)
        left = [r for r in ends if r < centre]
        right = [r for r in ends if r > centre]
        band = (max(left) if left else lo, min(right) if right else hi)
        if not left or not right:
            notes.append("the friction band reaches the end of the search range")
        if slip > 0.0 and ideal == 0.0:
            notes.append(f"microslip friction ({slip:g} N) creeps to x0 at rest; an ideal Coulomb joint "
                         f"could rest anywhere in [{band[0]:g}, {band[1]:g}] m")
    set_valued = ideal > 0.0
    x0 = centre
    if set_valued and rule == "loaded":
        # loaded slowly from rest, the joint stays put while friction can hold the load
        if band[0] <= start_c <= band[1]:
            x0 = start_c
        else:
            x0 = band[0] if abs(band[0] - start_c) <= abs(band[1] - start_c) else band[1]
    if not set_valued:
        band = (x0, x0) if slip == 0.0 else band
    k0 = float(law.dfdx(x0, 0.0))
    stable = not (k0 < 0.0)
    if not stable:
        notes.append(f"tangent stiffness {k0:g} N/m < 0 at x0: the state is unstable")
    return StaticState(x0, load, (float(band[0]), float(band[1])), set_valued, ideal + slip, rule, stable,
                       "; ".join(notes))


def space_state(law: Law, *, rule: str = "centre") -> StaticState:
    """The unloaded (orbit) state: ``f(x0, 0) = 0`` nearest ``x = 0`` (``x0 = 0`` without offset)."""
    return static_state(law, 0.0, rule=rule, what="zero load (orbit)")


def earth_state(law: Law, preload: float, offload: float = 0.0, *, rule: str = "centre",
                start: float | None = None) -> StaticState:
    """The 1 g state: ``f(x0, 0) = preload (1 - offload)``.

    Parameters
    ----------
    preload : float  [N]   the weight the joint carries in 1 g (signed along the joint's x)
    offload : float   fraction 0..1 of it carried by an off-loading suspension
    start : float, optional  [m]   state the load is applied from (default: the space state)
    """
    off = _finite("offload", offload)
    if not 0.0 <= off <= 1.0:
        raise InputError(f"offload must be within 0..1, got {offload!r}")
    P = _finite("preload", preload)
    if start is None:
        start = space_state(law).x0
    return static_state(law, P * (1.0 - off), rule=rule, start=start,
                        what=f"preload {P:g} N" + (f" (offload {off:g}: load {P * (1 - off):g} N)"
                                                   if off else ""))


@dataclass(frozen=True)
class StateLinearization:
    """The linearizations of a joint about one reference state.

    Parameters
    ----------
    name : str   "earth" or "space"
    state : StaticState
    tangent : Linearization
    secant : Linearization or None   (when an amplitude and frequency were given)
    """

    name: str
    state: StaticState
    tangent: Linearization
    secant: Linearization | None = None

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready form: ``{"x0", "tangent", "secant", "state"}``."""
        return {"x0": self.state.x0, "tangent": self.tangent.to_dict(),
                "secant": None if self.secant is None else self.secant.to_dict(),
                "state": self.state.to_dict()}


@dataclass(frozen=True)
class EarthSpace:
    """A joint linearized about its 1 g and its orbit state, side by side.

    Parameters
    ----------
    earth, space : StateLinearization
    preload : float  [N]
    offload : float
    """

    earth: StateLinearization
    space: StateLinearization
    preload: float
    offload: float

    def differences(self) -> dict[str, Any]:
        """Earth minus space: ``{"x0": m, "tangent": {"k", "c"}, "secant": {"k", "c", ...}}``."""
        def diff(a: Linearization | None, b: Linearization | None, keys: tuple[str, ...]) -> Any:
            if a is None or b is None:
                return None
            out = {}
            for key in keys:
                va, vb = getattr(a, key), getattr(b, key)
                d = None if va is None or vb is None else va - vb
                out[key] = None if d is None or not math.isfinite(d) else d
            return out
        return {"x0": self.earth.state.x0 - self.space.state.x0,
                "tangent": diff(self.earth.tangent, self.space.tangent, ("k", "c")),
                "secant": diff(self.earth.secant, self.space.secant,
                               ("k", "c", "energy_per_cycle", "loss_factor"))}

    def replace(self, **changes: Any) -> EarthSpace:
        """A copy with fields changed (``dataclasses.replace``)."""
        return dataclasses.replace(self, **changes)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready form: ``{"earth": {..}, "space": {..}, "difference": {..}, ...}``."""
        return {"earth": self.earth.to_dict(), "space": self.space.to_dict(),
                "difference": self.differences(), "preload": self.preload, "offload": self.offload}


def linearize_at(law: Law, state: StaticState, name: str, amplitude: float | None = None,
                 frequency: float | None = None) -> StateLinearization:
    """Tangent (at ``(state.x0, 0)``) and, given an amplitude and frequency, secant about a state."""
    sec = None if amplitude is None else secant(law, state.x0, amplitude, _need_freq(frequency))
    return StateLinearization(name, state, tangent(law, state.x0, 0.0), sec)


def _need_freq(frequency: float | None) -> float:
    if frequency is None:
        raise InputError("a secant needs a frequency [Hz] with the amplitude")
    return frequency


def earth_vs_space(law: Law, preload: float, offload: float = 0.0, amplitude: float | None = None,
                   frequency: float | None = None, *, rule: str = "centre") -> EarthSpace:
    """Linearize a joint about its 1 g state (preload) and its orbit state, side by side.

    Parameters
    ----------
    law : Surface, Table or JointLaw
    preload : float  [N]   weight the joint carries in 1 g
    offload : float   fraction 0..1 carried by an off-loading suspension
    amplitude : float, optional  [m]   for the secants (with ``frequency``)
    frequency : float, optional  [Hz]
    rule : str   representative state within a friction band ("centre" or "loaded")

    Examples
    --------
    >>> from joints.laws.surface import Surface
    >>> from joints.laws.terms import Linear, Cubic
    >>> es = earth_vs_space(Surface((Linear(k=8000.0), Cubic(k3=4.5e9))), preload=19.62)
    >>> round(es.space.tangent.k, 6), es.earth.tangent.k > es.space.tangent.k
    (8000.0, True)
    """
    if amplitude is not None and frequency is None:
        raise InputError("a secant needs a frequency [Hz] with the amplitude")
    space = space_state(law, rule=rule)
    earth = earth_state(law, preload, offload, rule=rule, start=space.x0)
    return EarthSpace(linearize_at(law, earth, "earth", amplitude, frequency),
                      linearize_at(law, space, "space", amplitude, frequency),
                      float(preload), float(offload))
