"""The rig's motion on a fixed grid, without instruments: exact for a linear rig, else RK4.

* a linear rig (linear and constant terms, air dashpots) is propagated exactly, mode by
  mode, with the force quadratic in each step (vectorised, ``scipy.signal.lfilter``);
* anything else: classical fixed-step RK4 with event location at the kinks of the force
  (:mod:`joints.rig.rk4`);
* the grid is chosen (:func:`choose_oversample`) so that ``step * rate <= STEP_RATE`` for
  the fastest rate of the rig (``sqrt(k / m)`` of flexures, contact and air springs, ``c /
  m`` of dampers and of the microslip slope ``fc / v_slip``, ``1 / tau`` of the dashpots,
  ``2 pi f`` of the drive); :meth:`Motion.max_rate` gives the rates met along the
  trajectory, which :func:`joints.rig.run_rig` checks afterwards.

Between grid points the state is the cubic Hermite interpolant with its exact derivative
(error ~(w step)^4 / 384, :meth:`Motion.sample`); that is how the instruments see the
motion at ``t - delay``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from joints.checks import number
from joints.errors import InputError, NumericalError
from joints.laws.terms import Constant, Coulomb, Deadband, Linear
from joints.measure.instruments import CHANNELS
from joints.rig.drives import Excitation
from joints.rig.elements import Rig
from joints.rig.rk4 import kink_points, rk4, rk4_many, scalar_force
from joints.rig.states import MemoryLaws, rk4_states

Array = NDArray[np.float64]

#: RK4 step bound: step * (fastest rate of the rig) <= STEP_RATE; RK4's local error is then
#: ~STEP_RATE^5 / 120 ~ 3e-9 per step on the smooth parts
STEP_RATE = 0.05
#: a run is repeated on a finer grid when the rates met along the trajectory exceed the
#: bound by more than this factor
STEP_RATE_SLACK = 2.0


def _is_linear(rig: Rig) -> bool:
    return not rig.memory and all(type(t) in (Linear, Constant) for t in rig.terms)


def _lti(rig: Rig, f_all: Array, step: float, x0: float,
         v0: float) -> tuple[Array, Array, Array] | None:
    """Exact propagation of a linear rig (linear terms and air dashpots only).

    State ``z = [x, v, s_1 .. s_M]``, ``dz/dt = A z + B (F - f0)``.  In modal coordinates
    (``A = W diag(lam) W^-1``) every mode obeys ``q' = lam q + b u``, propagated exactly over
    a step, ``q_{k+1} = e^{lam h} q_k + b int_0^h e^{lam (h - r)} u(t_k + r) dr``, with the
    force ``u`` the quadratic through its values at the step's start, middle and end (the
    same three values RK4 uses), integrated by 10-point Gauss-Legendre (exact to rounding
    for ``|lam h| < 1``).  The recursion is a first-order filter per mode
    (``scipy.signal.lfilter``), so the loop runs in C.  A free mass (``A`` defective) is
    integrated the same way by cumulative sums.  Returns None when ``A`` is otherwise
    defective or nearly so (critical damping): the caller then uses RK4.
    """
    from scipy.signal import lfilter

    m = rig.mass
    K = sum(t.k for t in rig.terms if type(t) is Linear)
    C = sum(t.c for t in rig.terms if type(t) is Linear)
    F0 = sum(t.f0 for t in rig.terms if type(t) is Constant)
    dps = rig.dashpots
    n = 2 + len(dps)
    A = np.zeros((n, n))
    A[0, 1] = 1.0
    A[1, 0], A[1, 1] = -K / m, -C / m
    for i, d in enumerate(dps):
        A[1, 2 + i] = -1.0 / m
        A[2 + i, 1], A[2 + i, 2 + i] = d.k_air, -1.0 / d.tau
    xi, gw = np.polynomial.legendre.leggauss(10)
    r = 0.5 * step * (1.0 + xi)
    gw = 0.5 * step * gw
    basis = np.stack([2.0 * (r - 0.5 * step) * (r - step), -4.0 * r * (r - step),
                      2.0 * r * (r - 0.5 * step)]) / step**2       # Lagrange at 0, h/2, h
    u = f_all - F0
    u0, um, u1 = u[0:-1:2], u[1::2], u[2::2]
    if not dps and K == 0.0 and C == 0.0:
        # free mass (A defective): v' = u / m, x' = v integrated exactly step by step
        wv, wx = basis @ gw, basis @ (gw * (step - r))
        dv = (wv[0] * u0 + wv[1] * um + wv[2] * u1) / m
        dx = (wx[0] * u0 + wx[1] * um + wx[2] * u1) / m
        v = v0 + np.concatenate(([0.0], np.cumsum(dv)))
        x = x0 + np.concatenate(([0.0], np.cumsum(step * v[:-1] + dx)))
        return x, v, np.zeros((x.size, 0))
    B = np.zeros(n)
    B[1] = 1.0 / m
    lam, W = np.linalg.eig(A)
    if np.linalg.cond(W) > 1e6 or np.any(lam.real > 0.0):
        return None
    b = np.linalg.solve(W, B.astype(complex))
    q0 = np.linalg.solve(W, np.r_[x0, v0, np.zeros(len(dps))].astype(complex))
    kern = np.exp(lam[:, None] * (step - r)[None, :]) * gw          # (modes, nodes)
    wts = kern @ basis.T                                            # (modes, 3)
    mu = np.exp(lam * step)
    z = np.zeros((n, u0.size + 1))
    for i in range(n):
        drive = b[i] * (wts[i, 0] * u0 + wts[i, 1] * um + wts[i, 2] * u1)
        q = np.empty(u0.size + 1, dtype=complex)
        q[0] = q0[i]
        q[1:] = lfilter([1.0], [1.0, -mu[i]], drive, zi=[mu[i] * q0[i]])[0]
        z += np.real(W[:, i : i + 1] * q[None, :])
    return z[0], z[1], z[2:].T


@dataclass(frozen=True, eq=False)
class Motion:
    """The rig's motion on its integration grid, and its value between grid points.

    Parameters
    ----------
    rig : Rig
    excitation : Excitation
    t : ndarray (n,)  [s]       grid, uniform with spacing ``step``
    x, v, a : ndarray (n,)  [m, m/s, m/s^2]
    force : ndarray (n,)  [N]   applied force F
    dashpot : ndarray (n, n_dashpots)  [N]   air-dashpot forces (their states)
    step : float  [s]
    method : {"exact", "rk4"}   how it was integrated (see :func:`simulate`)
    states : ndarray (n, N)   internal states of the memory laws (``rig.memory``, in order)
    memory_force : ndarray (n,)  [N]   the memory laws' force
    memory_rate : ndarray (n,)  [N/s]  its time derivative (for the interpolation)
    events : int   slider switches located (:mod:`joints.rig.states`)
    """

    rig: Rig
    excitation: Excitation
    t: Array
    x: Array
    v: Array
    a: Array
    force: Array
    dashpot: Array
    step: float
    method: str
    states: Array = field(default_factory=lambda: np.zeros((0, 0)))
    memory_force: Array = field(default_factory=lambda: np.zeros(0))
    memory_rate: Array = field(default_factory=lambda: np.zeros(0))
    events: int = 0

    @property
    def joint_force(self) -> Array:
        """True joint force ``F - m a`` [N] (paper Eq. 3)."""
        return self.force - self.rig.mass * self.a

    def max_rate(self) -> float:
        """Fastest rate met along the motion [1/s]: ``sqrt(|df/dx| / m)``, ``|df/dv| / m`` of
        the terms (tangent stiffness and damping, including contact and microslip), ``1 /
        tau`` and ``sqrt(k_air / m)`` of the dashpots and ``2 pi f_max`` of the drive."""
        s = self.rig.surface
        m = self.rig.mass
        rates = [float(np.sqrt(np.max(np.abs(s.dfdx(self.x, self.v))) / m)),
                 float(np.max(np.abs(s.dfdv(self.x, self.v)))) / m,
                 2.0 * math.pi * self.excitation.max_frequency]
        for d in self.rig.dashpots:
            rates += [1.0 / d.tau, math.sqrt(d.k_air / m)]
        d_ref, w_ref = float(np.max(np.abs(self.x))), float(np.max(np.abs(self.v)))
        for t in self.rig.memory:
            rates += [math.sqrt(abs(float(t.dfdx(0.0, 0.0))) / m), t.rate_bound(d_ref, w_ref)]
        return max(rates)

    def _hermite(self, u: ArrayLike) -> tuple[Array, Array, Array, Array, Array, Array]:
        uc = np.clip(np.asarray(u, dtype=float), self.t[0], self.t[-1])
        s = (uc - self.t[0]) / self.step
        i = np.clip(np.floor(s).astype(np.intp), 0, self.t.size - 2)
        th = s - i
        h00 = (1.0 + 2.0 * th) * (1.0 - th) ** 2
        h10 = th * (1.0 - th) ** 2 * self.step
        h01 = th * th * (3.0 - 2.0 * th)
        h11 = th * th * (th - 1.0) * self.step
        return uc, i, h00, h10, h01, h11

    def sample(self, name: str, u: ArrayLike) -> Array:
        """Channel ``name`` (force, x, v, a) at times ``u`` [s].

        Between grid points the state (x, v, dashpot forces) is the cubic Hermite
        interpolant with its exact derivative (error O(step^4) on smooth parts); ``a`` is
        then the equation of motion at that state and ``force`` the excitation itself.
        Outside the grid the first / last value is held.
        """
        u, i, h00, h10, h01, h11 = self._hermite(u)

        def interp(y: Array, dy: Array) -> Array:
            return h00 * y[i] + h10 * dy[i] + h01 * y[i + 1] + h11 * dy[i + 1]

        if name == "force":
            return self.excitation.force(u)
        if name == "x":
            return interp(self.x, self.v)
        if name == "v":
            return interp(self.v, self.a)
        if name == "a":
            x, v = interp(self.x, self.v), interp(self.v, self.a)
            f = self.excitation.force(u) - self.rig.surface.force(x, v)
            for j, d in enumerate(self.rig.dashpots):
                sj = self.dashpot[:, j]
                f = f - interp(sj, d.k_air * self.v - sj / d.tau)
            if self.rig.memory:
                f = f - interp(self.memory_force, self.memory_rate)
            return f / self.rig.mass
        raise InputError(f"Motion.sample: unknown channel {name!r} (known: {', '.join(CHANNELS)})")


def integrate(rig: Rig, excitation: Excitation, t0: float, n_steps: int, step: float,
              x0: float, v0: float, method: str = "auto", rate: float | None = None) -> Motion:
    """Integrate the rig over ``n_steps`` grid steps of ``step`` [s] from ``(x0, v0)`` [m,
    m/s] (dashpots relaxed) at ``t0`` [s]; the arguments are already checked.

    ``rate`` [Hz] is ``1 / step`` given exactly (``fs * oversample``): the grid times are
    then integers over ``2 rate``, so they reproduce the sample times ``k / fs`` bit for
    bit.  ``method`` as in :func:`simulate`.  Raises :class:`NumericalError` when the
    motion diverges.
    """
    if rate is None:
        tt = t0 + 0.5 * step * np.arange(2 * n_steps + 1)
    else:
        # grid times as integer / rate: the sample times k / fs are then reproduced exactly
        tt = (round(2.0 * t0 * rate) + np.arange(2 * n_steps + 1)) / (2.0 * rate)
    f_all = np.asarray(excitation.force(tt), dtype=float)
    if f_all.shape != tt.shape or not np.all(np.isfinite(f_all)):
        raise InputError("excitation: force(t) must return finite values of the shape of t")
    dps = rig.dashpots
    exact = _lti(rig, f_all, step, x0, v0) if method == "auto" and _is_linear(rig) else None
    laws = MemoryLaws(rig.memory)
    Z = np.zeros((n_steps + 1, 0))
    events = 0
    if exact is not None:
        X, V, dash = exact
    elif rig.memory:
        fnl, _ = scalar_force(rig.terms)
        X, V, dash, Z, events = rk4_states(
            rig.mass, fnl, laws, [d.k_air for d in dps], [1.0 / d.tau for d in dps],
            f_all[0::2].tolist(), f_all[1::2].tolist(), step, x0, v0)
    else:
        F, Fm = f_all[0::2].tolist(), f_all[1::2].tolist()
        fnl, fat = scalar_force(rig.terms)
        kinks = kink_points(rig.terms)
        if len(dps) <= 1:
            ka, rt = (dps[0].k_air, 1.0 / dps[0].tau) if dps else (0.0, 0.0)
            Xl, Vl, S1 = rk4(rig.mass, fnl, fat, ka, rt, kinks, F, Fm, step, x0, v0)
            X, V = np.asarray(Xl, dtype=float), np.asarray(Vl, dtype=float)
            dash = np.asarray(S1, dtype=float)[:, None] if dps else np.zeros((n_steps + 1, 0))
        else:
            Xl, Vl, S = rk4_many(rig.mass, fat, [d.k_air for d in dps],
                                [1.0 / d.tau for d in dps], kinks, F, Fm, step, x0, v0)
            X, V = np.asarray(Xl, dtype=float), np.asarray(Vl, dtype=float)
            dash = np.asarray(S, dtype=float).reshape(n_steps + 1, len(dps))
    t = np.asarray(tt[0::2], dtype=float)
    x, v, force = np.asarray(X), np.asarray(V), f_all[0::2]
    fmem, dmem = _memory_force(laws, x, v, Z, step)
    with np.errstate(all="ignore"):
        a = (force - rig.surface.force(x, v) - dash.sum(axis=1) - fmem) / rig.mass
    bad = ~(np.isfinite(x) & np.isfinite(v) & np.isfinite(a))
    if bad.any():
        j = int(np.argmax(bad))
        raise NumericalError(f"rig integration diverged at t = {t[j]:.6g} s (step {step:.3g} s); "
                             "check the element parameters or pass a larger oversample")
    return Motion(rig=rig, excitation=excitation, t=t, x=x, v=v, a=a, force=force, dashpot=dash,
                  step=step, method="exact" if exact is not None else "rk4", states=Z,
                  memory_force=fmem, memory_rate=dmem, events=events)


def _memory_force(laws: MemoryLaws, x: Array, v: Array, Z: Array,
                  step: float) -> tuple[Array, Array]:
    """The memory laws' force [N] at the grid and its time derivative [N/s] (a directional
    difference of ``force_state`` along the laws' own rate, for the Hermite interpolant)."""
    if not laws.laws:
        return np.zeros(x.size), np.zeros(x.size)
    f = np.asarray(laws.force(x, v, Z), float)
    dz = laws.rate(x, v, Z)
    eps = 1e-6 * step
    return f, (np.asarray(laws.force(x, v, Z + eps * dz), float) - f) / eps


