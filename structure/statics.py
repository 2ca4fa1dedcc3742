"""Static equilibrium of a boom under gravity: the 1 g ("Earth IC") and orbit ("Space IC") states.

The chain is statically determinate.  Node ``i`` carries its weight ``m_i g_eff`` (+x,
outward) and a static external force ``F_i``; link ``j`` pushes ``-f_j`` on node ``j`` and
``+f_j`` on node ``j-1``, so the balance of nodes ``j..N`` gives the load through link ``j``

    P_j = sum_{i >= j} (m_i g_eff + F_i)                                         [N]

and each link's state solves one scalar equation, ``f_j(d_j, 0) = P_j`` (a bracketed root
find polished by Newton on ``law.force``, ``law.dfdx``), exact and robust.  Node positions
are ``x_i = sum_{j <= i} d_j`` relative to the base.

**Set-valued friction.**  At rest a Coulomb term (with or without a microslip ramp) can
carry any force in ``[-fc, fc]``, so the rest force of a surface law is a set,
``f(d, 0) in [g(d) - Fc, g(d) + Fc]`` with ``g`` the non-friction terms at ``v = 0`` and
``Fc`` the sum of the Coulomb levels.  The static state of such a link is the *stick band*
``{d : P - Fc <= g(d) <= P + Fc}`` (also a band without friction where ``g`` is flat, as
inside a deadband at zero load).  As the representative state -- the one linearized about --
we take the state reached by applying the load quasi-statically from the undeformed,
unloaded joint (``d = 0``): ``d = 0`` if the joint can hold the load there, otherwise the
point where ``g`` first reaches ``P - Fc`` (loading up) or ``P + Fc`` (loading down).  For a
monotone ``g`` that is the point of the band nearest ``d = 0``.  A lookup table is
single-valued at ``v = 0`` (bilinear interpolation averages the cells on either side of a
friction step), so a table link's band is the point where the table's rest force is ``P``.

**Free base in 1 g.**  A free base (a spacecraft) cannot be in equilibrium under gravity by
itself; in a 1 g test it is taken as *held by the test fixture* (statically: the fixture
carries the total weight, reported as ``base_reaction``; dynamically the fixture is taken as
soft, so the modes keep the free base).  In orbit a free base needs zero net external force.

Examples
--------
>>> from joints.surface import Surface
>>> from joints.terms import Linear, Coulomb
>>> from structure.boom import Boom, Link
>>> boom = Boom((1.0,), (Link(Surface((Linear(k=1000.0), Coulomb(fc=2.0)))),), g=9.81)
>>> eq = equilibrium(boom)
>>> round(float(eq.links[0].load), 6), round(eq.links[0].d, 6)
(9.81, 0.00781)
>>> [round(b, 6) for b in eq.links[0].band]
[0.00781, 0.01181]
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.optimize import brentq

from joints.errors import InputError, NumericalError, OutOfRangeError
from joints.surface import Surface
from joints.table import Table
from structure.boom import Boom

Array = NDArray[np.float64]

#: first trial step of the outward search [m], and where it gives up [m]
_STEP0 = 1e-9
_D_MAX = 1e3
#: the loading-path rule, stated on every result
REPRESENTATIVE_RULE = ("state reached by loading quasi-statically from d = 0 "
                       "(for a monotone law: the point of the stick band nearest d = 0)")


@dataclass(frozen=True)
class LinkStatic:
    """Static state of one link.

    Parameters
    ----------
    load : float  [N]   the force the link carries, ``P_j``
    d : float  [m]   representative relative displacement (linearized about)
    band : (float, float)  [m]   the stick band: every ``d`` that carries ``load`` at rest
        (``(d, d)`` when the state is unique; ``-inf`` / ``inf`` when unbounded; a table's
        band stops at the edge of its measured range)
    friction : float  [N]   sum of the Coulomb levels ``Fc`` that make the rest force a set
    friction_force : float  [N]   the friction's share at ``d``: ``P - g(d)``, within ``[-Fc, Fc]``
    residual : float  [N]   ``f(d, 0) - P`` outside the friction set (0 when inside it)
    in_range : bool or None   ``d`` lies in the law's identified range (None: range not stated)
    """

    load: float
    d: float
    band: tuple[float, float]
    friction: float
    friction_force: float
    residual: float
    in_range: bool | None

    @property
    def sticks(self) -> bool:
        """True when the static state is a band (set-valued) rather than a point."""
        return self.band[1] > self.band[0]

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready form (an unbounded band edge is ``null``)."""
        return {"load": self.load, "d": self.d,
                "band": [b if math.isfinite(b) else None for b in self.band],
                "friction": self.friction, "friction_force": self.friction_force,
                "residual": self.residual, "in_range": self.in_range}


