"""Periodic force of a joint with memory over one period of a periodic motion.

The alternating frequency-time scheme of harmonic balance evaluates a link's law over
``Nt`` equally spaced samples ``x_n = x(n T / Nt)``, ``v_n`` of one period ``T``.  A law with
internal states (``joints.laws.memory``) has no ``force(x, v)``: its states are carried
around the period until they repeat, and the force samples ``f_n`` come with their
sensitivities to every sample, ``dfdx[n, m] = d f_n / d x_m`` and ``dfdv`` (full (Nt, Nt)
matrices: the force at sample n depends on the motion before it).  Memoryless terms of the
same surface add their force and, on the diagonal, their local slopes.

* ``jenkins`` and ``iwan`` (an array of Jenkins elements, :func:`~joints.laws.memory.iwan_elements`):
  exact on the path that is linear between samples.  Each element's spring force follows the
  play operator ``z <- clip(z + k (x_{n+1} - x_n), -fs, fs)``; it is periodic after the
  first period in which the element slipped (the states are carried round until the end
  state repeats, at most three periods).  A sticking element that last slipped at sample
  ``m`` has ``z_n = +-fs + k (x_n - x_m)``, so ``d z_n / d x_n = k`` and ``d z_n / d x_m = -k``;
  a slipping one has no sensitivity; one that never slips is a spring about the state the
  period's mean displacement leaves when applied slowly from rest (the load ramped on).  A
  reversal between samples is cut at the samples: the loop's tip is missed by at most
  ``k A (pi / Nt)^2 / 2`` (``A`` the amplitude of a harmonic motion).
* ``maxwell``: linear, ``dz/dt = k v - z / tau``, exactly periodic per harmonic:
  ``z_h = k (i h w tau) / (1 + i h w tau) x_h`` on the trigonometric interpolant of the samples
  (the motion harmonic balance holds); ``dfdx`` is that circulant map.
* a law of one smooth state (``bouc_wen``): its ``state_rate`` by RK4 (``SUBSTEPS`` per
  sample interval) on the path linear between samples, the periodic start found by Newton on
  the period map; sensitivities from each interval's map, differentiated by central
  differences (relative step 1e-7).  Laws of several states that are not slider arrays are
  refused with :class:`~joints.laws.base.MemoryLawError` (simulate them, or use the
  describing function).

Examples
--------
>>> import numpy as np
>>> from joints.laws.memory import Jenkins
>>> tau = 2 * np.pi * np.arange(256) / 256
>>> f, kx, kv = periodic_force((Jenkins(k=1.0e4, fs=5.0),), 1e-3 * np.cos(tau), 0 * tau, 0.1)
>>> round(float(f.max()), 6), kx.shape      # slips at fs on the way up
(5.0, (256, 256))
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING, cast

import numpy as np
from numpy.typing import NDArray

from joints.laws.base import Term

if TYPE_CHECKING:
    from joints.laws.memory import MemoryTerm

Array = NDArray[np.float64]
#: periods the slider states are carried round at most before they must repeat
MAX_PERIODS = 4
#: RK4 steps per sample interval of a law of one smooth state
SUBSTEPS = 4
#: Newton iterations of the periodic states of such a law
NEWTON_MAXITER = 40


def periodic_force(terms: Sequence[Term], x: Array, v: Array, period: float
                   ) -> tuple[Array, Array, Array]:
    """Force [N] over one period and its sensitivities (module notes).

    Parameters
    ----------
    terms : sequence of Term   the joint's terms, memory laws among them
    x : ndarray (Nt,)  [m]   displacement samples over one period, equally spaced in time
    v : ndarray (Nt,)  [m/s]   velocity samples
    period : float  [s]

    Returns
    -------
    f : ndarray (Nt,)  [N]
    dfdx : ndarray (Nt, Nt)  [N/m]   ``d f_n / d x_m``
    dfdv : ndarray (Nt, Nt)  [N s/m]   ``d f_n / d v_m``

    Raises
    ------
    MemoryLawError
        For a law with several states that is not a slider array (its ``periodic``).
    """
    x = np.asarray(x, float)
    v = np.asarray(v, float)
    nt = x.size
    f = np.zeros(nt)
    kx = np.zeros((nt, nt))
    kv = np.zeros((nt, nt))
    diag = np.arange(nt)
    for t in terms:
        if not t.N_STATES:
            f += t.force(x, v)
            kx[diag, diag] += t.dfdx(x, v)
            kv[diag, diag] += t.dfdv(x, v)
        else:
            # the law's own periodic evaluation (joints.laws.memory: MemoryTerm.periodic)
            fj, kj, vj = cast("MemoryTerm", t).periodic(x, v, period)
            f += fj
            kx += kj
            kv[diag, diag] += vj
    return f, kx, kv


def one_state(t: Term, x: Array, v: Array, period: float) -> tuple[Array, Array, Array]:
    """A law of one smooth internal state (``bouc_wen``) on the path linear between samples.

    Each interval's map ``z_{n+1} = Phi(z_n, x_n, x_{n+1})`` is RK4 in time (``SUBSTEPS``
    steps, the velocity that of the segment), evaluated for all intervals at once; the
    periodic states by Newton on ``Phi(z_n) - z_{n+1}`` over the cycle (multiple shooting),
    with the maps' partial derivatives by central differences; the orbit's sensitivities from
    ``dz_0/dx = (dP/dx) / (1 - dP/dz_0)``, ``P`` the period map.  A period map that does not
    contract (``dP/dz_0`` within ``1e-9`` of 1: no dissipation over the period) leaves the
    start at the state the mean displacement leaves when applied slowly from rest, as for a
    slider that never slips.
    """
    nt = x.size
    dt = period / nt
    a, b = x, np.roll(x, -1)
    hs = dt / SUBSTEPS
    alpha = abs(float(t.dfdx(0.0, 0.0)))
    span = max(float(np.ptp(x)), float(np.max(np.abs(x))), 1e-300)
    hx = 1e-7 * span
    hz = 1e-7 * max(alpha * span, 1e-300)

    def phi(z: Array, xa: Array, xb: Array) -> Array:
        vel = (xb - xa) / dt
        zz = z[..., None]
        for k in range(SUBSTEPS):
            x0 = xa + vel * (k * hs)
            k1 = t.state_rate(x0, vel, zz)
            k2 = t.state_rate(x0 + vel * (hs / 2), vel, zz + (hs / 2) * k1)
            k3 = t.state_rate(x0 + vel * (hs / 2), vel, zz + (hs / 2) * k2)
            k4 = t.state_rate(x0 + vel * hs, vel, zz + hs * k3)
            zz = zz + (hs / 6) * (k1 + 2 * k2 + 2 * k3 + k4)
        return zz[..., 0]

    def gains(zc: Array) -> tuple[Array, Array, Array, Array]:
        out = phi(np.concatenate([zc, zc + hz, zc - hz, zc, zc, zc, zc]),
                  np.concatenate([a, a, a, a + hx, a - hx, a, a]),
                  np.concatenate([b, b, b, b, b, b + hx, b - hx])).reshape(7, nt)
        return (out[0], (out[1] - out[2]) / (2 * hz), (out[3] - out[4]) / (2 * hx),
                (out[5] - out[6]) / (2 * hx))

    mean = float(np.mean(x))

    def periodic_states(rest: float) -> tuple[Array, bool, tuple[Array, Array, Array, Array]]:
        # multiple shooting: the states at every sample at once, Newton on
        # r_n = Phi(z_n) - z_{n+1} (cyclic), from the elastic guess about the rest state
        zc = rest + alpha * (x - mean)
        scale = max(alpha * float(np.ptp(x)), abs(rest), 1e-300)
        contracts = True
        g = gains(zc)
        for _ in range(NEWTON_MAXITER):
            r = g[0] - np.roll(zc, -1)
            if float(np.max(np.abs(r))) <= 1e-12 * scale:
                break
            # pz_n d_n - d_{n+1} = -r_n:  d_n = c_n d_0 + e_n, and d_nt = d_0
            c, e = 1.0, 0.0
            cs, es = np.empty(nt), np.empty(nt)
            for n in range(nt):
                cs[n], es[n] = c, e
                c, e = float(g[1][n]) * c, float(g[1][n]) * e + float(r[n])
            contracts = c < 1.0 - 1e-9
            step = cs * (e / (1.0 - c) if contracts else 0.0) + es
            zc = zc + step
            g = gains(zc)
            if float(np.max(np.abs(step))) <= 1e-13 * scale:
                break
        return zc, contracts, g

    # a first guess of the rest state; where the cycle does not fix it, the convention
    zmax = float(getattr(t, "z_max", np.inf))
    zc, contracts, (_, pz, pa, pb) = periodic_states(
        float(np.clip(alpha * mean, -0.999 * zmax, 0.999 * zmax)))
    if not contracts:
        zc, contracts, (_, pz, pa, pb) = periodic_states(
            float(np.asarray(t.static_state(mean)).ravel()[0]))
    # sensitivities with the start fixed: s_{n+1} = pz s_n + pa e_n + pb e_{n+1}
    s0 = np.zeros((nt + 1, nt))
    cum = np.ones(nt + 1)
    for n in range(nt):
        s0[n + 1] = pz[n] * s0[n]
        s0[n + 1, n] += pa[n]
        s0[n + 1, (n + 1) % nt] += pb[n]
        cum[n + 1] = cum[n] * pz[n]
    sens = s0[:nt]
    if contracts:
        sens = sens + cum[:nt, None] * (s0[nt] / (1.0 - cum[nt]))[None, :]
    z = zc[:, None]
    hv = 1e-7 * max(float(np.max(np.abs(v))), 1e-12)
    f = t.force_state(x, v, z)
    fz = (t.force_state(x, v, z + hz) - t.force_state(x, v, z - hz)) / (2 * hz)
    fx = (t.force_state(x + hx, v, z) - t.force_state(x - hx, v, z)) / (2 * hx)
    fv = (t.force_state(x, v + hv, z) - t.force_state(x, v - hv, z)) / (2 * hv)
    kx = fz[:, None] * sens
    kx[np.arange(nt), np.arange(nt)] += fx
    return f, kx, fv


def sliders(k: Array, fs: Array, x: Array) -> tuple[Array, Array]:
    """Spring forces of Jenkins elements ``(k_i, fs_i)`` on the periodic path ``x``, summed."""
    nt, ne = x.size, k.size
    mean = float(np.mean(x))
    # the state after the mean displacement was applied slowly from rest, then x_0 elastically
    z0 = np.clip(k * mean, -fs, fs)
    preslipped = np.abs(z0) >= fs
    z = np.clip(z0 + k * (x[0] - mean), -fs, fs)
    dx = np.diff(x, append=x[0])                    # x_{n+1} - x_n, the last one closing the period
    zs = np.empty((nt, ne))
    last = np.full(ne, -1)                          # sample of each element's last slip
    slip_at = np.full((nt, ne), -1)
    for _ in range(MAX_PERIODS):
        start = z.copy()
        for n in range(nt):
            zs[n] = z
            slip_at[n] = last
            z = z + k * dx[n]
            over = np.abs(z) >= fs
            if over.any():
                z = np.where(over, np.clip(z, -fs, fs), z)
                last = np.where(over, (n + 1) % nt, last)
        if np.allclose(z, start, rtol=0.0, atol=1e-12 * max(float(fs.max()), 1e-300)):
            break
    f = zs.sum(axis=1)
    kx = np.zeros((nt, nt))
    rows = np.arange(nt)
    for i in range(ne):
        m = slip_at[:, i]
        stuck = np.abs(zs[:, i]) < fs[i]            # sliding samples have no sensitivity
        kx[rows[stuck], rows[stuck]] += k[i]
        after = stuck & (m >= 0)
        np.add.at(kx, (rows[after], m[after]), -k[i])
        if preslipped[i]:
            # never slipping in the period: +-fs + k (x_n - mean(x)), the mean's share too
            kx[rows[stuck & (m < 0)], :] -= k[i] / nt
    return f, kx


def maxwell(k: float, c: float, x: Array, period: float) -> tuple[Array, Array]:
    """Periodic Maxwell force ``z`` on the trigonometric interpolant of ``x``, and its map."""
    nt = x.size
    h = np.fft.rfftfreq(nt, d=1.0 / nt)              # harmonic numbers 0 .. nt/2
    if c <= 0.0 or k <= 0.0:
        gain = np.zeros(h.size, complex)            # a dashpot of zero (or no spring): no force
    else:
        iwt = 1j * h * (2 * np.pi / period) * (c / k)
        gain = k * iwt / (1.0 + iwt)
    if nt % 2 == 0:
        gain[-1] = gain[-1].real                    # the Nyquist term of a real signal
    f = np.fft.irfft(gain * np.fft.rfft(x), n=nt)
    col = np.fft.irfft(gain, n=nt)                  # the circulant's first column
    idx = (np.arange(nt)[:, None] - np.arange(nt)[None, :]) % nt
    return f, col[idx]
