"""Joint laws with memory: hysteresis and relaxation through internal states.

The reference paper notes that a joint's force is a function of its state "provided a
sufficient number of states are included": a joint with memory needs *augmented states*.
Each law here carries internal states ``z`` (``N_STATES`` of them) that evolve by
``dz/dt = state_rate(x, v, z)`` from ``initial_state()`` (at rest, unloaded), gives its force
``force_state(x, v, z)``, the energy it stores ``stored_energy(z)`` and, by difference with the
work done on it, the energy it dissipates.  Simulations (the C core, the numpy reference, the
FMU) append these states to the boom's state vector and integrate them with the same RK4.

============  =====================  ===========================================================
type          parameters             law
============  =====================  ===========================================================
maxwell       k [N/m], c [N s/m]     spring and dashpot in series, ``dz/dt = k v - z / tau``,
                                     ``tau = c / k``, ``f = z``: rate-dependent relaxation
jenkins       k [N/m], fs [N]        spring in series with a Coulomb slider: elastic-perfectly
                                     plastic, ``|z| <= fs``: rate-independent hysteresis
iwan          fs [N], kt [N/m],      Segalman's four-parameter Iwan element (a distribution of
              chi, beta              Jenkins elements), discretised into ``IWAN_ELEMENTS``
bouc_wen      alpha [N/m], beta,     ``dz/dt = alpha v - beta (gamma |v| |z|^(nu-1) z + delta v
              gamma, delta, nu       |z|^nu)``, ``f = z``: smooth rate-independent hysteresis
============  =====================  ===========================================================

``force(x, v)`` of these laws raises :class:`~joints.laws.base.MemoryLawError`: without its
history the force is not defined (a force-state map of such a joint is not single-valued).
``dfdx`` and ``dfdv`` give the *initial loading slope*: the tangent of a small motion from
rest, ``(k, 0)`` for Maxwell (its unrelaxed spring) and Jenkins, ``(kt, 0)`` for Iwan,
``(alpha, 0)`` for Bouc-Wen; a finite motion is linearised by its describing function
(:meth:`Term.secant` and :func:`describing_function`).

Examples
--------
>>> m = Maxwell(k=1.0e4, c=20.0)
>>> k_eq, c_eq = m.secant(1e-3, 2 * math.pi * 80.0)   # tau = 2 ms, w tau ~ 1
>>> round(k_eq, 1), round(c_eq, 4)          # k (w tau)^2 / (1 + (w tau)^2), c / (1 + (w tau)^2)
(5026.5, 9.947)
>>> j = Jenkins(k=1.0e4, fs=5.0)
>>> j.secant(1e-4, 10.0)            # below slip (A < fs / k): the spring alone
(10000.0, 0.0)
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np
from numpy.typing import ArrayLike, NDArray

from joints.errors import InputError
from joints.laws import periodic
from joints.laws.base import EffectInfo, MemoryLawError, Term, _arr

Array = NDArray[np.float64]
__all__ = ["Maxwell", "Jenkins", "Iwan", "BoucWen", "IWAN_ELEMENTS", "iwan_elements",
           "describing_function", "jenkins_secant", "MemoryLawError"]

#: Jenkins elements of the discretised Iwan law: ``IWAN_ELEMENTS - 1`` for the continuous
#: part of the slip-force density plus one for its Dirac part at ``phi_max``
IWAN_ELEMENTS = 20
#: the smallest slip displacement of the Iwan discretisation, relative to ``phi_max``
IWAN_PHI_MIN = 1e-3


class MemoryTerm(Term):
    """Common facts of the laws with internal states (not a law type itself)."""

    SMOOTH: ClassVar[bool] = False

    def force(self, x: ArrayLike, v: ArrayLike) -> Array:
        raise MemoryLawError(
            f"{self.type} term has internal states: its force depends on the history of the "
            "motion, not on (x, v) alone; use force_state(x, v, z), simulate or the "
            "describing function")

    def _slope(self) -> float:
        raise NotImplementedError

    def periodic(self, x: Array, v: Array, period: float) -> tuple[Array, Array, Array]:
        """Force [N] over one period of the samples ``x`` [m], ``v`` [m/s] (period [s]) and
        its sensitivities: ``dfdx`` (Nt, Nt) [N/m], the diagonal of ``dfdv`` (Nt,) [N s/m]
        (:mod:`joints.laws.periodic`, harmonic balance).  A law of one smooth state by RK4 of
        its ``state_rate`` over the period; sliders and Maxwell exactly (their classes)."""
        if self.N_STATES != 1:
            raise MemoryLawError(
                f"{self.type} term: harmonic balance evaluates slider arrays, maxwell and laws "
                "of one smooth state over a period; simulate this law, or use its describing "
                "function")
        return periodic.one_state(self, x, v, period)

    def dfdx(self, x: ArrayLike, v: ArrayLike) -> Array:
        """Initial loading slope [N/m]: the tangent of a small motion from rest."""
        return np.full(np.broadcast(_arr(x), _arr(v)).shape, self._slope())

    def dfdv(self, x: ArrayLike, v: ArrayLike) -> Array:
        """0 [N s/m]: a small motion from rest loads the springs first."""
        return np.zeros(np.broadcast(_arr(x), _arr(v)).shape)

    def basis(self, x: ArrayLike, v: ArrayLike) -> Array:
        # no parameter enters linearly in a memoryless sense: fitted by the refinement
        return np.zeros((*np.broadcast(_arr(x), _arr(v)).shape, 0))

    def split(self) -> None:
        """None: the work on a memory law is split by its states (stored power), not its force."""
        return None

    def step_bounds(self, d0: float, w0: float, d_ref: float, w_ref: float) -> tuple[float, float]:
        return abs(self._slope()), 0.0

    def slip_limits(self) -> Array:
        """Per state, the level [state unit] where its rate switches (a slider starts to slip:
        ``|z_i| <= L_i`` with ``dz_i/dt`` the elastic one inside); inf for a state without a
        switch.  Integrators locate the instant a state reaches its limit."""
        return np.full(self.N_STATES, np.inf)

    def static_state(self, x: ArrayLike) -> Array:
        """States after ``x`` [m] applied slowly from rest: ``dz/dx`` integrated along the path.

        Vectorised over ``x`` (shape (..., N_STATES)); 400 RK4 steps in x (rate-independent
        laws see only the sign of the slow velocity).
        """
        x = _arr(x)
        z = np.broadcast_to(self.initial_state(), (*x.shape, self.N_STATES)).copy()
        n = 400
        dx = x / n
        v = np.where(dx >= 0, 1e-9, -1e-9)
        for i in range(n):
            xa = i * dx
            k1 = self.state_rate(xa, v, z) / v[..., None]
            k2 = self.state_rate(xa + dx / 2, v, z + (dx / 2)[..., None] * k1) / v[..., None]
            k3 = self.state_rate(xa + dx / 2, v, z + (dx / 2)[..., None] * k2) / v[..., None]
            k4 = self.state_rate(xa + dx, v, z + dx[..., None] * k3) / v[..., None]
            z = z + (dx / 6)[..., None] * (k1 + 2 * k2 + 2 * k3 + k4)
        return z

    def static_force(self, x: ArrayLike) -> Array:
        """Force [N] on the virgin loading curve: ``x`` applied slowly from rest."""
        x = _arr(x)
        return self.force_state(x, 0.0 * x, self.static_state(x))

    def evidence(self, x: Array, v: Array) -> str:
        return ", ".join(f"{p} = {getattr(self, p):.4g} {self.UNITS.get(p, '')}".rstrip()
                         for p in self.PARAMS)


@dataclass(frozen=True)
class Maxwell(MemoryTerm):
    """Maxwell element: a spring ``k`` in series with a dashpot ``c`` (relaxation).

    State ``z`` [N], the spring's force (= the dashpot's): ``dz/dt = k v - z / tau`` with
    ``tau = c / k``, ``f = z``, at rest ``z = 0``.  Stores ``z^2 / (2 k)``, dissipates at the
    rate ``z^2 / c >= 0``.  Rate-dependent: stiff (``k``) for motion faster than ``tau``, a
    dashpot ``c`` for slower motion; its loop at an amplitude changes with the frequency,
    not with the amplitude (a linear law).  ``c = 0`` or ``k = 0`` carries no force.

    Parameters
    ----------
    k : float  [N/m]     series spring, >= 0
    c : float  [N s/m]   series dashpot, >= 0
    """

    type: ClassVar[str] = "maxwell"
    PARAMS: ClassVar[tuple[str, ...]] = ("k", "c")
    UNITS: ClassVar[dict[str, str]] = {"k": "N/m", "c": "N s/m"}
    NONNEGATIVE: ClassVar[tuple[str, ...]] = ("k", "c")
    SMOOTH: ClassVar[bool] = True
    N_STATES: ClassVar[int] = 1
    C_CODE: ClassVar[int] = 9
    C_CASE: ClassVar[str] = """
        *cons = (p[0] > 0.0 && p[1] > 0.0) ? z[0] : 0.0;
        *diss = 0.0;"""
    C_RATE: ClassVar[str] = """
        dz[0] = (p[0] > 0.0 && p[1] > 0.0) ? p[0] * w - z[0] * (p[0] / p[1]) : 0.0;"""
    C_POWER: ClassVar[str] = """
        *pst = p[0] > 0.0 ? z[0] * dz[0] / p[0] : 0.0;"""
    EFFECT: ClassVar[EffectInfo | None] = EffectInfo(
        "Maxwell element (rate-dependent relaxation)",
        "a loop whose area and tilt change with the drive frequency, not with the amplitude: "
        "stiff above 1/(2 pi tau), viscous below")
    AUTO: ClassVar[int] = 1
    k: float = 0.0
    c: float = 0.0

    @property
    def tau(self) -> float:
        """Relaxation time ``c / k`` [s] (inf for k = 0)."""
        return self.c / self.k if self.k > 0 else math.inf

    def _active(self) -> bool:
        return self.k > 0.0 and self.c > 0.0

    def _slope(self) -> float:
        return self.k

    def force_state(self, x: ArrayLike, v: ArrayLike, z: ArrayLike) -> Array:
        x, v = np.broadcast_arrays(_arr(x), _arr(v))
        z0 = _arr(z)[..., 0]
        return np.broadcast_to(z0 if self._active() else 0.0 * z0, x.shape) + 0.0 * x

    def state_rate(self, x: ArrayLike, v: ArrayLike, z: ArrayLike) -> Array:
        x, v = np.broadcast_arrays(_arr(x), _arr(v))
        z0 = _arr(z)[..., 0]
        if not self._active():
            return np.zeros((*np.broadcast(v, z0).shape, 1))
        return (self.k * v - z0 * (self.k / self.c))[..., None]

    def stored_energy(self, z: ArrayLike) -> Array:
        z0 = _arr(z)[..., 0]
        return 0.5 * z0**2 / self.k if self.k > 0 else 0.0 * z0

    def stored_power(self, z: ArrayLike, dz: ArrayLike) -> Array:
        z0, d0 = _arr(z)[..., 0], _arr(dz)[..., 0]
        return z0 * d0 / self.k if self.k > 0 else 0.0 * z0

    def static_state(self, x: ArrayLike) -> Array:
        # loaded infinitely slowly the dashpot carries nothing: relaxed
        return np.zeros((*_arr(x).shape, 1))

    def rate_bound(self, d_ref: float, w_ref: float) -> float:
        return self.k / self.c if self._active() else 0.0

    def periodic(self, x: Array, v: Array, period: float) -> tuple[Array, Array, Array]:
        """Exact per harmonic (:func:`joints.laws.periodic.maxwell`)."""
        f, kx = periodic.maxwell(self.k, self.c, x, period)
        return f, kx, np.zeros(x.size)

    def secant(self, amplitude: float, omega: float) -> tuple[float, float]:
        """Periodic steady state: ``k_eq = k (w tau)^2 / (1 + (w tau)^2)``,
        ``c_eq = c / (1 + (w tau)^2)``."""
        if not self._active():
            return 0.0, 0.0
        wt2 = (omega * self.tau) ** 2
        return self.k * wt2 / (1.0 + wt2), self.c / (1.0 + wt2)

    def nominals(self) -> tuple[tuple[float, ...], tuple[float, ...]]:
        return (), ()

    def evidence(self, x: Array, v: Array) -> str:
        return (f"series spring {self.k:.4g} N/m and dashpot {self.c:.4g} N s/m: relaxation "
                f"time {self.tau:.3g} s (corner {1 / (2 * math.pi * self.tau):.3g} Hz)")


def jenkins_secant(k: float, fs: float, amplitude: float, omega: float) -> tuple[float, float]:
    """Describing function of an elastic-perfectly-plastic element (a Jenkins element).

    Cycle ``x = A cos(w t)`` in the periodic state; yield displacement ``x_y = fs / k``.  For
    ``A <= x_y`` the spring alone, ``(k, 0)``; beyond it, with ``cos(th) = 1 - 2 x_y / A``,

        k_eq = (k / pi) (th - sin(2 th) / 2),    E = 4 fs (A - x_y),    c_eq = E / (pi w A^2)

    Parameters
    ----------
    k : float  [N/m]   fs : float  [N]   amplitude : float  [m]   omega : float  [rad/s]

    Returns
    -------
    (k_eq [N/m], c_eq [N s/m])
    """
    if k <= 0.0 or amplitude <= 0.0:
        return 0.0, 0.0
    xy = fs / k
    if amplitude <= xy:
        return k, 0.0
    th = math.acos(1.0 - 2.0 * xy / amplitude)
    k_eq = (k / math.pi) * (th - 0.5 * math.sin(2.0 * th))
    e = 4.0 * fs * (amplitude - xy)
    return k_eq, e / (math.pi * omega * amplitude**2)


def _slider_rate(k: Array | float, fs: Array | float, w: Array, z: Array) -> Array:
    # elastic unless the slider is at its limit and the motion pushes it further
    slip = ((z >= fs) & (w > 0)) | ((z <= -fs) & (w < 0))
    return np.where(slip, 0.0, k * w)


@dataclass(frozen=True)
class Jenkins(MemoryTerm):
    """Jenkins element: a spring ``k`` in series with a Coulomb slider of slip force ``fs``.

    State ``z`` [N], the spring's force; elastic-perfectly-plastic: ``dz/dt = k v`` while
    ``|z| < fs`` or the motion unloads the spring (``z v < 0``), ``dz/dt = 0`` while the slider
    slips; ``f = clip(z, -fs, fs)``.  The switch is exact in the law (no regularisation): in
    the fixed-step RK4 the slip onset falls inside a step, where the rate jumps, so the
    integration is first order there (as for an ideal Coulomb step) and the state may pass
    ``fs`` by at most ``h k |v|`` within a step; the force is clipped to ``|f| <= fs`` and the
    overshoot is undone by the next unloading.  Stores ``z^2 / (2 k)``; dissipates ``fs |v|``
    while slipping.  Rate-independent hysteresis: its loop depends on the amplitude only.

    Parameters
    ----------
    k : float  [N/m]   spring, >= 0
    fs : float  [N]    slip force, >= 0
    """

    type: ClassVar[str] = "jenkins"
    ME_REFUSAL: ClassVar[str] = (
        "its slider's state rate jumps between stick and slip, and Model Exchange has no event "
        "indicators for that switch (the ODE solver fails or drifts): export Co-Simulation")
    PARAMS: ClassVar[tuple[str, ...]] = ("k", "fs")
    UNITS: ClassVar[dict[str, str]] = {"k": "N/m", "fs": "N"}
    NONNEGATIVE: ClassVar[tuple[str, ...]] = ("k", "fs")
    N_STATES: ClassVar[int] = 1
    C_CODE: ClassVar[int] = 10
    C_CASE: ClassVar[str] = """
        *cons = z[0] > p[1] ? p[1] : (z[0] < -p[1] ? -p[1] : z[0]);
        *diss = 0.0;"""
    C_RATE: ClassVar[str] = """
        dz[0] = ((z[0] >= p[1] && w > 0.0) || (z[0] <= -p[1] && w < 0.0)) ? 0.0 : p[0] * w;"""
    C_POWER: ClassVar[str] = """
        *pst = p[0] > 0.0 ? z[0] * dz[0] / p[0] : 0.0;"""
    EFFECT: ClassVar[EffectInfo | None] = EffectInfo(
        "Jenkins element (rate-independent hysteresis: stick-slip of a spring and slider)",
        "a parallelogram loop: slope k after each reversal up to +-fs, then flat; its shape "
        "changes with the amplitude, not with the frequency")
    AUTO: ClassVar[int] = 1
    k: float = 0.0
    fs: float = 0.0

    def _slope(self) -> float:
        return self.k

    def force_state(self, x: ArrayLike, v: ArrayLike, z: ArrayLike) -> Array:
        x, v = np.broadcast_arrays(_arr(x), _arr(v))
        return np.clip(_arr(z)[..., 0], -self.fs, self.fs) + 0.0 * x

    def state_rate(self, x: ArrayLike, v: ArrayLike, z: ArrayLike) -> Array:
        x, v = np.broadcast_arrays(_arr(x), _arr(v))
        return _slider_rate(self.k, self.fs, v, _arr(z)[..., 0])[..., None]

    def stored_energy(self, z: ArrayLike) -> Array:
        z0 = _arr(z)[..., 0]
        return 0.5 * z0**2 / self.k if self.k > 0 else 0.0 * z0

    def stored_power(self, z: ArrayLike, dz: ArrayLike) -> Array:
        z0, d0 = _arr(z)[..., 0], _arr(dz)[..., 0]
        return z0 * d0 / self.k if self.k > 0 else 0.0 * z0

    def static_state(self, x: ArrayLike) -> Array:
        return np.clip(self.k * _arr(x), -self.fs, self.fs)[..., None]

    def slip_limits(self) -> Array:
        """``(fs,)``: the spring force where the slider slips [N]."""
        return np.array([self.fs])

    def periodic(self, x: Array, v: Array, period: float) -> tuple[Array, Array, Array]:
        """Exact on the path linear between samples (:func:`joints.laws.periodic.sliders`)."""
        f, kx = periodic.sliders(np.array([self.k]), np.array([self.fs]), x)
        return f, kx, np.zeros(x.size)

    def secant(self, amplitude: float, omega: float) -> tuple[float, float]:
        return jenkins_secant(self.k, self.fs, amplitude, omega)

    def nominals(self) -> tuple[tuple[float, ...], tuple[float, ...]]:
        return ((self.fs / self.k,) if self.k > 0 and self.fs > 0 else ()), ()

    def evidence(self, x: Array, v: Array) -> str:
        return (f"spring {self.k:.4g} N/m sticking up to {self.fs:.3g} N (slip beyond "
                f"{self.fs / self.k if self.k else math.inf:.3g} m)")


def iwan_elements(fs: float, kt: float, chi: float, beta: float
                  ) -> tuple[Array, Array, float, float, float]:
    """The Jenkins elements of the discretised Segalman Iwan law.

    Slip-displacement density ``rho(phi) = R phi^chi`` on ``0 < phi < phi_max`` plus
    ``S delta(phi - phi_max)`` (Segalman 2005), with

        phi_max = fs (1 + beta) / (kt (beta + (chi + 1) / (chi + 2)))
        R = fs (chi + 1) / (phi_max^(chi + 2) (beta + (chi + 1) / (chi + 2)))
        S = (fs / phi_max) beta / (beta + (chi + 1) / (chi + 2))

    so that ``kt = int rho`` (the stiffness at rest) and ``fs = int phi rho`` (the macroslip
    force).  The continuous part is cut into ``IWAN_ELEMENTS - 1`` cells, the first
    ``[0, IWAN_PHI_MIN phi_max]``, the rest geometric up to ``phi_max``; each cell is one
    Jenkins element of stiffness ``k_i = int_cell rho`` and slip force ``f_i = int_cell phi
    rho``, so ``sum k_i = kt`` and ``sum f_i = fs`` exactly.  The Dirac part is the last
    element (stiffness S, slip force S phi_max).

    Returns
    -------
    (k [N/m] (IWAN_ELEMENTS,), f [N] (IWAN_ELEMENTS,), phi_max [m], R, S [N/m])
    """
    m = IWAN_ELEMENTS - 1
    if fs <= 0.0 or kt <= 0.0:
        return np.zeros(IWAN_ELEMENTS), np.zeros(IWAN_ELEMENTS), 0.0, 0.0, 0.0
    q = beta + (chi + 1.0) / (chi + 2.0)
    phi_max = fs * (1.0 + beta) / (kt * q)
    r = fs * (chi + 1.0) / (phi_max ** (chi + 2.0) * q)
    s = fs * beta / (q * phi_max)
    edges = np.concatenate([[0.0], phi_max * np.geomspace(IWAN_PHI_MIN, 1.0, m)])
    a, b = edges[:-1], edges[1:]
    k = r * (b ** (chi + 1.0) - a ** (chi + 1.0)) / (chi + 1.0)
    f = r * (b ** (chi + 2.0) - a ** (chi + 2.0)) / (chi + 2.0)
    return np.append(k, s), np.append(f, s * phi_max), phi_max, r, s


def _iwan_c_elements() -> str:
    # the same arithmetic as iwan_elements, in C (one cell edge after another)
    return f"""
        double ke[{IWAN_ELEMENTS}], fe[{IWAN_ELEMENTS}];
        int ie;
        if (p[0] > 0.0 && p[1] > 0.0) {{
            const double q = p[3] + (p[2] + 1.0) / (p[2] + 2.0);
            const double phim = p[0] * (1.0 + p[3]) / (p[1] * q);
            const double rr = p[0] * (p[2] + 1.0) / (pow(phim, p[2] + 2.0) * q);
            double a = 0.0;
            for (ie = 0; ie < {IWAN_ELEMENTS - 1}; ++ie) {{
                const double b = phim * pow({IWAN_PHI_MIN!r}, 1.0 - (double)ie / {IWAN_ELEMENTS - 2}.0);
                ke[ie] = rr * (pow(b, p[2] + 1.0) - pow(a, p[2] + 1.0)) / (p[2] + 1.0);
                fe[ie] = rr * (pow(b, p[2] + 2.0) - pow(a, p[2] + 2.0)) / (p[2] + 2.0);
                a = b;
            }}
            ke[{IWAN_ELEMENTS - 1}] = p[0] * p[3] / (q * phim);
            fe[{IWAN_ELEMENTS - 1}] = ke[{IWAN_ELEMENTS - 1}] * phim;
        }} else {{
            for (ie = 0; ie < {IWAN_ELEMENTS}; ++ie) ke[ie] = fe[ie] = 0.0;
        }}"""


@dataclass(frozen=True)
class Iwan(MemoryTerm):
    """Segalman's four-parameter Iwan element: microslip spreading to macroslip.

    A parallel array of Jenkins elements whose slip displacements are distributed with the
    density of :func:`iwan_elements`.  At small amplitude ``A`` it dissipates per cycle the
    power law ``E = 4 R A^(chi + 3) / ((chi + 2)(chi + 3))`` (microslip, the measured
    behaviour of bolted joints, ``-1 < chi <= 0`` typically); at ``A >= phi_max`` every
    element slips and the joint carries ``fs``.  ``beta`` sets the share of the stiffness
    that holds until macroslip (the Dirac part).  Simulated as ``IWAN_ELEMENTS`` Jenkins
    elements (one state each, the element's spring force), each exact as in
    :class:`Jenkins`; their describing function is exact for the discretised law
    (:meth:`secant`); against the continuous law (:meth:`continuous_secant`) the
    discretisation changes the energy per cycle by at most 4.3 % and ``k_eq`` by 0.6 % over
    ``0.01 phi_max <= A <= phi_max`` at chi = -0.5, beta = 0.1 (``tests/test_memory.py``),
    and below ``IWAN_PHI_MIN phi_max`` no element slips (no dissipation).

    Parameters
    ----------
    fs : float  [N]     macroslip force, >= 0
    kt : float  [N/m]   stiffness at rest (tangent of a small motion), >= 0
    chi : float  [-]    exponent of the microslip power law, > -1
    beta : float  [-]   ratio of the Dirac part to the continuous part, >= 0
    """

    type: ClassVar[str] = "iwan"
    ME_REFUSAL: ClassVar[str] = (
        "its slider's state rate jumps between stick and slip, and Model Exchange has no event "
        "indicators for that switch (the ODE solver fails or drifts): export Co-Simulation")
    PARAMS: ClassVar[tuple[str, ...]] = ("fs", "kt", "chi", "beta")
    UNITS: ClassVar[dict[str, str]] = {"fs": "N", "kt": "N/m", "chi": "1", "beta": "1"}
    NONNEGATIVE: ClassVar[tuple[str, ...]] = ("fs", "kt", "beta")
    N_STATES: ClassVar[int] = IWAN_ELEMENTS
    C_CODE: ClassVar[int] = 11
    C_CASE: ClassVar[str] = _iwan_c_elements() + """
        *cons = 0.0;
        for (ie = 0; ie < """ + str(IWAN_ELEMENTS) + """; ++ie)
            *cons += z[ie] > fe[ie] ? fe[ie] : (z[ie] < -fe[ie] ? -fe[ie] : z[ie]);
        *diss = 0.0;
        if (dz) {
            for (ie = 0; ie < """ + str(IWAN_ELEMENTS) + """; ++ie)
                dz[ie] = ((z[ie] >= fe[ie] && w > 0.0) || (z[ie] <= -fe[ie] && w < 0.0))
                         ? 0.0 : ke[ie] * w;
        }"""
    C_RATE: ClassVar[str] = ""   # the rates are set in the case (they share its elements)
    C_POWER: ClassVar[str] = _iwan_c_elements() + """
        *pst = 0.0;
        for (ie = 0; ie < """ + str(IWAN_ELEMENTS) + """; ++ie)
            if (ke[ie] > 0.0) *pst += z[ie] * dz[ie] / ke[ie];"""
    EFFECT: ClassVar[EffectInfo | None] = EffectInfo(
        "Iwan element (rate-independent microslip hysteresis of bolted joints)",
        "a loop with rounded ends whose area grows as a power (3 + chi) of the amplitude, "
        "independent of the frequency")
    AUTO: ClassVar[int] = 1
    fs: float = 0.0
    kt: float = 0.0
    chi: float = -0.5
    beta: float = 0.0

    def __post_init__(self) -> None:
        super().__post_init__()
        if not self.chi > -1.0:
            raise InputError(f"iwan term: parameter 'chi' must be > -1, got {self.chi!r}")

    def elements(self) -> tuple[Array, Array]:
        """Stiffness [N/m] and slip force [N] of each Jenkins element (:func:`iwan_elements`)."""
        cached = self.__dict__.get("_elements")
        if cached is None:
            k, f, *_ = iwan_elements(self.fs, self.kt, self.chi, self.beta)
            cached = (k, f)
            object.__setattr__(self, "_elements", cached)   # frozen: computed once
        return cached

    def slip_limits(self) -> Array:
        """The slip force of each Jenkins element [N]."""
        return self.elements()[1].copy()

    def _slope(self) -> float:
        return self.kt

    def force_state(self, x: ArrayLike, v: ArrayLike, z: ArrayLike) -> Array:
        x, v = np.broadcast_arrays(_arr(x), _arr(v))
        _, f = self.elements()
        return np.sum(np.clip(_arr(z), -f, f), axis=-1) + 0.0 * x

    def state_rate(self, x: ArrayLike, v: ArrayLike, z: ArrayLike) -> Array:
        x, v = np.broadcast_arrays(_arr(x), _arr(v))
        k, f = self.elements()
        return _slider_rate(k, f, np.asarray(v)[..., None], _arr(z))

    def stored_energy(self, z: ArrayLike) -> Array:
        k, _ = self.elements()
        kk = np.where(k > 0, k, 1.0)
        return np.sum(np.where(k > 0, 0.5 * _arr(z) ** 2 / kk, 0.0), axis=-1)

    def stored_power(self, z: ArrayLike, dz: ArrayLike) -> Array:
        k, _ = self.elements()
        kk = np.where(k > 0, k, 1.0)
        return np.sum(np.where(k > 0, _arr(z) * _arr(dz) / kk, 0.0), axis=-1)

    def static_state(self, x: ArrayLike) -> Array:
        k, f = self.elements()
        return np.clip(k * _arr(x)[..., None], -f, f)

    def periodic(self, x: Array, v: Array, period: float) -> tuple[Array, Array, Array]:
        """Exact on the path linear between samples: its Jenkins elements
        (:func:`joints.laws.periodic.sliders`)."""
        k, fs = self.elements()
        f, kx = periodic.sliders(np.asarray(k, float), np.asarray(fs, float), x)
        return f, kx, np.zeros(x.size)

    def secant(self, amplitude: float, omega: float) -> tuple[float, float]:
        """Exact describing function of the discretised law: the sum over its elements."""
        k, f = self.elements()
        parts = [jenkins_secant(float(a), float(b), amplitude, omega)
                 for a, b in zip(k, f, strict=True) if a > 0]
        return (sum(p[0] for p in parts), sum(p[1] for p in parts))

    def continuous_secant(self, amplitude: float, omega: float) -> tuple[float, float]:
        """Describing function of the continuous law in microslip (``A <= phi_max``).

        ``E = 4 R A^(chi + 3) / ((chi + 2)(chi + 3))`` (Segalman's power law), ``c_eq = E /
        (pi w A^2)``; ``k_eq = S + R int_A^phi_max phi^chi dphi + R A^(chi + 1) I(chi)`` with
        ``I = int_0^1 s^chi k1(s) ds``, ``k1`` the unit Jenkins element's ``k_eq`` at slip
        displacement ``s A`` (a one-dimensional quadrature of a known integrand).
        """
        _, _, phim, r, s = iwan_elements(self.fs, self.kt, self.chi, self.beta)
        if phim == 0.0:
            return 0.0, 0.0
        a = amplitude
        if a > phim:
            raise InputError(f"iwan continuous_secant: amplitude {a!r} m is beyond microslip "
                             f"(phi_max = {phim:.4g} m)")
        ch = self.chi
        e = 4.0 * r * a ** (ch + 3.0) / ((ch + 2.0) * (ch + 3.0))
        # I(chi): s in (0, 1], unit element k_eq(s) = (th - sin 2th / 2) / pi, cos th = 1 - 2 s;
        # substitute s = u^(1/(chi+1)) to remove the endpoint singularity of s^chi
        from scipy.integrate import quad

        def integrand(u: float) -> float:
            s_ = u ** (1.0 / (ch + 1.0))
            th = math.acos(1.0 - 2.0 * s_)
            return (th - 0.5 * math.sin(2.0 * th)) / math.pi / (ch + 1.0)

        val, _ = quad(integrand, 0.0, 1.0, epsabs=1e-13, epsrel=1e-12, limit=200)
        k_eq = s + r * (phim ** (ch + 1.0) - a ** (ch + 1.0)) / (ch + 1.0) \
            + r * a ** (ch + 1.0) * val
        return k_eq, e / (math.pi * omega * a * a)

    def nominals(self) -> tuple[tuple[float, ...], tuple[float, ...]]:
        return ((self.fs / self.kt,) if self.kt > 0 and self.fs > 0 else ()), ()

    def evidence(self, x: Array, v: Array) -> str:
        _, _, phim, _, _ = iwan_elements(self.fs, self.kt, self.chi, self.beta)
        return (f"microslip from rest (stiffness {self.kt:.4g} N/m) to macroslip at "
                f"{self.fs:.3g} N beyond {phim:.3g} m, loss power 3 + chi = {3 + self.chi:.3g}")


@dataclass(frozen=True)
class BoucWen(MemoryTerm):
    """Bouc-Wen hysteresis: ``f = z`` with

        dz/dt = alpha v - beta (gamma |v| |z|^(nu - 1) z + delta v |z|^nu)

    written ``gamma |v| |z|^nu sign(z)`` so that ``0 <= nu < 1`` has no singularity at z = 0.
    Smooth rate-independent hysteresis: the slope ``alpha`` at rest, ``alpha + beta (gamma -
    delta) |z|^nu`` just after a reversal, saturating at
    ``z_max = (alpha / (beta (gamma + delta)))^(1/nu)``.  A linear part of the joint
    (``alpha_bw k x`` in other writings) is a separate ``linear`` term.

    Identifiable: only the products ``beta gamma`` and ``beta delta`` enter the law (scale
    ``beta`` by ``s`` and ``gamma``, ``delta`` by ``1/s``: the same force), so a fit fixes
    ``beta`` (to 1, or to its given value) and estimates ``alpha``, ``gamma``, ``delta``, ``nu``.
    Stores ``z^2 / (2 alpha)``; dissipates ``(beta / alpha) |z|^nu (gamma |v| |z| + delta v
    z)``, never negative when ``gamma >= |delta|`` (the thermodynamically admissible range).

    Parameters
    ----------
    alpha : float  [N/m]     slope at rest, >= 0
    beta : float  [N^-nu / m]   scale of the hysteretic part, >= 0 (its unit depends on
        ``nu``: the joint file and the FMU carry it as a plain number)
    gamma : float  [-]   weight of the ``|v|`` (loop-shape) part
    delta : float  [-]   weight of the ``v`` part
    nu : float  [-]      smoothness exponent, >= 0 (large: sharp, Jenkins-like)
    """

    type: ClassVar[str] = "bouc_wen"
    PARAMS: ClassVar[tuple[str, ...]] = ("alpha", "beta", "gamma", "delta", "nu")
    #: beta's unit, N^-nu / m, depends on nu: the joint file and the FMU carry it as a number
    UNITS: ClassVar[dict[str, str]] = {"alpha": "N/m", "beta": "1", "gamma": "1",
                                       "delta": "1", "nu": "1"}
    NONNEGATIVE: ClassVar[tuple[str, ...]] = ("alpha", "beta", "nu")
    N_STATES: ClassVar[int] = 1
    C_CODE: ClassVar[int] = 12
    C_CASE: ClassVar[str] = """
        *cons = z[0];
        *diss = 0.0;"""
    C_RATE: ClassVar[str] = """
        {
            const double az = pow(fabs(z[0]), p[4]);
            const double sz = (double)((z[0] > 0.0) - (z[0] < 0.0));
            dz[0] = p[0] * w - p[1] * (p[2] * fabs(w) * az * sz + p[3] * w * az);
        }"""
    C_POWER: ClassVar[str] = """
        *pst = p[0] > 0.0 ? z[0] * dz[0] / p[0] : 0.0;"""
    EFFECT: ClassVar[EffectInfo | None] = EffectInfo(
        "Bouc-Wen hysteresis (smooth rate-independent hysteresis)",
        "a smooth loop that saturates at large amplitude; its shape changes with the amplitude, "
        "not with the frequency")
    AUTO: ClassVar[int] = 1
    alpha: float = 0.0
    beta: float = 1.0
    gamma: float = 0.0
    delta: float = 0.0
    nu: float = 1.0

    def _slope(self) -> float:
        return self.alpha

    def force_state(self, x: ArrayLike, v: ArrayLike, z: ArrayLike) -> Array:
        x, v = np.broadcast_arrays(_arr(x), _arr(v))
        return _arr(z)[..., 0] + 0.0 * x

    def state_rate(self, x: ArrayLike, v: ArrayLike, z: ArrayLike) -> Array:
        x, v = np.broadcast_arrays(_arr(x), _arr(v))
        z0 = _arr(z)[..., 0]
        az = np.abs(z0) ** self.nu
        return (self.alpha * v - self.beta * (self.gamma * np.abs(v) * az * np.sign(z0)
                                              + self.delta * v * az))[..., None]

    def stored_energy(self, z: ArrayLike) -> Array:
        z0 = _arr(z)[..., 0]
        return 0.5 * z0**2 / self.alpha if self.alpha > 0 else 0.0 * z0

    def stored_power(self, z: ArrayLike, dz: ArrayLike) -> Array:
        z0, d0 = _arr(z)[..., 0], _arr(dz)[..., 0]
        return z0 * d0 / self.alpha if self.alpha > 0 else 0.0 * z0

    @property
    def z_max(self) -> float:
        """Saturation force [N] of a monotone loading (inf when it never saturates)."""
        g = self.beta * (self.gamma + self.delta)
        if g <= 0 or self.nu <= 0:
            return math.inf
        return (self.alpha / g) ** (1.0 / self.nu)

    def rate_bound(self, d_ref: float, w_ref: float) -> float:
        zm = min(self.z_max, self.alpha * d_ref) if d_ref > 0 else self.z_max
        if not math.isfinite(zm) or zm <= 0:
            return 0.0
        return self.nu * self.beta * (abs(self.gamma) + abs(self.delta)) * zm ** (self.nu - 1) \
            * w_ref if self.nu >= 1 else 0.0

    def evidence(self, x: Array, v: Array) -> str:
        return (f"smooth hysteresis: slope {self.alpha:.4g} N/m at rest, saturating near "
                f"{self.z_max:.3g} N (beta gamma = {self.beta * self.gamma:.3g}, beta delta = "
                f"{self.beta * self.delta:.3g}, nu = {self.nu:.3g})")


# -- describing function by integrating the states over cycles --------------------------------
def describing_function(terms: tuple[Term, ...] | Term, x0: float, amplitude: float,
                        omega: float, steps: int = 2000, max_cycles: int = 60,
                        rtol: float = 1e-9, loop: bool = False) -> dict[str, Any]:
    """First-harmonic balance of laws with memory over the periodic cycle.

    The link is driven ``x = x0 + A cos(w t)`` from the unloaded state at ``x0`` (the states
    taken as after ``x0`` was applied slowly from rest, :meth:`Term.static_state`); the
    internal states are integrated cycle after cycle (RK4, ``steps`` per cycle, split at the
    reversals) until a cycle's end state repeats within ``rtol`` of its scale; over the last
    cycle

        k_eq = 1/(pi A) int f cos(theta),   c_eq = -1/(pi A w) int f sin(theta),
        E = pi c_eq w A^2 [J],   eta = c_eq w / k_eq

    Parameters
    ----------
    terms : Term or tuple of Term   the joint's terms (memoryless ones too)
    x0 : float  [m]   amplitude : float  [m] > 0   omega : float  [rad/s] > 0
    loop : bool   also return the periodic cycle: ``x`` [m] and ``force`` [N], arrays of
        ``steps + 1`` samples over one period (the hysteresis loop)

    Returns
    -------
    dict with k_eq [N/m], c_eq [N s/m], energy [J], loss_factor, cycles (and x, force)
    """
    ts = (terms,) if isinstance(terms, Term) else tuple(terms)
    if not (amplitude > 0 and omega > 0):
        raise InputError(f"describing function: amplitude and omega must be > 0, got "
                         f"{amplitude!r}, {omega!r}")
    mem = [t for t in ts if t.N_STATES]
    other = [t for t in ts if not t.N_STATES]
    zs = [t.static_state(x0) for t in mem]
    n = max(2, steps // 2) * 2
    h = 2 * math.pi / n    # in theta
    th = np.arange(n + 1) * h

    def xv(theta: float) -> tuple[float, float]:
        return x0 + amplitude * math.cos(theta), -amplitude * omega * math.sin(theta)

    def rates(theta: float, z: list[Array]) -> list[Array]:
        x, v = xv(theta)
        return [t.state_rate(x, v, zi) / omega for t, zi in zip(mem, z, strict=True)]

    def force(theta: float, z: list[Array]) -> float:
        x, v = xv(theta)
        f = sum(float(t.force(x, v)) for t in other)
        return f + sum(float(t.force_state(x, v, zi)) for t, zi in zip(mem, z, strict=True))

    cycles = 0
    f = np.zeros(n + 1)
    last = complex(math.nan, math.nan)
    for _ in range(max_cycles):
        cycles += 1
        start = [z.copy() for z in zs]
        f[0] = force(0.0, zs)
        zmax = max([0.0] + [float(np.max(np.abs(z))) for z in zs])
        for i in range(n):
            a = th[i]
            # the midpoint of a step never sits on a reversal (n even: theta = pi is a node);
            # evaluate the velocity sign inside the step so the slider rates see the motion
            k1 = rates(a + 1e-12 * h, zs)
            k2 = rates(a + h / 2, [z + h / 2 * k for z, k in zip(zs, k1, strict=True)])
            k3 = rates(a + h / 2, [z + h / 2 * k for z, k in zip(zs, k2, strict=True)])
            k4 = rates(a + h - 1e-12 * h, [z + h * k for z, k in zip(zs, k3, strict=True)])
            zs = [z + h / 6 * (p + 2 * q + 2 * r + s)
                  for z, p, q, r, s in zip(zs, k1, k2, k3, k4, strict=True)]
            f[i + 1] = force(th[i + 1], zs)
            zmax = max([zmax] + [float(np.max(np.abs(z))) for z in zs])
        # the states' size over the cycle (not at its end, where they may pass through zero)
        scale = max(zmax, 1e-300)
        change = max([float(np.max(np.abs(z - s))) for z, s in zip(zs, start, strict=True)]
                     + [0.0])
        if change <= rtol * scale:
            break
        # or the first harmonic itself repeats (states that creep by rounding-level amounts
        # per cycle, e.g. a Bouc-Wen loop at a vanishing amplitude, leave it unchanged)
        harmonic = complex(float(np.sum(f[:-1] * np.cos(th[:-1]))),
                           float(np.sum(f[:-1] * np.sin(th[:-1]))))
        if cycles > 1 and abs(harmonic - last) <= rtol * max(abs(harmonic), 1e-300):
            break
        last = harmonic
    # trapezoid over the periodic cycle: spectrally accurate for smooth periodic integrands
    fc = float(np.sum(f[:-1] * np.cos(th[:-1]))) * h
    fs_ = float(np.sum(f[:-1] * np.sin(th[:-1]))) * h
    k_eq = fc / (math.pi * amplitude)
    c_eq = -fs_ / (math.pi * amplitude * omega)
    e = math.pi * c_eq * omega * amplitude**2
    out: dict[str, Any] = {"k_eq": k_eq, "c_eq": c_eq, "energy": e,
                           "loss_factor": c_eq * omega / k_eq if k_eq != 0 else math.inf,
                           "cycles": cycles}
    if loop:
        out["x"] = x0 + amplitude * np.cos(th)
        out["force"] = f.copy()
    return out
