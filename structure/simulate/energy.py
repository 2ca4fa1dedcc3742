"""Energy balance of a boom's time response: work in = kinetic + joint work (stored + dissipated).

For the chain ``m_i a_i = f_ext_i + m_i g - f_i + f_{i+1}`` (``structure.boom``) the sum of
``v_i`` times each equation gives, with ``w_j = v_j - v_{j-1}`` the link velocity,

    d/dt KE = sum_i f_ext_i v_i + g sum_i m_i v_i - sum_j f_j w_j

so that, integrated from 0 to t,

    W_ext + W_grav = [KE(t) - KE(0)] + sum_j W_j,      W_j = int f_j w_j dt          [J]

The joint work ``W_j`` splits where the law allows it: for a surface into the *stored* part
(its conservative terms: ``k`` of linear and deadband terms, ``k3``, ``f0``; a potential
``U(d)`` exists and ``int f_cons w dt = U(d(t)) - U(d(0))``) and the *dissipated* part (``c`` of
linear and deadband terms, ``fc``, ``c2``; never negative for ``c, fc, c2 >= 0``).  A lookup
table mixes both in its cells, so only its total is known (``unsplit``).

A law with memory (``joints.laws.memory``) stores ``U(z)`` in its internal states: its stored
power ``dU/dt = sum dU/dz_i dz_i`` is booked as stored, the rest of its power ``f w - dU/dt``
(relaxation in a dashpot, slip of a slider: the area of its loops) as dissipated.

The energy stored in the conservative terms is a function of the state, so it is not
integrated: each output's ``U(d)`` is evaluated from its state (:func:`stored_energy`),
exactly.  The memory laws' stored energy, the dissipated and table work and the work in are
integrated by the same RK4 stages as the state
(augmented states, see ``boom_core.h``); the kinetic energy comes from the state.  The
residual of the balance is then the integration error alone: ``O(h^4)`` on smooth laws
(below 1e-6 of the input work at the default step).  On non-smooth laws it is first order:
a *sticking* Coulomb step (``v_slip = 0``) chatters, its relative velocity flipping by ~``h
fc / mu`` each step (``mu`` the reduced mass of the link's two nodes), and books a spurious
dissipation at the rate ~``0.31 h fc^2 / mu``; the stated bound over a run of length ``T`` is

    max |residual| <= 0.4 h T sum_j fc_j^2 / mu_j  +  0.05 (h / 1 s) * energy scale

(the second part for contacts, microslip ramps and table cells; ``tests/closeness.py``).

Examples
--------
>>> from joints.laws.surface import Surface
>>> from joints.laws.terms import Linear, Coulomb
>>> cons, diss = split(Surface((Linear(k=100.0, c=2.0), Coulomb(fc=1.0))))
>>> cons.types(), diss.types()
(['linear'], ['linear', 'coulomb'])
>>> float(potential(Surface((Linear(k=100.0, c=2.0),)), 0.5))
12.5
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from joints.laws.surface import Surface
from joints.laws.table import Table
from joints.laws.terms import Term

Array = NDArray[np.float64]


def split(law: Surface | Table) -> tuple[Surface, Surface] | None:
    """The conservative and dissipative parts of a surface law, or None when unknown.

    Parameters
    ----------
    law : Surface or Table

    Returns
    -------
    (conservative, dissipative) : (Surface, Surface) or None
        ``law.force == conservative.force + dissipative.force`` over the memoryless terms;
        None for a table or a surface with a term type this module does not classify (its
        work stays unsplit).  Terms with internal states are left out of both: their work is
        booked from their stored energy (``Term.stored_power``: stored; the rest of ``f w``:
        dissipated, the hysteretic loss).
    """
    if not isinstance(law, Surface):
        return None
    cons: list[Term] = []
    diss: list[Term] = []
    for t in law.terms:
        if t.N_STATES:
            # a law with memory: its work is split by its states (stored power), not here
            continue
        parts = t.split()
        if parts is None:
            return None
        if parts[0] is not None:
            cons.append(parts[0])
        if parts[1] is not None:
            diss.append(parts[1])
    return Surface(tuple(cons)), Surface(tuple(diss))


def potential(law: Surface, d: ArrayLike) -> Array:
    """Potential energy [J] of a surface's conservative terms at link displacement ``d`` [m].

    ``U(d) = k d^2 / 2 + k2 d^3 / 3 + k3 d^4 / 4 + f0 d + k_c pen(d)^2 / 2`` (``pen``: penetration beyond
    the deadband gap), zero at ``d = 0``; ``dU/dd`` is the conservative force.

    Raises
    ------
    TypeError
        For a table or a surface with a term type without a known potential.
    """
    parts = split(law)
    if parts is None:
        raise TypeError("potential: only surfaces of known term types have a potential")
    d = np.asarray(d, float)
    u = np.zeros(d.shape)
    for t in parts[0].terms:
        u = u + t.potential(d)
    return u


def kinetic(masses: ArrayLike, v: ArrayLike) -> Array:
    """Kinetic energy ``sum_i m_i v_i^2 / 2`` [J] of velocities ``v`` (n, n_dof) [m/s]."""
    m = np.asarray(masses, float)
    v = np.asarray(v, float)
    with np.errstate(over="ignore", invalid="ignore"):   # a diverging run's last outputs: inf
        # m v^2 formed in one temporary (the same operations as m * v**2)
        mv2 = np.square(v)
        mv2 *= m
        return 0.5 * np.sum(mv2, axis=-1)


@dataclass(frozen=True, eq=False)
class Energy:
    """Energy terms of a response, time first, all zero at ``t = 0`` except ``kinetic``.

    Parameters
    ----------
    t : ndarray (n,)  [s]
    work_external : ndarray (n,)  [J]   ``int sum f_ext v dt`` (a free base's support included)
    work_gravity : ndarray (n,)  [J]   ``int g_eff sum m v dt``
    kinetic : ndarray (n,)  [J]   ``sum m v^2 / 2`` from the state (free base included)
    stored : ndarray (n, N)  [J]   per link, work of the conservative surface terms
    dissipated : ndarray (n, N)  [J]   per link, work of the dissipative surface terms
    unsplit : ndarray (n, N)  [J]   per link, work of a table (or unclassified law): total only
    split_known : ndarray (N,) bool   True where the link's work is split
    """

    t: Array
    work_external: Array
    work_gravity: Array
    kinetic: Array
    stored: Array
    dissipated: Array
    unsplit: Array
    split_known: NDArray[np.bool_]

    @property
    def work_in(self) -> Array:
        """Work put in by the external forces and gravity (n,) [J]."""
        return self.work_external + self.work_gravity

    @property
    def joint_work(self) -> Array:
        """Work done on all the links, stored + dissipated + unsplit (n,) [J]."""
        return (self.stored.sum(axis=1) + self.dissipated.sum(axis=1)
                + self.unsplit.sum(axis=1))

    @property
    def residual(self) -> Array:
        """``W_in - (KE - KE(0)) - W_joints`` (n,) [J]; zero for an exact integration."""
        return self.work_in - (self.kinetic - self.kinetic[0]) - self.joint_work

    def scale(self) -> float:
        """Energy scale of the response [J]: the largest of |work in|, KE, |joint work|."""
        parts = [np.abs(self.work_in), self.kinetic, np.abs(self.joint_work)]
        return float(max(np.max(p) for p in parts)) if self.t.size else 0.0

    def closure(self) -> float:
        """Largest residual relative to :meth:`scale` (0 when nothing moves)."""
        s = self.scale()
        return float(np.max(np.abs(self.residual)) / s) if s > 0 else 0.0

    def summary(self) -> dict[str, float]:
        """Final values [J] and the relative closure, JSON-ready."""
        if not self.t.size:
            return {}
        return {
            "work_external": float(self.work_external[-1]),
            "work_gravity": float(self.work_gravity[-1]),
            "kinetic_change": float(self.kinetic[-1] - self.kinetic[0]),
            "stored": float(self.stored[-1].sum()),
            "dissipated": float(self.dissipated[-1].sum()),
            "unsplit": float(self.unsplit[-1].sum()),
            "residual": float(self.residual[-1]),
            "closure": self.closure(),
        }


def stored_energy(laws: Sequence[Surface | Table], d: ArrayLike) -> Array:
    """Energy stored in each link's conservative surface terms [J], counted from the first row.

    ``U_j(d_j(t)) - U_j(d_j(0))`` with ``U_j`` the potential (:func:`potential`) of link j's
    conservative terms; zero for a table or an unclassified surface (its work is booked
    unsplit).  The energy stored in memory laws is accumulated by the integrator instead
    (``M_j`` of ``boom_core.h``): their stored power can jump where a slider starts to slip,
    and integrating it beside their dissipated power keeps the balance closed there.

    Parameters
    ----------
    laws : sequence of Surface or Table   the N links' laws, base outward
    d : array (n, N)  [m]   link displacements

    Returns
    -------
    ndarray (n, N)  [J]
    """
    d = np.asarray(d, float)
    # links often hold one law object, or equal ones: one call for each law (grouped by
    # object first, so that a long boom hashes each distinct law once)
    by_id: dict[int, tuple[Surface, list[int]]] = {}
    for j, law in enumerate(laws):
        if isinstance(law, Surface):
            by_id.setdefault(id(law), (law, []))[1].append(j)
    groups: dict[Surface, list[int]] = {}
    for law, links in by_id.values():
        groups.setdefault(law, []).extend(links)
    u: Array | None = None
    # a diverging run's last outputs may overflow: inf there, as the integrals give
    with np.errstate(over="ignore", invalid="ignore"):
        for law, links in groups.items():
            parts = split(law)
            if parts is None or not parts[0].terms:
                continue
            every = len(links) == d.shape[1]   # one law on every link: no gather, no scatter
            dj = d if every else d[:, np.array(links)]
            uj = np.array(parts[0].terms[0].potential(dj), float)   # its own array
            for t in parts[0].terms[1:]:
                uj += t.potential(dj)
            if every:
                u = uj
            else:
                if u is None:
                    u = np.zeros(d.shape)
                u[:, np.array(links)] = uj
        if u is None:
            return np.zeros(d.shape)
        u -= u[0].copy()
    return u


def from_accumulators(t: ArrayLike, acc: ArrayLike, kinetic_energy: ArrayLike,
                      potential_energy: ArrayLike, split_known: ArrayLike) -> Energy:
    """Energy terms from the accumulators of ``boom_core.h`` (n, 2 + 3 N) and the potentials.

    Parameters
    ----------
    t : array (n,)  [s]
    acc : array (n, 2 + 3 N)  [J]   ``[W_ext, W_grav, D_1..D_N, T_1..T_N, M_1..M_N]``
    kinetic_energy : array (n,)  [J]
    potential_energy : array (n, N)  [J]   :func:`stored_energy` (stored = it + ``M``)
    split_known : array (N,) bool

    Returns
    -------
    Energy
        Its ``dissipated`` and ``unsplit`` are views of ``acc`` (not copies).
    """
    a = np.asarray(acc, float)
    n = (a.shape[1] - 2) // 3
    # the per-link blocks are views of the accumulators (no copy of n x N values each);
    # the stored energy is a new array
    return Energy(np.asarray(t, float), a[:, 0].copy(), a[:, 1].copy(),
                  np.asarray(kinetic_energy, float),
                  np.asarray(potential_energy, float) + a[:, 2 + 2 * n:],
                  a[:, 2:2 + n], a[:, 2 + n:2 + 2 * n], np.asarray(split_known, bool))
