"""Static equilibrium of a boom under gravity: the 1 g ("Earth IC") and orbit ("Space IC") states.

The chain is statically determinate.  Node ``i`` carries its weight ``m_i g_eff`` (+x,
outward) and a static external force ``F_i``; link ``j`` pushes ``-f_j`` on node ``j`` and
``+f_j`` on node ``j-1``, so the balance of nodes ``j..N`` gives the load through link ``j``

    P_j = sum_{i >= j} (m_i g_eff + F_i)                                         [N]

and each link's state solves one scalar equation, ``f_j(d_j, 0) = P_j``
(:func:`joints.linearize.reference.static_state`: a bracketed root of the law at rest), exact and
robust.  Node positions are ``x_i = sum_{j <= i} d_j`` relative to the base.

**Set-valued friction.**  At rest an ideal Coulomb term can carry any force in
``[-fc, fc]``, so a link with friction rests anywhere in its *stick band*
``{d : |g(d) - P| <= Fc}`` (``g`` the law without friction at ``v = 0``, ``Fc`` the sum of
the Coulomb levels).  Each link reports the band and the representative state that is
linearized about, chosen by ``rule`` (:mod:`joints.linearize.reference`): ``"centre"`` (default,
``g(d) = P``, friction carrying nothing: where a joint settles once it has been shaken, as in
a vibration test) or ``"loaded"`` (the band's end nearer ``d = 0``: the load applied slowly
from rest).  Microslip friction (``v_slip > 0``) creeps at rest, so its state is a point.

**Free base in 1 g.**  A free base (a spacecraft) cannot be in equilibrium under gravity by
itself; in a 1 g test it is taken as *held by the test fixture* (statically: the fixture
carries the total weight, reported as ``base_reaction``; dynamically the fixture is taken as
soft, like a suspension far below the boom's modes, so the modes keep the free base).  In
orbit a free base needs zero net external force.

Examples
--------
>>> from joints.laws.surface import Surface
>>> from joints.laws.terms import Linear, Coulomb
>>> from structure.boom import Boom, Link
>>> boom = Boom((1.0,), (Link(Surface((Linear(k=1000.0), Coulomb(fc=2.0)))),), g=9.81)
>>> eq = equilibrium(boom)
>>> round(float(eq.load[0]), 6), round(float(eq.d[0]), 6)
(9.81, 0.00981)
>>> [round(b, 6) for b in eq.links[0].band]
[0.00781, 0.01181]
>>> round(float(equilibrium(boom, rule="loaded").d[0]), 6)
0.00781
"""

from __future__ import annotations

import functools
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from joints.errors import InputError
from joints.laws.surface import Surface
from joints.laws.table import Table
from joints.linearize.reference import RULES, StaticState, static_state
from structure.boom import Boom

Array = NDArray[np.float64]