def simulate(rig: Rig, excitation: Excitation, duration: float, step: float, *,
             t_start: float = 0.0, x0: float = 0.0, v0: float = 0.0,
             method: str = "auto") -> Motion:
    """Integrate the rig at a fixed ``step`` (no instruments).

    ``m a = F(t) - f(x, v) - sum of dashpot forces``, from ``(x0, v0)`` (dashpots relaxed)
    at ``t_start`` over ``round(duration / step)`` steps.  ``method="rk4"``: classical RK4,
    the force taken at each step's start, middle and end.  ``method="auto"``: a linear rig
    (only linear and constant terms and air dashpots) is propagated exactly, mode by mode,
    with the force quadratic through the same three values in each step (vectorised, ~30x
    faster, error O(step^4) from the force's interpolation only); anything else uses RK4.

    Parameters
    ----------
    rig : Rig
    excitation : Excitation    (use ``Sine(0.0, 1.0)`` for a free decay)
    duration : float  [s]
    step : float  [s]
    t_start : float  [s]
    x0 : float  [m]
    v0 : float  [m/s]
    method : {"auto", "rk4"}
    """
    if not isinstance(rig, Rig):
        raise InputError(f"simulate: rig must be a Rig, got {rig!r}")
    check_method("simulate", method)
    if not isinstance(excitation, Excitation):
        raise InputError(f"simulate: excitation must be an Excitation, got {excitation!r}")
    duration = number("simulate", "duration", duration, positive=True)
    step = number("simulate", "step", step, positive=True)
    n = int(round(duration / step))
    if n < 1:
        raise InputError(f"simulate: duration {duration!r} s is shorter than one step {step!r} s")
    return integrate(rig, excitation, number("simulate", "t_start", t_start), n, step,
                     number("simulate", "x0", x0), number("simulate", "v0", v0), method)