@dataclass(frozen=True)
class Equilibrium:
    """Static state of a boom.

    Parameters
    ----------
    links : tuple of LinkStatic   link ``j`` is ``links[j-1]``
    x : ndarray (N,)  [m]   node positions relative to the base, ``x_i = sum_{j<=i} d_j``
    g_eff : float  [m/s^2]   the net gravity used
    f_ext : ndarray (N,)  [N]   the static external forces used
    base_reaction : float  [N]   force the fixture (or the fixed base) applies on the base;
        for a free base in 1 g it includes the base's own weight
    rule : str   how the representative point of a stick band was chosen
    """

    links: tuple[LinkStatic, ...]
    x: Array
    g_eff: float
    f_ext: Array
    base_reaction: float
    rule: str = REPRESENTATIVE_RULE

    @property
    def d(self) -> Array:
        """Representative link displacements (N,) [m]."""
        return np.array([lk.d for lk in self.links])

    @property
    def load(self) -> Array:
        """Link loads (N,) [N]."""
        return np.array([lk.load for lk in self.links])

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready form."""
        return {"g_eff": self.g_eff, "x": self.x.tolist(), "f_ext": self.f_ext.tolist(),
                "base_reaction": self.base_reaction, "rule": self.rule,
                "links": [lk.to_dict() for lk in self.links]}


def link_loads(boom: Boom, f_ext: ArrayLike | None = None) -> Array:
    """Static load through every link, ``P_j = sum_{i >= j} (m_i g_eff + F_i)`` [N].

    Parameters
    ----------
    boom : Boom
    f_ext : array (N,), optional  [N]   static external force on each node (+x outward)
    """
    f = _external(boom, f_ext)
    w = np.asarray(boom.masses) * boom.g_eff + f
    return np.cumsum(w[::-1])[::-1]


def _external(boom: Boom, f_ext: ArrayLike | None) -> Array:
    if f_ext is None:
        return np.zeros(boom.n_nodes)
    f = np.asarray(f_ext, dtype=float)
    if f.shape != (boom.n_nodes,) or not np.all(np.isfinite(f)):
        raise InputError(f"f_ext must hold {boom.n_nodes} finite forces [N], got {f_ext!r}")
    return f


def _rest_law(law: Surface | Table) -> tuple[Any, float, tuple[float, float] | None, tuple[float, float]]:
    """The single-valued rest force g(d), the friction level Fc, the valid range, the search domain."""
    if isinstance(law, Table):
        # beyond the range a clamped table is flat and an "error" table is undefined, so the
        # search stays inside; a linearly extrapolated table may be followed outward
        dom = law.x_range if law.extrapolation != "linear" else (-_D_MAX, _D_MAX)

        def g_table(d: float) -> float:
            return float(law.force(d, 0.0))

        return g_table, 0.0, law.x_range, dom
    fc = sum(t.fc for t in law.terms if t.type == "coulomb")
    rest = Surface(tuple(t for t in law.terms if t.type != "coulomb"))

    def g_surface(d: float) -> float:
        return float(rest.force(d, 0.0))

    return g_surface, float(fc), (law.valid[0] if law.valid else None), (-_D_MAX, _D_MAX)


def _slope(law: Surface | Table, d: float) -> float:
    return float(law.dfdx(d, 0.0))


def _first_reach(g: Any, target: float, start: float, direction: float,
                 dom: tuple[float, float]) -> tuple[float, float] | None:
    """Bracket of the first point from ``start`` along ``direction`` where g crosses ``target``.

    ``g(start)`` is on the side ``-direction`` of the target (below it for +1).
    Returns (a, b) with the crossing between, or None if the domain ends first.
    """
    sign = 1.0 if (g(start) < target) else -1.0
    prev, h = start, _STEP0
    while True:
        cur = start + direction * h
        clipped = min(max(cur, dom[0]), dom[1])
        if sign * (g(clipped) - target) >= 0:
            return (prev, clipped)
        if clipped != cur or h > _D_MAX:
            return None
        prev, h = clipped, 2.0 * h


def _solve(g: Any, law: Surface | Table, target: float, bracket: tuple[float, float]) -> float:
    """The crossing g(d) = target inside a bracket, to machine precision (Brent, then Newton)."""
    a, b = bracket
    if g(b) == target:
        return b
    d = brentq(lambda s: g(s) - target, a, b, xtol=1e-300, rtol=4 * np.finfo(float).eps,
               maxiter=500)
    lo, hi = min(a, b), max(a, b)
    r = abs(g(d) - target)
    for _ in range(4):  # Newton polish on the law's own slope, kept only while it helps
        s = _slope(law, d)
        if not (s > 0 and math.isfinite(s)):
            break
        dn = d - (g(d) - target) / s
        rn = abs(g(dn) - target) if lo <= dn <= hi else math.inf
        if rn >= r:
            break
        d, r = dn, rn
    return d


def _edge(g: Any, lo: float, hi: float, tol: float, start: float, direction: float,
          dom: tuple[float, float]) -> float:
    """Where the band ``lo - tol <= g <= hi + tol`` ends, searching from ``start`` (inside)."""

    def inside(s: float) -> bool:
        return lo - tol <= g(s) <= hi + tol

    prev, h = start, _STEP0
    while True:
        cur = start + direction * h
        clipped = min(max(cur, dom[0]), dom[1])
        if not inside(clipped):
            break
        if clipped != cur or h > _D_MAX:
            # the band reaches the end of the domain: unbounded for an unlimited law
            return direction * math.inf if dom[1] - dom[0] >= 2 * _D_MAX else clipped
        prev, h = clipped, 2.0 * h
    a, b = prev, clipped  # a inside, b outside: bisect on the predicate (flat regions too)
    for _ in range(200):
        m = 0.5 * (a + b)
        if m in (a, b):
            break
        if inside(m):
            a = m
        else:
            b = m
    return a


def static_state(law: Surface | Table, load: float, where: str = "link") -> LinkStatic:
    """Static state of one joint law under a load: solve ``f(d, 0) = P`` with set-valued friction.

    Parameters
    ----------
    law : Surface or Table   the joint law ``f(d, w)`` [N]
    load : float  [N]   the static force ``P`` the link carries (tension +)
    where : str   name used in error messages

    Returns
    -------
    LinkStatic
        The representative ``d`` (loading path from ``d = 0``, see the module notes) and
        the stick band.

    Raises
    ------
    NumericalError
        When the law cannot carry the load anywhere in its domain.
    """
    P = float(load)
    if not math.isfinite(P):
        raise InputError(f"{where}: static load must be finite, got {load!r}")
    g, fc, valid, dom = _rest_law(law)
    lo_t, hi_t = P - fc, P + fc
    start = min(max(0.0, dom[0]), dom[1])
    try:
        g0 = g(start)
        moved = 0.0
        if lo_t <= g0 <= hi_t:
            d = start
        else:
            up = g0 < lo_t
            target = lo_t if up else hi_t
            # a law that rises with d is loaded up along +d; where it falls, along -d
            s0 = _slope(law, start)
            direction = 1.0 if (s0 >= 0) == up else -1.0
            br = _first_reach(g, target, start, direction, dom)
            if br is None:
                br = _first_reach(g, target, start, -direction, dom)
            if br is None:
                friction = f" (friction excluded, Fc = {fc:g} N)" if fc else ""
                raise NumericalError(
                    f"{where}: the law cannot carry the static load {P:g} N: its rest force"
                    f"{friction} does not reach {target:g} N for d in [{dom[0]:g}, {dom[1]:g}] m")
            d = _solve(g, law, target, br)
            moved = d - start
        gd = g(d)
        scale = max(abs(P), fc, abs(gd))
        tol = 64 * np.finfo(float).eps * scale
        sl = _slope(law, d)
        if fc == 0.0 and sl != 0.0:
            band = (d, d)
        else:
            # coming from below, d is where the band begins (and from above where it ends)
            left = d if moved > 0 else _edge(g, lo_t, hi_t, tol, d, -1.0, dom)
            right = d if moved < 0 else _edge(g, lo_t, hi_t, tol, d, 1.0, dom)
            band = (left, right)
    except OutOfRangeError as exc:
        raise NumericalError(f"{where}: static state outside the table's range ({exc})") from None
    # the friction takes what it can of P - g(d); what is left over is the residual
    share = P - gd
    held = float(np.clip(share, -fc, fc))
    residual = held - share
    in_range = None if valid is None else bool(valid[0] <= d <= valid[1])
    return LinkStatic(P, float(d), (float(band[0]), float(band[1])), fc, held, float(residual),
                      in_range)


def equilibrium(boom: Boom, f_ext: ArrayLike | None = None) -> Equilibrium:
    """Static equilibrium of a boom under its gravity and static external forces.

    Parameters
    ----------
    boom : Boom   its ``g_eff`` is used; ``boom.in_orbit()`` gives the orbit state
    f_ext : array (N,), optional  [N]   static external force on each node

    Returns
    -------
    Equilibrium

    Raises
    ------
    InputError
        A free base without gravity under a net external force (no static state exists).
    NumericalError
        A link that cannot carry its load.
    """
    f = _external(boom, f_ext)
    loads = link_loads(boom, f)
    if boom.base == "free" and boom.g_eff == 0.0:
        net = float(np.sum(f))
        if abs(net) > 1e-12 * max(1.0, float(np.sum(np.abs(f)))):
            raise InputError(f"{boom.source}: a free base without gravity has no static state under "
                             f"a net external force ({net:g} N)")
    links = tuple(static_state(lk.law, P, f"{boom.source}: link {j}")
                  for j, (lk, P) in enumerate(zip(boom.links, loads, strict=True), start=1))
    x = np.cumsum([lk.d for lk in links])
    base_weight = boom.base_mass * boom.g_eff if boom.base == "free" and boom.base_mass else 0.0
    reaction = -(float(loads[0]) + base_weight)
    return Equilibrium(links, x, boom.g_eff, f, reaction)


def reference_state(boom: Boom, state: str, f_ext: ArrayLike | None = None) -> Equilibrium:
    """The 1 g (``"earth"``: the boom's gravity) or ``"orbit"`` (no gravity) static state."""
    if state == "earth":
        return equilibrium(boom, f_ext)
    if state == "orbit":
        return equilibrium(boom.in_orbit(), f_ext)
    raise InputError(f"state must be 'earth' or 'orbit', got {state!r}")
