"""RK4 with forces that depend on the state (:class:`~structure.simulate.loads.Feedback`).

The stages are those of ``fs_step`` (``boom_core.c``), one evaluation of the boom's right-hand
side per stage, by the C core (``fs_energy_rates``) or the numpy reference, with the feedback
law evaluated at that stage's time and state::

    k1 = F(t, y, u(t, y));  k2 = F(t + h/2, y + h/2 k1, u(..));  k3 = ..;  k4 = F(t + h, y + h k3, u(..))
    y(t + h) = y + h/6 k1 + h/3 k2 + h/3 k3 + h/6 k4

The energy accumulators advance by the same stages, so the balance (work of the feedback
forces included) closes as for a sampled load.  The loop runs in Python: a step costs four
calls of the core and four of the law.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from numpy.typing import NDArray

from structure.simulate import compiled
from structure.simulate.loads import Feedback

Array = NDArray[np.float64]


class LawFailure(Exception):
    """A law of the boom failed (a ``fs_status`` and the link, -1 when not one link)."""

    def __init__(self, status: int, link: int) -> None:
        super().__init__(status, link)
        self.status, self.link = status, link


#: ``(state, f_ext (n_dof,)) -> (dstate, energy rates)``; raises on a failing law
Rhs = Callable[[Array, Array], tuple[Array, Array]]


def run_feedback(rhs: Rhs, link_forces: Callable[[Array], Array], load: Feedback, h: float,
                 n_steps: int, out_every: int, state0: Array, n_nodes: int, base_free: int,
                 n_energy: int, fixed: Array, with_energy: bool) -> compiled.RunOutput:
    """Integrate ``n_steps`` RK4 steps of size ``h`` [s] with the feedback forces.

    Parameters
    ----------
    rhs : callable   the boom's right-hand side for external forces in the core's order
    link_forces : callable   link forces [N] at a state (for the outputs)
    load : Feedback
    h : float  [s];  n_steps, out_every : int
    state0 : array (n_state,)   initial state
    n_nodes, base_free : int   the boom's N and 1 for a free base
    n_energy : int   energy accumulators (2 + 2 N)
    fixed : array (n_dof,)  [N]   forces that do not depend on the state (a 1 g fixture)
    with_energy : bool

    Returns
    -------
    RunOutput   as ``fs_run`` gives it; a failing law stops the run with its status
    """
    nd = n_nodes + base_free
    cols = np.array([base_free + n - 1 for n in load.nodes], dtype=int)
    n_out = n_steps // out_every + 1
    out_s = np.zeros((n_out, len(state0)))   # x, v, then any internal states
    out_f = np.zeros((n_out, n_nodes))
    out_e = np.zeros((n_out, n_energy)) if with_energy else None
    y = np.array(state0, float)
    e = np.zeros(n_energy)

    def stage(t: float, s: Array) -> tuple[Array, Array]:
        fe = fixed.copy()
        x, v = s[base_free:nd], s[nd + base_free:2 * nd]
        np.add.at(fe, cols, load.at(t, x, v))
        return rhs(s, fe)

    done, status, fail = 0, compiled.FS_OK, -1
    try:
        try:
            out_s[0], out_f[0] = y, link_forces(y)
        except LawFailure:
            done = -1
            raise
        if out_e is not None:
            out_e[0] = e
        for step in range(n_steps):
            t = step * h
            k, er = stage(t, y)
            acc, eacc = y + (h / 6.0) * k, e + (h / 6.0) * er
            k, er = stage(t + 0.5 * h, y + (0.5 * h) * k)
            acc, eacc = acc + (h / 3.0) * k, eacc + (h / 3.0) * er
            k, er = stage(t + 0.5 * h, y + (0.5 * h) * k)
            acc, eacc = acc + (h / 3.0) * k, eacc + (h / 3.0) * er
            k, er = stage(t + h, y + h * k)
            y, e = acc + (h / 6.0) * k, eacc + (h / 6.0) * er
            if not np.all(np.isfinite(y)):
                raise LawFailure(compiled.FS_NONFINITE, -1)
            done = step + 1
            if done % out_every == 0:
                row = done // out_every
                out_s[row], out_f[row] = y, link_forces(y)
                if out_e is not None:
                    out_e[row] = e
    except LawFailure as exc:
        status, fail = exc.status, exc.link
    n_valid = max(done, 0) // out_every + 1 if done >= 0 else 0
    return compiled.RunOutput(out_s[:n_valid], out_f[:n_valid],
                              None if out_e is None else out_e[:n_valid], done, status, fail)