def check_method(owner: str, method: Any) -> None:
    """Raise :class:`InputError` naming ``owner`` unless ``method`` is "auto" or "rk4"."""
    if method not in ("auto", "rk4"):
        raise InputError(f"{owner}: method must be 'auto' or 'rk4', got {method!r}")


def choose_oversample(rig: Rig, excitation: Excitation, fs: float) -> int:
    """Integration steps per output sample so that ``step * rate <= STEP_RATE`` a priori.

    The rates are ``sqrt(k / m)`` with k the sum of the linear, contact and air-spring
    stiffnesses, ``c / m`` with c the sum of the dampings and microslip slopes ``fc /
    v_slip``, ``1 / tau`` of the dashpots and ``2 pi f_max`` of the drive.  (A cubic spring's
    stiffness depends on the amplitude; :func:`run_rig` checks the rates met afterwards.)
    """
    m = rig.mass
    k = c = 0.0
    for t in rig.terms:
        if isinstance(t, Linear):
            k, c = k + abs(t.k), c + abs(t.c)
        elif isinstance(t, Deadband):
            k, c = k + abs(t.k), c + abs(t.c)
        elif isinstance(t, Coulomb) and t.v_slip > 0.0:
            c += t.fc / t.v_slip
    rates = [math.sqrt(k / m), c / m, 2.0 * math.pi * excitation.max_frequency]
    for d in rig.dashpots:
        k += d.k_air
        rates += [1.0 / d.tau, math.sqrt(k / m)]
    for t in rig.memory:
        # a memory law's initial loading slope (its stiffest) and its states' own rate
        k += abs(float(t.dfdx(0.0, 0.0)))
        rates += [math.sqrt(k / m), t.rate_bound(0.0, 0.0)]
    return max(1, math.ceil(max(rates) / (fs * STEP_RATE)))
