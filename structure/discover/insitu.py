"""A link's measured force-state map in situ, from the node records of a boom test.

Node ``i`` of the chain obeys (``structure.boom``; link ``j`` carries ``f_j``, acting ``-f_j``
on node ``j`` and ``+f_j`` on node ``j - 1``)

    m_i a_i = F_i + m_i g_eff - f_i + f_{i+1},      f_{N+1} = 0.

Summed from node ``j`` outward the inner link forces cancel, so the force link ``j`` carries
is the sum of the external and inertial forces of the nodes outboard of it:

    f_j = sum_{i >= j} (F_i + m_i g_eff - m_i a_i),

and its state is the relative motion of its two nodes, ``d_j = x_j - x_{j-1}``,
``w_j = v_j - v_{j-1}`` (``x_0 = v_0 = 0`` on a fixed base).  For the rig (one node) this is
the paper's Eq. (3), ``f = F - M a``.  On a free base the base's motion is not in the node
records, so link 1 is not observable.

Examples
--------
>>> import numpy as np
>>> from joints.io.record import BoomRecord
>>> from joints.laws.surface import Surface
>>> from joints.laws.terms import Linear
>>> from structure.boom import Boom, Link
>>> boom = Boom((1.0, 2.0), (Link(Surface((Linear(k=100.0),))), Link(Surface((Linear(k=50.0),)))))
>>> rec = BoomRecord(t=np.arange(3.0), force=np.zeros((3, 2)), x=np.tile([0.5, 0.75], (3, 1)),
...                  v=np.zeros((3, 2)), a=np.tile([0.0, -5.0], (3, 1)))
>>> s = insitu(boom, rec)
>>> s.force[0].tolist(), s.d[0].tolist()
([10.0, 10.0], [0.5, 0.25])
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from joints.errors import InputError
from joints.io.record import BoomRecord, Record
from structure.boom import Boom

Array = NDArray[np.float64]


@dataclass(frozen=True, eq=False)
class InSitu:
    """Every link's measured force and state, time first.

    Parameters
    ----------
    t : ndarray (n,)  [s]
    d : ndarray (n, N)  [m]     relative displacement of each link
    w : ndarray (n, N)  [m/s]   relative velocity of each link
    force : ndarray (n, N)  [N]   force each link carries (module docstring)
    observable : ndarray (N,) bool   False for link 1 on a free base
    """

    t: Array
    d: Array
    w: Array
    force: Array
    observable: NDArray[np.bool_]

    @property
    def n_links(self) -> int:
        """Number of links N."""
        return int(self.d.shape[1])


def outboard_sum(a: Array) -> Array:
    """``out[:, j] = sum_{i >= j} a[:, i]`` (time first)."""
    return np.cumsum(a[:, ::-1], axis=1)[:, ::-1]


def insitu(boom: Boom, record: BoomRecord | Record, masses: NDArray[np.float64] | None = None
           ) -> InSitu:
    """Link forces and states of a boom from its node records.

    Parameters
    ----------
    boom : Boom   node masses [kg] and gravity ``g_eff`` [m/s^2] (``boom.masses`` unless
        ``masses`` is given)
    record : BoomRecord (a rig Record for a one-node boom)   ``force`` [N], ``x`` [m],
        ``v`` [m/s], ``a`` [m/s^2] of every node
    masses : array (N,), optional  [kg]   node masses to use instead of the boom's

    Returns
    -------
    InSitu
    """
    from structure.discover.compare import as_boom_record

    rec = as_boom_record(record)
    missing = [c for c in ("force", "x", "v", "a") if getattr(rec, c) is None]
    if missing:
        raise InputError(f"{rec.source}: channel(s) {missing} needed for the in-situ link forces "
                         "(derive v and a with joints.measure.channels.complete)")
    if rec.n_nodes != boom.n_nodes:
        raise InputError(f"{rec.source}: the record has {rec.n_nodes} node(s), the boom "
                         f"{boom.source} has {boom.n_nodes}")
    m = np.asarray(boom.masses if masses is None else masses, dtype=float)
    if m.shape != (boom.n_nodes,) or not np.all(m > 0):
        raise InputError(f"masses must be {boom.n_nodes} values > 0 kg, got {m!r}")
    node_force = rec.require("force") + m * boom.g_eff - m * rec.require("a")
    f = outboard_sum(node_force)
    zero = np.zeros((rec.n, 1))
    d = np.diff(np.hstack([zero, rec.require("x")]), axis=1)
    w = np.diff(np.hstack([zero, rec.require("v")]), axis=1)
    obs = np.ones(boom.n_nodes, dtype=bool)
    if boom.base == "free":
        obs[0] = False
    return InSitu(rec.t, d, w, f, obs)
