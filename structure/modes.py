"""Modes of a linearized boom: natural frequencies, damping ratios and shapes, damped eigenproblem.

The quadratic eigenproblem ``(s^2 M + s C + K) phi = 0`` is solved in state-space form,

    [[0, I], [-M^-1 K, -M^-1 C]] z = s z,       z = [phi, s phi],

so any damping (not only proportional) is handled.  An underdamped pair
``s = -zeta w_n +- i w_n sqrt(1 - zeta^2)`` gives the natural frequency ``|s| / 2 pi``
[Hz] and the damping ratio ``zeta = -Re(s) / |s|``; two real roots ``s_a, s_b`` of one
overdamped mode give ``w_n = sqrt(s_a s_b)``, ``zeta = -(s_a + s_b) / (2 w_n)``.

A free base has a rigid-body mode (``K 1 = C 1 = 0``).  It is taken out exactly: the
flexible modes satisfy ``1^T M phi = 0``, so the problem is solved on a basis of that
M-orthogonal complement and the rigid-body mode (frequency 0, shape all ones) is added.

Examples
--------
>>> import numpy as np
>>> M, K, C = np.diag([1.0]), np.array([[4.0 * np.pi**2]]), np.array([[0.2 * np.pi]])
>>> m = eigenmodes(M, K, C)[0]
>>> round(m.frequency, 12), round(m.damping_ratio, 12)
(1.0, 0.05)
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
import scipy.linalg
from numpy.typing import ArrayLike, NDArray

from joints.errors import InputError, NumericalError
from structure.boom import Boom
from structure.linear import LinearBoom, linearize
from structure.statics import Equilibrium, reference_state

Array = NDArray[np.float64]

#: relative size below which an eigenvalue's imaginary part, or the eigenvalue itself, is zero
_REAL_TOL = 1e-9
_ZERO_TOL = 1e-9
#: fixed-point iteration of an amplitude-dependent (secant) mode
SECANT_RTOL = 1e-10
SECANT_MAXITER = 200
#: [m] the amplitude of the small-amplitude describing function that stands for the tangent
#: of a law with memory (its force depends on the motion's history, so it has no slopes in
#: (x, v)): far below the slip displacement of any slider (fs / k of bolted and truss joints
#: is microns and up), so a hysteretic law is stuck; a Maxwell element is linear and does not
#: depend on it
MEMORY_TANGENT_AMPLITUDE = 1e-9


@dataclass(frozen=True, eq=False)
class Mode:
    """One mode of a linearized boom.

    Parameters
    ----------
    frequency : float  [Hz]   undamped natural frequency ``w_n / 2 pi`` (0: rigid body)
    damping_ratio : float   ``zeta`` (> 1 overdamped; ``inf`` for a damped zero-frequency
        mechanism)
    damped_frequency : float  [Hz]   ``w_n sqrt(1 - zeta^2) / 2 pi`` (0 when overdamped)
    shape : ndarray (n_dof,)   real mode shape, largest component +1
    shape_complex : ndarray (n_dof,) complex   the complex shape, same normalisation
    eigenvalue : complex  [1/s]   ``s`` (the root with Im >= 0)
    kind : str   "flexible", "overdamped", "rigid" (free-base rigid body) or "mechanism"
        (zero stiffness: a link with no tangent stiffness)
    """

    frequency: float
    damping_ratio: float
    damped_frequency: float
    shape: Array
    shape_complex: NDArray[np.complex128]
    eigenvalue: complex
    kind: str

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready form (an infinite damping ratio is ``null``)."""
        z = self.damping_ratio
        return {"frequency": self.frequency, "damping_ratio": z if math.isfinite(z) else None,
                "damped_frequency": self.damped_frequency, "kind": self.kind,
                "shape": self.shape.tolist()}


def _normalise(phi: NDArray[np.complex128]) -> NDArray[np.complex128]:
    i = int(np.argmax(np.abs(phi)))
    return phi / phi[i] if abs(phi[i]) > 0 else phi


