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
* other laws with states (``bouc_wen``) are refused with
  :class:`~joints.laws.base.MemoryLawError`: simulate them, or use the describing function.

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

import numpy as np
from numpy.typing import NDArray

from joints.laws.base import MemoryLawError, Term
from joints.laws.memory import Iwan, Jenkins, Maxwell

Array = NDArray[np.float64]
#: periods the slider states are carried round at most before they must repeat
MAX_PERIODS = 4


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
        For a law with states that has no periodic evaluation here (``bouc_wen``).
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
        elif isinstance(t, Jenkins):
            fj, kj = _sliders(np.array([t.k]), np.array([t.fs]), x)
            f += fj
            kx += kj
        elif isinstance(t, Iwan):
            k, fs = t.elements()
            fj, kj = _sliders(np.asarray(k, float), np.asarray(fs, float), x)
            f += fj
            kx += kj
        elif isinstance(t, Maxwell):
            fj, kj = _maxwell(t.k, t.c, x, period)
            f += fj
            kx += kj
        else:
            raise MemoryLawError(
                f"{t.type} term: harmonic balance evaluates jenkins, iwan and maxwell over a "
                "period; simulate this law, or use its describing function")
    return f, kx, kv


def _sliders(k: Array, fs: Array, x: Array) -> tuple[Array, Array]:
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
        if np.array_equal(z, start) or np.allclose(z, start, rtol=0.0,
                                                   atol=1e-12 * max(float(fs.max()), 1e-300)):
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


def _maxwell(k: float, c: float, x: Array, period: float) -> tuple[Array, Array]:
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