@dataclass(frozen=True)
class Equilibrium:
    """Static state of a boom.

    Parameters
    ----------
    links : tuple of joints.linearize.reference.StaticState   link ``j`` is ``links[j-1]``: its
        representative ``x0`` (here the link displacement ``d_j`` [m]), ``load`` [N], stick
        ``band`` [m], ``friction`` [N], ``rule``, ``stable``, ``message``
    x : ndarray (N,)  [m]   node positions relative to the base, ``x_i = sum_{j<=i} d_j``
    g_eff : float  [m/s^2]   the net gravity used
    f_ext : ndarray (N,)  [N]   the static external forces used
    base_reaction : float  [N]   force the fixture (or the fixed base) applies on the base;
        for a free base in 1 g it includes the base's own weight
    rule : str   how the representative state of a stick band was chosen
    """

    links: tuple[StaticState, ...]
    x: Array
    g_eff: float
    f_ext: Array
    base_reaction: float
    rule: str = "centre"

    @property
    def d(self) -> Array:
        """Representative link displacements ``d_j`` (N,) [m]."""
        return np.array([lk.x0 for lk in self.links])

    @property
    def load(self) -> Array:
        """Link loads ``P_j`` (N,) [N]."""
        return np.array([lk.load for lk in self.links])

    @property
    def bands(self) -> Array:
        """Stick bands (N, 2) [m]: ``bands[j-1] = (lo, hi)`` of link j."""
        return np.array([lk.band for lk in self.links], float).reshape(-1, 2)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready form."""
        return {"g_eff": self.g_eff, "x": self.x.tolist(), "f_ext": self.f_ext.tolist(),
                "base_reaction": self.base_reaction, "rule": self.rule,
                "links": [lk.to_dict() for lk in self.links]}


def _external(boom: Boom, f_ext: ArrayLike | None) -> Array:
    if f_ext is None:
        return np.zeros(boom.n_nodes)
    f = np.asarray(f_ext, dtype=float)
    if f.shape != (boom.n_nodes,) or not np.all(np.isfinite(f)):
        raise InputError(f"f_ext must hold {boom.n_nodes} finite forces [N], got {f_ext!r}")
    return f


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


@functools.lru_cache(maxsize=1024)
def _cached_state(law: Surface, load: float, rule: str, what: str) -> StaticState:
    return static_state(law, load, rule=rule, what=what)


def _link_state(law: Surface | Table, load: float, rule: str, what: str) -> StaticState:
    """A link's static state; memoized for surfaces (frozen, hashable by their parameters),
    since a sweep or a Monte Carlo run solves the same unchanged links' states again and
    again (the link loads do not depend on the joints)."""
    if isinstance(law, Surface):
        return _cached_state(law, load, rule, what)
    return static_state(law, load, rule=rule, what=what)


def equilibrium(boom: Boom, f_ext: ArrayLike | None = None, rule: str = "centre") -> Equilibrium:
    """Static equilibrium of a boom under its gravity and static external forces.

    Parameters
    ----------
    boom : Boom   its ``g_eff`` is used; ``boom.in_orbit()`` gives the orbit state
    f_ext : array (N,), optional  [N]   static external force on each node
    rule : str   representative state of a stick band: "centre" or "loaded" (module notes)

    Returns
    -------
    Equilibrium

    Raises
    ------
    InputError
        A link that cannot carry its load (the message names the link and the load), or a
        free base without gravity under a net external force (no static state exists).
    """
    if rule not in RULES:
        raise InputError(f"rule must be one of {RULES}, got {rule!r}")
    f = _external(boom, f_ext)
    loads = link_loads(boom, f)
    if boom.base == "free" and boom.g_eff == 0.0:
        net = float(np.sum(f))
        if abs(net) > 1e-12 * max(1.0, float(np.sum(np.abs(f)))):
            raise InputError(f"{boom.source}: a free base without gravity has no static state under "
                             f"a net external force ({net:g} N)")
    links = tuple(_link_state(lk.law, float(P), rule, f"{boom.source}: link {j}: static load "
                                                   f"{float(P):g} N")
                  for j, (lk, P) in enumerate(zip(boom.links, loads, strict=True), start=1))
    x = np.cumsum([lk.x0 for lk in links])
    base_weight = boom.base_mass * boom.g_eff if boom.base == "free" and boom.base_mass else 0.0
    reaction = -(float(loads[0]) + base_weight)
    return Equilibrium(links, x, boom.g_eff, f, reaction, rule)


def reference_state(boom: Boom, state: str, f_ext: ArrayLike | None = None,
                    rule: str = "centre") -> Equilibrium:
    """The 1 g (``"earth"``: the boom's gravity) or ``"orbit"`` (no gravity) static state."""
    if state == "earth":
        return equilibrium(boom, f_ext, rule)
    if state == "orbit":
        return equilibrium(boom.in_orbit(), f_ext, rule)
    raise InputError(f"state must be 'earth' or 'orbit', got {state!r}")
