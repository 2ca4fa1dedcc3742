"""Alternating frequency-time (AFT): Fourier coefficients to time samples, laws in time, back.

A periodic signal of period ``T = 2 pi / w`` is held as the real Fourier coefficients of
``H`` harmonics in the phase ``tau = w t``::

    x(tau) = c0 + sum_{k=1..H} a_k cos(k tau) + b_k sin(k tau),   q = [c0, a1, b1, .., aH, bH]

evaluated on ``Nt`` equally spaced phases ``tau_n = 2 pi n / Nt`` by ``x = E q`` and projected
back by ``q = P x`` (the discrete Fourier transform, exact for band-limited samples when
``Nt > 2 H``; for a law's force it is the trapezoidal rule of the Fourier integrals, whose
aliasing error falls with ``Nt``: spectrally for smooth laws, as ``Nt^-2`` across a kink --
a Coulomb ramp's corners, a deadband's contact edge -- and as ``Nt^-1`` across a step).
The phase derivative is ``dx/dtau = E D q``, so ``v = w E D q``.

Laws in the time domain
-----------------------
:func:`evaluate` evaluates one link's law over the samples of one period through its public
API: ``force(x, v)``, ``dfdx(x, v)``, ``dfdv(x, v)`` (Surface, Table, or any law with these),
vectorised over the samples, and returns the force with its *local* slopes.  A law whose
force depends on its history (internal states: Maxwell, Jenkins, Iwan, Bouc-Wen) provides
instead the hook

    ``law.periodic_force(x, v, period) -> (f, dfdx, dfdv)``

which integrates its states over the period until they repeat and returns the periodic
force samples ``f`` (Nt,) and their sensitivities: either local slopes (Nt,) or full
matrices (Nt, Nt) with ``dfdx[n, m] = d f_n / d x_m`` (a hysteretic force at sample n
depends on the whole past orbit).  The Jacobian of the force's Fourier coefficients is then
``P dfdx E + w P dfdv E D`` in both cases (diagonal slopes are the special case).

Examples
--------
>>> import numpy as np
>>> b = basis(2, 16)
>>> q = np.array([0.5, 1.0, 0.0, 0.0, 0.25])          # 0.5 + cos(tau) + 0.25 sin(2 tau)
>>> np.allclose(b.P @ (b.E @ q), q)
True
>>> np.allclose(b.E @ (b.D @ q), -np.sin(b.tau) + 0.5 * np.cos(2 * b.tau))
True
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property
from typing import Any

import numpy as np
from numpy.typing import NDArray

from joints.errors import InputError, NumericalError, OutOfRangeError

Array = NDArray[np.float64]

#: default time samples per harmonic (times 2H + 1), and the least number of samples
SAMPLES_PER_COEFFICIENT = 8
MIN_SAMPLES = 64
#: relative step of the finite-difference slopes of a law without dfdx / dfdv
FD_REL = 1e-7
#: least coefficients 2H+1 whose slope blocks are formed by FFT (Basis.slope_blocks)
FFT_MIN_COEFF = 27


@dataclass(frozen=True, eq=False)
class Basis:
    """Real Fourier basis of ``H`` harmonics on ``Nt`` phase samples.

    Parameters
    ----------
    n_harmonics : int   H >= 1
    n_time : int   Nt > 2 H
    tau : ndarray (Nt,)  [rad]   sample phases
    E : ndarray (Nt, 2H+1)   coefficients -> samples
    P : ndarray (2H+1, Nt)   samples -> coefficients (``P E = I``)
    D : ndarray (2H+1, 2H+1)   d/dtau on the coefficients
    """

    n_harmonics: int
    n_time: int
    tau: Array
    E: Array
    P: Array
    D: Array

    @property
    def n_coeff(self) -> int:
        """Coefficients per signal, ``2 H + 1``."""
        return 2 * self.n_harmonics + 1

    @cached_property
    def ED(self) -> Array:
        """Samples of the phase derivative, ``E D`` (Nt, 2H+1)."""
        out = self.E @ self.D
        out.setflags(write=False)
        return out

    @cached_property
    def PE(self) -> Array:
        """``PE[n, k (2H+1) + l] = P[k, n] E[n, l]`` (Nt, (2H+1)^2).

        The coefficient Jacobians of local slopes ``s`` of many signals at once:
        ``(s @ PE).reshape(-1, 2H+1, 2H+1)`` is ``P diag(s_j) E`` for every row ``s_j``.
        """
        nc = self.n_coeff
        out = (self.P.T[:, :, None] * self.E[:, None, :]).reshape(self.n_time, nc * nc)
        out.setflags(write=False)
        return out

    @cached_property
    def _moment_index(self) -> tuple[NDArray[np.intp], Array, NDArray[np.intp], Array]:
        """Where each entry of ``P diag(s) E`` takes the moments of ``s`` (:meth:`slope_blocks`)."""
        H, nc = self.n_harmonics, self.n_coeff
        # moments: C_m at m, S_m at 2H + 1 + m, m = 0..2H
        i1 = np.zeros((nc, nc), np.intp)
        i2 = np.zeros((nc, nc), np.intp)
        g1 = np.zeros((nc, nc))
        g2 = np.zeros((nc, nc))
        so = 2 * H + 1

        def C(m: int) -> tuple[int, float]:
            return abs(m), 1.0

        def S(m: int) -> tuple[int, float]:
            return so + abs(m), (1.0 if m > 0 else -1.0 if m < 0 else 0.0)

        def put(r: int, c: int, a: tuple[int, float], b: tuple[int, float], f: float) -> None:
            i1[r, c], g1[r, c] = a[0], f * a[1]
            i2[r, c], g2[r, c] = b[0], f * b[1]

        put(0, 0, C(0), C(0), 0.5)
        for k in range(1, H + 1):
            put(0, 2 * k - 1, C(k), C(k), 0.5)                     # (1/Nt) sum s cos k
            put(0, 2 * k, S(k), S(k), 0.5)
            put(2 * k - 1, 0, C(k), C(k), 1.0)                     # (2/Nt) sum s cos k
            put(2 * k, 0, S(k), S(k), 1.0)
            for m in range(1, H + 1):
                ca, cb = 2 * k - 1, 2 * k
                la, lb = 2 * m - 1, 2 * m
                put(ca, la, C(k - m), C(k + m), 1.0)               # cos k cos m
                put(ca, lb, S(m + k), S(m - k), 1.0)               # cos k sin m
                put(cb, la, S(k + m), S(k - m), 1.0)               # sin k cos m
                i1[cb, lb], g1[cb, lb] = C(k - m)[0], 1.0           # sin k sin m
                i2[cb, lb], g2[cb, lb] = C(k + m)[0], -1.0
        return i1, g1, i2, g2

    def slope_blocks(self, s: Array, method: str = "auto") -> Array:
        """``P diag(s_j) E`` (m, 2H+1, 2H+1) for every row ``s_j`` of ``s`` (m, Nt).

        ``method="fft"``: from the discrete moments ``C_m = mean(s cos m tau)``,
        ``S_m = mean(s sin m tau)``, ``m = 0..2H`` (one FFT per row) by the products of sines
        and cosines, e.g. the entry of ``cos k`` on ``cos l`` is ``C_{k-l} + C_{k+l}``: the
        same sums as ``(s @ PE)`` in ``O(Nt log Nt + H^2)`` per row instead of
        ``O(Nt H^2)``.  ``"product"``: ``s @ PE``.  ``"auto"`` (default): the product up to
        ``FFT_MIN_COEFF`` coefficients, where its fixed cost is the smaller.
        """
        if method == "product" or (method == "auto" and self.n_coeff < FFT_MIN_COEFF):
            return (s @ self.PE).reshape(*s.shape[:-1], self.n_coeff, self.n_coeff)
        H, nt = self.n_harmonics, self.n_time
        X = np.fft.fft(s, axis=-1)
        m = np.arange(2 * H + 1) % nt
        Xm = X[..., m] / nt
        mom = np.concatenate([Xm.real, -Xm.imag], axis=-1)
        i1, g1, i2, g2 = self._moment_index
        return mom[..., i1] * g1 + mom[..., i2] * g2

    @cached_property
    def PED(self) -> Array:
        """``P[k, n] (E D)[n, l]`` (Nt, (2H+1)^2), as :attr:`PE` for velocity slopes."""
        nc = self.n_coeff
        out = (self.P.T[:, :, None] * self.ED[:, None, :]).reshape(self.n_time, nc * nc)
        out.setflags(write=False)
        return out


def default_samples(n_harmonics: int) -> int:
    """Time samples for H harmonics: the power of 2 >= ``8 (2H + 1)``, at least 64."""
    want = max(MIN_SAMPLES, SAMPLES_PER_COEFFICIENT * (2 * n_harmonics + 1))
    return int(2 ** math.ceil(math.log2(want)))


def basis(n_harmonics: int, n_time: int | None = None) -> Basis:
    """The Fourier basis (module notes).

    Parameters
    ----------
    n_harmonics : int   H >= 1
    n_time : int, optional   samples per period, > 2 H (default :func:`default_samples`)
    """
    if isinstance(n_harmonics, bool) or not isinstance(n_harmonics, (int, np.integer)) \
            or n_harmonics < 1:
        raise InputError(f"harmonics must be an integer >= 1, got {n_harmonics!r}")
    H = int(n_harmonics)
    nt = default_samples(H) if n_time is None else n_time
    if isinstance(nt, bool) or not isinstance(nt, (int, np.integer)) or nt <= 2 * H:
        raise InputError(f"time samples must be an integer > 2 H = {2 * H}, got {n_time!r}")
    nt = int(nt)
    tau = 2.0 * np.pi * np.arange(nt) / nt
    k = np.arange(1, H + 1)
    E = np.ones((nt, 2 * H + 1))
    E[:, 1::2] = np.cos(np.outer(tau, k))
    E[:, 2::2] = np.sin(np.outer(tau, k))
    P = (2.0 / nt) * E.T.copy()
    P[0] = 1.0 / nt
    D = np.zeros((2 * H + 1, 2 * H + 1))
    # d/dtau (a cos k tau + b sin k tau) = k b cos k tau - k a sin k tau
    D[1::2, 2::2] = np.diag(k.astype(float))
    D[2::2, 1::2] = -np.diag(k.astype(float))
    for a in (tau, E, P, D):
        a.setflags(write=False)
    return Basis(H, nt, tau, E, P, D)


def _slope(law: Any, name: str, x: Array, v: Array, axis: int) -> Array:
    fn = getattr(law, name, None)
    if fn is not None:
        out = np.asarray(fn(x, v), float)
        return out if out.shape == x.shape else np.broadcast_to(out, x.shape)
    # a law that states no slope: central differences of its force
    if axis == 0:
        h = FD_REL * max(float(np.max(np.abs(x))), 1e-9)
        return (np.asarray(law.force(x + h, v)) - np.asarray(law.force(x - h, v))) / (2 * h)
    h = FD_REL * max(float(np.max(np.abs(v))), 1e-9)
    return (np.asarray(law.force(x, v + h)) - np.asarray(law.force(x, v - h))) / (2 * h)


def periodic_hook(law: Any) -> Any:
    """The law's ``periodic_force`` when its force depends on its history, else None.

    A surface has the method whether or not it holds a law with internal states; only
    then (``has_memory``) is it used.
    """
    if not getattr(law, "has_memory", True):
        return None
    return getattr(law, "periodic_force", None)


def evaluate(law: Any, x: Array, v: Array, period: float, what: str = "law",
             checked: bool = False) -> tuple[Array, Array, Array]:
    """A law's force and slopes over the samples of one period.

    Parameters
    ----------
    law : Surface, Table or any law with ``force`` (and ``dfdx``, ``dfdv``), or with the
        ``periodic_force(x, v, period)`` hook of a law with internal states (module notes)
    x : ndarray (Nt,)  [m]   relative displacement samples over one period
    v : ndarray (Nt,)  [m/s]   relative velocity samples
    period : float  [s]
    what : str   names the link in errors
    checked : bool   the caller checks that the motion and the results are finite (the
        checks of many links at once)

    Returns
    -------
    f : ndarray (Nt,)  [N]
    dfdx : ndarray (Nt,) or (Nt, Nt)  [N/m]
    dfdv : ndarray (Nt,) or (Nt, Nt)  [N s/m]

    Raises
    ------
    NumericalError
        A non-finite force or slope (the motion has run away: a law that diverges).
    OutOfRangeError
        A table with extrapolation "error" and a motion outside its measured range.
    """
    if not checked and not (np.all(np.isfinite(x)) and np.all(np.isfinite(v))):
        raise NumericalError(f"{what}: the motion is not finite (the solution diverged)")
    hook = periodic_hook(law)
    try:
        if hook is not None:
            f, kx, kv = hook(x, v, period)
            f, kx, kv = np.asarray(f, float), np.asarray(kx, float), np.asarray(kv, float)
        else:
            f = np.asarray(law.force(x, v), float)
            kx = _slope(law, "dfdx", x, v, 0)
            kv = _slope(law, "dfdv", x, v, 1)
    except OutOfRangeError as exc:
        raise OutOfRangeError(f"{what}: {exc}") from None
    if not checked and not (np.all(np.isfinite(f)) and np.all(np.isfinite(kx))
                            and np.all(np.isfinite(kv))):
        raise NumericalError(f"{what}: the law gave a non-finite force or slope over the "
                             f"period (|x| up to {float(np.max(np.abs(x))):.3g} m)")
    return f, kx, kv


def coefficient_jacobian(b: Basis, kx: Array, kv: Array, w: float) -> Array:
    """Jacobian (2H+1, 2H+1) of a force's coefficients on the displacement's coefficients.

    ``dQf/dq = P Kx E + w P Kv E D`` with ``Kx``, ``Kv`` diagonal (local slopes, (Nt,)) or
    full (Nt, Nt) sensitivity matrices (module notes).
    """
    ED = b.ED
    jx = b.P @ (kx[:, None] * b.E) if kx.ndim == 1 else b.P @ kx @ b.E
    jv = b.P @ (kv[:, None] * ED) if kv.ndim == 1 else b.P @ kv @ ED
    return jx + w * jv


def amplitude_of(b: Basis, q: Array, n_fine: int | None = None) -> Array:
    """Half peak-to-peak of signals ``q`` (..., 2H+1) over the period, on a fine grid."""
    nf = n_fine or max(512, 16 * b.n_coeff)
    fine = basis(b.n_harmonics, nf)
    x = np.asarray(q) @ fine.E.T
    return 0.5 * (np.max(x, axis=-1) - np.min(x, axis=-1))


def first_harmonic(q: Array) -> Array:
    """First-harmonic amplitude ``sqrt(a1^2 + b1^2)`` of signals ``q`` (..., 2H+1)."""
    q = np.asarray(q)
    return np.hypot(q[..., 1], q[..., 2])
