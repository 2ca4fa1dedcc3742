"""Nonlinear modes of the boom by the extended periodic motion concept (EPMC).

A damped nonlinear mode is the periodic motion of the autonomous boom in which an artificial
negative mass-proportional damping ``-xi M v`` just cancels the dissipation (Krack 2015,
"Nonlinear modal analysis of nonconservative systems: extension of the periodic motion
concept", Comput. Struct. 154).  With the harmonic balance of ``structure.harmonic.solve``
(no drive) the unknowns are ``Q``, ``w`` and ``xi``::

    R(Q, w) - xi w M Q D' = 0,     a1[ref] = A,     b1[ref] = 0

(the amplitude at the reference node -- the node of largest motion in the tangent mode --
and the phase fixed there).  The natural frequency is ``w / 2 pi`` and the damping ratio
``zeta = xi / (2 w)``; at small amplitude both tend to the tangent mode (exactly for
proportional damping), and with one harmonic the mode is the describing-function
(secant) mode: ``w^2 = k_eq / m``, ``zeta = c_eq / (2 m w)`` for one node.  The amplitudes
are stepped in the order given, each point starting from the secant extrapolation of the
two before it.  About the Earth state the constant term carries the static deflection under
gravity (and how the vibration shifts its mean).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from joints.errors import InputError, NumericalError
from structure.harmonic.aft import amplitude_of, first_harmonic
from structure.harmonic.solve import NEWTON_MAXITER, NEWTON_RTOL, Problem, evaluate_point
from structure.modes import eigenmodes

Array = NDArray[np.float64]


@dataclass(frozen=True, eq=False)
class Backbone:
    """A nonlinear mode over amplitudes.

    Parameters
    ----------
    mode : int   1-based among the flexible modes
    reference : int   node (1-based) whose first-harmonic amplitude is ``amplitude``
    amplitude : ndarray (n,)  [m]
    frequency : ndarray (n,)  [Hz]
    damping_ratio : ndarray (n,)
    Q : ndarray (n, n_dof, 2H+1)  [m]
    success : bool
    message : str
    problem : Problem
    """

    mode: int
    reference: int
    amplitude: Array
    frequency: Array
    damping_ratio: Array
    Q: Array
    success: bool
    message: str
    problem: Problem = field(repr=False)

    def shape(self) -> Array:
        """In-phase first-harmonic shape of the nodes 1..N (n, N), 1 at the reference node."""
        q = self.Q[:, self.problem.node_slice, 1]
        return q / self.amplitude[:, None]

    def node_amplitude(self) -> Array:
        """Half peak-to-peak of every node (n, N) [m]."""
        return amplitude_of(self.problem.basis, self.Q[:, self.problem.node_slice])

    def h1(self) -> Array:
        """First-harmonic amplitude of every node (n, N) [m]."""
        return first_harmonic(self.Q[:, self.problem.node_slice])

    def summary(self) -> dict[str, Any]:
        """JSON-ready facts."""
        return {"mode": self.mode, "reference_node": self.reference, "points": int(self.amplitude.size),
                "state": self.problem.state, "harmonics": self.problem.basis.n_harmonics,
                "time_samples": self.problem.basis.n_time, "success": self.success,
                "message": self.message,
                "frequency": [float(self.frequency[0]), float(self.frequency[-1])],
                "damping_ratio": [float(self.damping_ratio[0]), float(self.damping_ratio[-1])]}


def tangent_mode(pb: Problem, mode: int) -> tuple[float, float, Array]:
    """(frequency [Hz], damping ratio, real shape over the dofs) of flexible mode ``mode``."""
    modes = [m for m in eigenmodes(np.diag(pb.m), pb.K_lin, pb.C_lin, rigid=pb.free)
             if m.kind in ("flexible", "overdamped")]
    if isinstance(mode, bool) or not isinstance(mode, (int, np.integer)) or not 1 <= mode <= len(modes):
        raise InputError(f"mode {mode!r} does not exist: the boom has flexible modes 1..{len(modes)}")
    m = modes[mode - 1]
    if m.kind != "flexible":
        raise InputError(f"mode {mode} is overdamped (damping ratio {m.damping_ratio:.3g}) in its "
                         "tangent linearization: it has no oscillation to follow")
    return m.frequency, m.damping_ratio, np.real(np.asarray(m.shape))


def _residual(pb: Problem, y: Array, ref: int, A: float) -> tuple[Array, Array, float]:
    nc = pb.basis.n_coeff
    nu = pb.n_unknowns
    Q = y[:nu].reshape(pb.n_dof, nc)
    w, xi = float(y[nu]), float(y[nu + 1])
    ev = evaluate_point(pb, Q, w, 0.0)
    MQD = (pb.m[:, None] * (Q @ pb.basis.D.T)).ravel()
    R = np.concatenate([ev.R - xi * w * MQD, [Q[ref, 1] - A, Q[ref, 2]]])
    J = np.zeros((nu + 2, nu + 2))
    J[:nu, :nu] = ev.J - xi * w * np.kron(np.diag(pb.m), pb.basis.D)
    if pb.free:
        J[0, :nu] = 0.0
        J[0, 0] = 1.0
    J[:nu, nu] = ev.dw - xi * MQD
    J[:nu, nu + 1] = -w * MQD
    J[nu, ref * nc + 1] = 1.0
    J[nu + 1, ref * nc + 2] = 1.0
    return R, J, max(ev.scale, A * float(np.max(pb.m)) * w * w)


def _newton(pb: Problem, y: Array, ref: int, A: float) -> tuple[Array, int]:
    R, J, scale = _residual(pb, y, ref, A)
    for it in range(NEWTON_MAXITER + 1):
        r = float(np.max(np.abs(R[:-2])))
        if r <= NEWTON_RTOL * scale and abs(R[-2]) <= 1e-12 * A and abs(R[-1]) <= 1e-12 * A:
            return y, it
        try:
            dy = np.linalg.solve(J, -R)
        except np.linalg.LinAlgError:
            break
        lam = 1.0
        for _ in range(12):
            try:
                Rt, Jt, st = _residual(pb, y + lam * dy, ref, A)
                if float(np.max(np.abs(Rt))) < (1 - 1e-4 * lam) * max(float(np.max(np.abs(R))), 1e-300) \
                        or lam == 1.0 and float(np.max(np.abs(Rt[:-2]))) <= NEWTON_RTOL * st:
                    break
            except NumericalError:
                pass
            lam *= 0.5
        else:
            break
        y, R, J, scale = y + lam * dy, Rt, Jt, st
    raise NumericalError(f"nonlinear mode did not converge at amplitude {A:g} m (residual "
                         f"{float(np.max(np.abs(R[:-2]))):.3g} N of {scale:.3g} N)")


def backbone(pb: Problem, mode: int, amplitudes: ArrayLike) -> Backbone:
    """Frequency, damping ratio and shape of a mode over amplitudes (module notes).

    Parameters
    ----------
    pb : Problem   its drive is not used
    mode : int   1-based among the flexible modes of the tangent linearization
    amplitudes : array (n,)  [m]   first-harmonic amplitudes at the reference node, > 0

    Raises
    ------
    InputError
        A mode that does not exist or is overdamped; amplitudes not finite and > 0.
    NumericalError
        The first amplitude does not converge.  Later failures end the backbone early
        (``success`` False, the message says where).
    """
    amps = np.atleast_1d(np.asarray(amplitudes, float))
    if amps.size < 1 or not np.all(np.isfinite(amps)) or np.any(amps <= 0):
        raise InputError(f"amplitudes must be finite and > 0 m, got {amps.tolist()}")
    f0, z0, shape = tangent_mode(pb, mode)
    nodes = np.abs(shape[pb.node_slice])
    ref = int(np.argmax(nodes)) + int(pb.free)
    shape = shape / shape[ref]
    nc, nu = pb.basis.n_coeff, pb.n_unknowns
    w0 = 2 * math.pi * f0
    Q = np.zeros((pb.n_dof, nc))
    Q[:, 0] = pb.x_static
    Q[:, 1] = amps[0] * shape
    y = np.concatenate([Q.ravel(), [w0, 2 * z0 * w0]])
    out_y: list[Array] = []
    message, success = "ok", True
    for i, A in enumerate(amps):
        if len(out_y) >= 2:
            a1, a2 = amps[i - 2], amps[i - 1]
            y = out_y[-1] + (out_y[-1] - out_y[-2]) * (A - a2) / (a2 - a1)
        elif len(out_y) == 1:
            y = out_y[-1].copy()
            y[:nu] = (y[:nu].reshape(pb.n_dof, nc) * np.r_[1.0, [A / amps[i - 1]] * (nc - 1)]).ravel()
            y[:nu].reshape(pb.n_dof, nc)[:, 0] = out_y[-1][:nu].reshape(pb.n_dof, nc)[:, 0]
        try:
            y, _ = _newton(pb, y, ref, float(A))
        except NumericalError as exc:
            if not out_y:
                raise
            success, message = False, f"stopped at amplitude {A:g} m: {exc}"
            break
        out_y.append(y.copy())
    Y = np.array(out_y)
    n = len(out_y)
    w = Y[:, nu]
    return Backbone(mode, ref + 1 - int(pb.free), amps[:n], w / (2 * math.pi), Y[:, nu + 1] / (2 * w),
                    Y[:, :nu].reshape(n, pb.n_dof, nc), success, message, pb)