def _mac(a: NDArray[Any], b: NDArray[Any]) -> float:
    num = abs(np.vdot(a, b)) ** 2
    den = float(np.real(np.vdot(a, a) * np.vdot(b, b)))
    return float(num / den) if den > 0 else 0.0


def _mode(s: complex, phi: NDArray[np.complex128], kind: str | None = None) -> Mode:
    wn = abs(s)
    phi = _normalise(phi)
    zeta = -s.real / wn + 0.0 if wn > 0 else 0.0  # + 0.0: no "-0" for an undamped mode
    return Mode(wn / (2 * math.pi), zeta, abs(s.imag) / (2 * math.pi), np.real(phi).copy(),
                phi, complex(s.real, abs(s.imag)), kind or "flexible")


def _modes_of(M: Array, K: Array, C: Array, scale: float) -> list[Mode]:
    n = M.shape[0]
    A = np.zeros((2 * n, 2 * n))
    A[:n, n:] = np.eye(n)
    A[n:, :n] = -np.linalg.solve(M, K)
    A[n:, n:] = -np.linalg.solve(M, C)
    s, Z = scipy.linalg.eig(A)
    if not np.all(np.isfinite(s)):
        raise NumericalError("modes: the eigenproblem gave non-finite eigenvalues")
    phis = Z[:n].T
    out: list[Mode] = []
    real: list[tuple[float, NDArray[np.complex128]]] = []
    for si, phi in zip(s, phis, strict=True):
        mag = abs(si)
        if abs(si.imag) > _REAL_TOL * max(mag, scale):
            if si.imag > 0:
                out.append(_mode(complex(si), phi))
        else:
            real.append((float(si.real), np.real(phi).astype(complex)))
    # two real roots with the same shape make one overdamped mode: pair them by shape
    while real:
        sa, pa = real.pop(0)
        if not real:
            out.append(_mode(complex(sa, 0.0), pa, "overdamped"))
            break
        j = int(np.argmax([_mac(pa, pb) for _, pb in real]))
        sb, pb = real.pop(j)
        prod = sa * sb
        zero = _ZERO_TOL * scale
        if abs(sa) <= zero and abs(sb) <= zero:
            wn, zeta, kind = 0.0, 0.0, "mechanism"
        elif abs(sa) <= zero or abs(sb) <= zero:
            wn, zeta, kind = 0.0, math.inf, "mechanism"
        else:
            wn = math.sqrt(max(prod, 0.0))
            zeta = -(sa + sb) / (2 * wn) if wn > 0 else math.inf
            kind = "overdamped"
        slow = pa if abs(sa) <= abs(sb) else pb
        phi = _normalise(slow)
        out.append(Mode(wn / (2 * math.pi), zeta, 0.0, np.real(phi).copy(), phi,
                        complex(max(sa, sb), 0.0), kind))
    return out


