"""Checks of harmonic balance by time integration: steady states and a stepped-sine sweep.

The boom is integrated by the compiled core (``structure.simulate.integrate.simulate``,
fixed-step RK4) under ``F sin(2 pi f t)`` in chunks of whole periods, each chunk starting
from the state the last one ended in, until two consecutive periods agree to ``tol`` of
the motion's range (the period repeats): that last period is the steady state.  Its
harmonics are the discrete Fourier transform of the period's samples; the half
peak-to-peak amplitude is read on the trigonometric interpolant of the samples (a fine grid,
so that a peak between two output samples is not clipped).

A free base drifts under a sine from rest (the total momentum ``P(t) = P0 + (F / w)(1 -
cos w t)`` has a mean unless ``P0 = -F / w``): every start is given that momentum by a
uniform velocity shift, so that the chain's centre of mass stays periodic.

:func:`stepped_sine` is the classical slow reference: the frequencies in the order given,
each settled from the state the previous one ended in, so that an up-sweep and a
down-sweep follow different branches where the response is multi-valued and jump where
their branch ends.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from joints.errors import InputError, NumericalError
from structure.boom import Boom
from structure.harmonic.aft import amplitude_of, basis
from structure.simulate.integrate import simulate, suggest_dt
from structure.simulate.loads import Sine

Array = NDArray[np.float64]
#: output samples per period, periods per chunk
SAMPLES = 128
CHUNK = 10


@dataclass(frozen=True, eq=False)
class Periodic:
    """The steady state of one frequency.

    Parameters
    ----------
    frequency : float  [Hz]
    force : float  [N]
    x : ndarray (SAMPLES, n_dof)  [m]   one period from phase 0 (a free base first)
    converged : bool   the period repeated to ``tol``
    periods : int   periods integrated
    change : float   last period-to-period change, relative to the range of the motion
    dt : float  [s]   the RK4 step
    free : bool   a free base is column 0 of ``x``
    end : (ndarray, ndarray, ndarray or None)  [m], [m/s], [their units]   the state at the
        end (start of the next run): displacements, velocities, internal states of the laws
        with memory
    """

    frequency: float
    force: float
    x: Array
    converged: bool
    periods: int
    change: float
    dt: float
    free: bool
    end: tuple[Array, Array, Array | None]

    def coefficients(self) -> Array:
        """Fourier coefficients (n_dof, 2H+1) of the period, ``H = SAMPLES / 2 - 1``."""
        b = basis(self.x.shape[0] // 2 - 1, self.x.shape[0])
        return (b.P @ self.x).T

    def nodes(self) -> Array:
        """Coefficients of the nodes 1..N."""
        return self.coefficients()[int(self.free):]

    def h1(self) -> Array:
        """First-harmonic amplitude of every node (N,) [m]."""
        q = self.nodes()
        return np.hypot(q[:, 1], q[:, 2])

    def amplitude(self) -> Array:
        """Half peak-to-peak of every node over the period (N,) [m]."""
        q = self.nodes()
        return amplitude_of(basis(self.x.shape[0] // 2 - 1, self.x.shape[0]), q,
                            n_fine=8 * self.x.shape[0])


def _momentum_fix(boom: Boom, v: Array, force: float, w: float) -> Array:
    if boom.base != "free":
        return v
    m = np.concatenate([[boom.base_mass], boom.masses])
    p = float(m @ v)
    return v + (-force / w - p) / float(np.sum(m))


def steady_state(boom: Boom, state: str, node: int, force: float, frequency: float, *,
                 x0: ArrayLike | None = None, v0: ArrayLike | None = None,
                 z0: ArrayLike | None = None,
                 dt: float | None = None, tol: float = 1e-7, max_periods: int = 3000,
                 samples: int = SAMPLES, method: str = "compiled") -> Periodic:
    """Integrate until the period repeats (module notes).

    Parameters
    ----------
    boom : Boom
    state : str   "orbit" or "earth" (as ``simulate``)
    node : int   driven node (1-based; 0 a free base)
    force : float  [N]   amplitude of ``F sin(2 pi f t)``
    frequency : float  [Hz]
    x0, v0 : array, optional  [m], [m/s]   start (default: the static state of ``simulate``,
        at rest); with a free base, N + 1 values, base first
    z0 : array, optional   internal states of the laws with memory at the start (default as
        ``simulate``); they are carried on from one run of periods to the next
    dt : float, optional  [s]   RK4 step (default ``suggest_dt``, lowered to divide the
        output interval)
    tol : float   period-to-period change, relative to the range of the motion
    max_periods : int
    samples : int   output samples per period (even)

    Raises
    ------
    NumericalError
        The integration failed (a diverging state).
    """
    if not (math.isfinite(frequency) and frequency > 0):
        raise InputError(f"frequency must be > 0 Hz, got {frequency!r}")
    T = 1.0 / frequency
    w = 2 * math.pi * frequency
    load = Sine(node=node, amp=force, freq=frequency)
    free = boom.base == "free"
    oi = T / samples
    if dt is None:
        dt = suggest_dt(boom.in_orbit() if state == "orbit" else boom, load=load)
    k = max(1, math.ceil(oi / dt - 1e-9))
    h = oi / k
    xs = None if x0 is None else np.asarray(x0, float)
    if v0 is None:
        nd = boom.n_nodes + int(free)
        vs = np.zeros(nd)
    else:
        vs = np.asarray(v0, float)
        if free and vs.size == boom.n_nodes:
            vs = np.concatenate([[0.0], vs])
    if xs is None and state == "earth":
        from structure.statics import equilibrium

        eq = equilibrium(boom)
        xs = np.concatenate([[0.0], eq.x]) if free else eq.x
    if xs is None:
        xs = np.zeros(boom.n_nodes + int(free))
    vs = _momentum_fix(boom, vs, force, w)
    zs = None if z0 is None else np.asarray(z0, float)
    periods, change, prev = 0, math.inf, None
    x_per = np.zeros((samples, boom.n_nodes + int(free)))
    while periods < max_periods:
        # the internal states of laws with memory carry on from chunk to chunk
        r = simulate(boom, load, CHUNK * T, state=state, x0=xs, v0=vs, dt=h, output_interval=oi,
                     method=method, energy=False, z0=zs)
        if not r.success:
            raise NumericalError(f"steady state at {frequency:g} Hz: {r.message}")
        x = np.column_stack([r.base()[0], r.x]) if free else r.x
        v = np.column_stack([r.base()[1], r.v]) if free else r.v
        periods += CHUNK
        last = x[-samples - 1:-1]
        before = x[-2 * samples - 1:-samples - 1] if prev is None else prev
        # a free chain's mean may creep by rounding of its momentum: compare about the means
        a = last - np.mean(last, axis=0)
        b_ = before - np.mean(before, axis=0)
        rng = float(np.max(np.ptp(last, axis=0)))
        change = float(np.max(np.abs(a - b_))) / max(rng, 1e-300)
        prev = None
        x_per = last
        xs, vs = x[-1].copy(), v[-1].copy()
        zs = None if r.z is None else r.z[-1].copy()
        if change <= tol:
            break
        # the previous period of the next chunk is this chunk's last
        prev = last
    return Periodic(float(frequency), float(force), x_per.copy(), change <= tol, periods, change,
                    h, free, (xs, vs, zs))


def start_from(pb_Q: Array, w: float, n_time: int = 1) -> tuple[Array, Array]:
    """The state at phase 0 of a harmonic-balance solution: ``x(0)``, ``v(0)``.

    Parameters
    ----------
    pb_Q : ndarray (n_dof, 2H+1)  [m]
    w : float  [rad/s]
    """
    del n_time
    Q = np.asarray(pb_Q)
    H = (Q.shape[1] - 1) // 2
    k = np.arange(1, H + 1)
    x = Q[:, 0] + np.sum(Q[:, 1::2], axis=1)
    v = w * np.sum(k * Q[:, 2::2], axis=1)
    return x, v


def stepped_sine(boom: Boom, state: str, node: int, force: float,
                 frequencies: Sequence[float], **kwargs: object) -> list[Periodic]:
    """Steady states over frequencies in the order given, each from the last one's end.

    Parameters
    ----------
    boom, state, node, force : as :func:`steady_state`
    frequencies : sequence of float  [Hz]   ascending for an up-sweep, descending for down
    **kwargs : passed to :func:`steady_state` (``dt``, ``tol``, ``max_periods``, ..)
    """
    out: list[Periodic] = []
    x0 = v0 = z0 = None
    for f in frequencies:
        p = steady_state(boom, state, node, force, float(f), x0=x0, v0=v0, z0=z0,
                         **kwargs)  # type: ignore[arg-type]
        out.append(p)
        x0, v0, z0 = p.end
    return out