def eigenmodes(M: ArrayLike, K: ArrayLike, C: ArrayLike, rigid: bool = False) -> tuple[Mode, ...]:
    """Modes of ``M a + C v + K x = 0`` in ascending natural frequency.

    Parameters
    ----------
    M, K, C : array (n, n)  [kg], [N/m], [N s/m]   M symmetric positive definite
    rigid : bool   the chain has a free base: ``K 1 = C 1 = 0``; the rigid-body mode is
        taken out exactly and reported first (frequency 0, shape all ones)

    Returns
    -------
    tuple of Mode
    """
    M = np.asarray(M, float)
    K = np.asarray(K, float)
    C = np.asarray(C, float)
    n = M.shape[0]
    if M.shape != (n, n) or K.shape != (n, n) or C.shape != (n, n):
        raise InputError(f"modes: M, K, C must be square of one size, got {M.shape}, {K.shape}, {C.shape}")
    for name, a in (("M", M), ("K", K), ("C", C)):
        if not np.all(np.isfinite(a)):
            raise InputError(f"modes: {name} has non-finite entries")
    try:
        np.linalg.cholesky(M)
    except np.linalg.LinAlgError:
        raise InputError("modes: M must be symmetric positive definite") from None
    # frequency scale of the problem, sqrt(k/m): what counts as a zero eigenvalue is relative to
    # it (not to c/m: a stiff damper's slow root k/c is small but real)
    scale = math.sqrt(float(np.max(np.abs(np.diag(K)) / np.diag(M))))
    if scale == 0.0:
        scale = max(float(np.max(np.abs(np.diag(C)) / np.diag(M))), 1e-300)
    modes: list[Mode] = []
    if rigid:
        u = np.ones(n)
        if (np.max(np.abs(K @ u)) > 1e-9 * max(np.max(np.abs(K)), 1e-300)
                or np.max(np.abs(C @ u)) > 1e-9 * max(np.max(np.abs(C)), 1e-300)):
            raise InputError("modes: rigid=True needs K 1 = C 1 = 0 (a free chain)")
        B = scipy.linalg.null_space((M @ u)[None, :])
        if n > 1:
            red = _modes_of(B.T @ M @ B, B.T @ K @ B, B.T @ C @ B, scale)
            for m in red:
                phi = _normalise(B @ m.shape_complex)
                modes.append(Mode(m.frequency, m.damping_ratio, m.damped_frequency,
                                  np.real(phi).copy(), phi, m.eigenvalue, m.kind))
        rigid_mode = Mode(0.0, 0.0, 0.0, u.copy(), u.astype(complex), 0j, "rigid")
        modes = [rigid_mode] + sorted(modes, key=lambda m: m.frequency)
        return tuple(modes)
    return tuple(sorted(_modes_of(M, K, C, scale), key=lambda m: m.frequency))


# -- the boom ---------------------------------------------------------------------------------
@dataclass(frozen=True, eq=False)
class ModalResult:
    """Modes of a boom about a reference state.

    Parameters
    ----------
    state : str   "earth" (1 g) or "orbit"
    equilibrium : Equilibrium   the reference state
    modes : tuple of Mode   ascending frequency
    linearizations : tuple of LinearBoom   one (tangent) or one per mode (secant: mode r is a
        mode of ``linearizations[r]``, the links linearized at that mode's amplitudes and
        frequency)
    amplitude : float or None  [m]   modal amplitude of the secant (None: tangent)
    converged : tuple of bool   per mode, the secant fixed point converged (all True for tangent)
    iterations : tuple of int   per mode, iterations of the secant fixed point
    """

    state: str
    equilibrium: Equilibrium
    modes: tuple[Mode, ...]
    linearizations: tuple[LinearBoom, ...]
    amplitude: float | None
    converged: tuple[bool, ...]
    iterations: tuple[int, ...]

    @property
    def dofs(self) -> tuple[str, ...]:
        """Names of the degrees of freedom of the shapes."""
        return self.linearizations[0].dofs

    def flexible(self) -> list[int]:
        """Indices of the modes that are not rigid-body or mechanism modes."""
        return [i for i, m in enumerate(self.modes) if m.kind in ("flexible", "overdamped")]

    def to_dict(self) -> dict[str, Any]:
        """The ``forcestate modes --json`` object."""
        return {"state": self.state, "method": "tangent" if self.amplitude is None else "secant",
                "amplitude": self.amplitude, "dofs": list(self.dofs),
                "modes": [dict(m.to_dict(), converged=c)
                          for m, c in zip(self.modes, self.converged, strict=True)]}


def boom_modes(boom: Boom, state: str = "orbit", amplitude: float | None = None,
               f_ext: ArrayLike | None = None, rule: str = "centre") -> ModalResult:
    """Modes of a boom about its 1 g or orbit state, tangent or amplitude-dependent (secant).

    Parameters
    ----------
    boom : Boom
    state : str   "earth" (the boom's gravity, 1 g equilibrium; a free base held by the
        fixture in statics and free in the modes) or "orbit" (no gravity)
    amplitude : float, optional  [m]   None: tangent linearization (a link with memory, which
        has no slopes, by its describing function at a vanishing amplitude,
        :data:`MEMORY_TANGENT_AMPLITUDE`, at the mode's own frequency).  Otherwise every link is
        linearized by its secant at this amplitude of its relative motion about its
        reference state, at the frequency of the mode being found: mode r is the r-th
        non-rigid mode of the boom so linearized at mode r's own natural frequency (a fixed
        point in frequency; only the damping of rate-dependent terms such as Coulomb
        friction, ``c = 4 fc / (pi a w)``, depends on it).
    f_ext : array (N,), optional  [N]   static external forces of the reference state
    rule : str   representative state of a stick band, "centre" or "loaded"
        (:mod:`structure.statics`)

    Returns
    -------
    ModalResult
    """
    eq = reference_state(boom, state, f_ext, rule)
    rigid = boom.base == "free"
    memory = any(getattr(t, "N_STATES", 0) for lk in boom.links
                 for t in getattr(lk.law, "terms", ()))
    if memory:
        # no slopes: the small-amplitude describing function at each mode's own frequency
        # (a fixed point, as the secant), started from the links at 1 Hz
        lin = linearize(boom, eq, "secant", MEMORY_TANGENT_AMPLITUDE, 1.0)
    else:
        lin = linearize(boom, eq)
    tangent = eigenmodes(lin.M, lin.K, lin.C, rigid=rigid)
    if amplitude is None and not memory:
        n = len(tangent)
        return ModalResult(state, eq, tangent, (lin,), None, (True,) * n, (0,) * n)
    A = MEMORY_TANGENT_AMPLITUDE if amplitude is None else float(amplitude)
    if not (math.isfinite(A) and A > 0):
        raise InputError(f"amplitude must be > 0 m, got {amplitude!r}")
    modes, lins, conv, its = [], [], [], []
    positive = [m.frequency for m in tangent if m.frequency > 0]
    # a zero-frequency tangent mode has no frequency to start from: take the lowest there is
    f_start = min(positive) if positive else 1.0
    rank = 0
    for m0 in tangent:
        if m0.kind == "rigid":
            modes.append(m0)
            lins.append(lin)
            conv.append(True)
            its.append(0)
            continue
        mode, lr, ok, it = _secant_mode(boom, eq, m0, rank, A, rigid, f_start)
        rank += 1
        modes.append(mode)
        lins.append(lr)
        conv.append(ok)
        its.append(it)
    order = sorted(range(len(modes)), key=lambda i: (modes[i].kind != "rigid", modes[i].frequency))
    return ModalResult(state, eq, tuple(modes[i] for i in order), tuple(lins[i] for i in order),
                       None if amplitude is None else A, tuple(conv[i] for i in order),
                       tuple(its[i] for i in order))


def _secant_mode(boom: Boom, eq: Equilibrium, start: Mode, rank: int, A: float, rigid: bool,
                 f_start: float) -> tuple[Mode, LinearBoom, bool, int]:
    mode = start
    freq = mode.frequency if mode.frequency > 0 else f_start
    lin = linearize(boom, eq, "secant", A, freq)
    for it in range(1, SECANT_MAXITER + 1):
        lin = linearize(boom, eq, "secant", A, freq)
        cands = [m for m in eigenmodes(lin.M, lin.K, lin.C, rigid=rigid) if m.kind != "rigid"]
        # mode r of the boom is the r-th non-rigid mode of its own linearization
        mode = cands[min(rank, len(cands) - 1)]
        if mode.frequency <= 0:
            return mode, lin, True, it
        change = abs(mode.frequency - freq) / freq
        if change < SECANT_RTOL:
            return mode, lin, True, it
        # relaxed late on: a strongly rate-dependent secant can make the bare iteration cycle
        freq = 0.5 * (freq + mode.frequency) if it > 20 else mode.frequency
    return mode, lin, False, SECANT_MAXITER
