"""Linearized M, K, C of a boom about a reference state (tangent, or secant at an amplitude).

Each link's law is replaced by a spring and a damper about its static state ``d0`` (the
paper's Eq. 4 and Fig. 13), by :mod:`joints.linearize.linearization`:

* **tangent** -- the local slopes ``k = df/dx (d0, 0)``, ``c = df/dv (d0, 0)``.  Where the
  law is not differentiable at the state (an ideal Coulomb step at ``v = 0``, a deadband
  edge) the slope is undefined; the boom then uses the mean of the one-sided slopes
  (for a friction step: the law's slope beside the step, friction adding nothing) and flags
  the link in ``kinks`` -- use the secant there;
* **secant** (equivalent linearization, describing function) at the link amplitude ``a``
  [m] and frequency ``w = 2 pi f`` over ``d = d0 + a cos(t)``, ``v = -a w sin(t)``:

      k = 1/(pi a)   int_0^2pi f(d, v) cos t dt,
      c = -1/(pi a w) int_0^2pi f(d, v) sin t dt,

  which gives the correct average stiffness and energy dissipated per cycle.

The chain assembles as ``K[j-1, j-1] += k_j``, ``K[j, j] += k_j``, ``K[j-1, j] -= k_j``
(likewise C) over the degrees of freedom ``x_0`` (free base only), ``x_1 .. x_N``;
``M = diag(base_mass, m_1 .. m_N)``.

Examples
--------
>>> from joints.laws.surface import Surface
>>> from joints.laws.terms import Linear
>>> from structure.boom import Boom, Link
>>> from structure.statics import equilibrium
>>> b = Boom((1.0, 2.0), (Link(Surface((Linear(k=3.0, c=0.1),))), Link(Surface((Linear(k=5.0),)))))
>>> lin = linearize(b, equilibrium(b))
>>> lin.K.tolist()
[[8.0, -5.0], [-5.0, 5.0]]
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from joints.errors import InputError, NumericalError
from joints.laws.surface import Surface
from joints.laws.table import Table
from joints.linearize.linearization import Linearization, secant, tangent
from structure.boom import Boom
from structure.statics import Equilibrium

Array = NDArray[np.float64]

METHODS = ("tangent", "secant")


@dataclass(frozen=True, eq=False)
class LinearBoom:
    """Linearized boom: mass, stiffness and damping matrices about a reference state.

    Parameters
    ----------
    M, K, C : ndarray (n_dof, n_dof)  [kg], [N/m], [N s/m]
    k, c : ndarray (N,)  [N/m], [N s/m]   link stiffness and damping
    d0 : ndarray (N,)  [m]   link reference displacements
    dofs : tuple of str   ``"x[0]"`` (free base), ``"x[1]"`` .. ``"x[N]"``
    method : str   "tangent" or "secant"
    amplitude : ndarray (N,) or None  [m]   link amplitudes of the secant
    frequency : float or None  [Hz]   frequency of the secant
    kinks : ndarray (N,) bool   a tangent taken where the law is not differentiable
        (the tangent is meaningless there; use the secant)
    base_free : bool   the base is a degree of freedom (a rigid-body mode exists)
    links : tuple of joints.linearize.linearization.Linearization   per link, with its uncertainties and
        messages
    """

    M: Array
    K: Array
    C: Array
    k: Array
    c: Array
    d0: Array
    dofs: tuple[str, ...]
    method: str
    amplitude: Array | None
    frequency: float | None
    kinks: NDArray[np.bool_]
    base_free: bool
    links: tuple[Linearization, ...] = ()

    @property
    def n_dof(self) -> int:
        """Number of degrees of freedom."""
        return len(self.dofs)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready form."""
        return {"dofs": list(self.dofs), "method": self.method, "M": self.M.tolist(),
                "K": self.K.tolist(), "C": self.C.tolist(), "k": self.k.tolist(),
                "c": self.c.tolist(), "d0": self.d0.tolist(),
                "amplitude": None if self.amplitude is None else self.amplitude.tolist(),
                "frequency": self.frequency, "kinks": self.kinks.tolist()}


def assemble(masses: ArrayLike, k: ArrayLike, c: ArrayLike,
             base_mass: float | None = None) -> tuple[Array, Array, Array]:
    """M, K, C of a chain of masses joined by springs ``k`` and dampers ``c``.

    Parameters
    ----------
    masses : array (N,)  [kg]   node masses, node 1 next to the base
    k, c : array (N,)  [N/m], [N s/m]   link ``j`` joins node ``j-1`` (0: base) to ``j``
    base_mass : float or None  [kg]   a free base of this mass is DOF 0; None: fixed base

    Returns
    -------
    M, K, C : ndarray (n_dof, n_dof), n_dof = N (+1 for a free base)
    """
    m = np.asarray(masses, float)
    k = np.asarray(k, float)
    c = np.asarray(c, float)
    n = m.size
    if k.shape != (n,) or c.shape != (n,):
        raise InputError(f"assemble: k and c must have {n} entries, got {k.shape}, {c.shape}")
    free = base_mass is not None
    nd = n + int(free)
    # incidence of link j: +1 on its outer node, -1 on its inner node (or nothing: fixed base)
    B = np.zeros((n, nd))
    outer = np.arange(n) + int(free)
    B[np.arange(n), outer] = 1.0
    inner = outer - 1
    has = inner >= 0
    B[np.arange(n)[has], inner[has]] = -1.0
    K = B.T @ (k[:, None] * B)
    C = B.T @ (c[:, None] * B)
    M = np.diag(np.concatenate([[float(base_mass)], m]) if base_mass is not None else m)
    return M, K, C


def link_linearization(law: Surface | Table, d0: float, method: str = "tangent",
                       amplitude: float | None = None,
                       frequency: float | None = None) -> tuple[float, float, bool, Linearization]:
    """Stiffness [N/m] and damping [N s/m] of one link about ``(d0, 0)`` as the boom uses them.

    Returns ``(k, c, kink, linearization)``: ``kink`` is True when a tangent was asked for
    where the law has none (the one-sided slopes are averaged, see the module notes).  A
    secant at zero amplitude is the tangent.
    """
    if method not in METHODS:
        raise InputError(f"method must be one of {METHODS}, got {method!r}")
    if method == "secant" and amplitude is not None and amplitude > 0:
        if frequency is None:
            raise InputError("secant: a frequency [Hz] is needed with an amplitude")
        lin = secant(law, d0, amplitude, frequency)
        return lin.k, lin.c, False, lin
    lin = tangent(law, d0, 0.0)
    k, c = lin.k, lin.c
    if not math.isfinite(k):
        k = 0.5 * (lin.k_sides[0] + lin.k_sides[1])
    if not math.isfinite(c):
        c = 0.5 * (lin.c_sides[0] + lin.c_sides[1])
    if not (math.isfinite(k) and math.isfinite(c)):
        raise NumericalError(f"tangent at d0={d0:g} m has no usable slopes: {lin.message}")
    return float(k), float(c), not lin.differentiable, lin


def linearize(boom: Boom, state: Equilibrium, method: str = "tangent",
              amplitude: ArrayLike | None = None, frequency: float | None = None) -> LinearBoom:
    """M, K, C of a boom linearized about a static state.

    Parameters
    ----------
    boom : Boom
    state : Equilibrium   the reference state (``structure.statics``): links at ``(d0_j, 0)``
    method : str   "tangent" (local slopes) or "secant" (equivalent linearization)
    amplitude : float or array (N,), optional  [m]   link amplitudes of the secant (0: tangent)
    frequency : float, optional  [Hz]   frequency of the secant

    Returns
    -------
    LinearBoom
    """
    n = boom.n_nodes
    if len(state.links) != n:
        raise InputError(f"state has {len(state.links)} links, the boom {n}")
    d0 = state.d
    amp = None
    if method == "secant":
        if amplitude is None:
            raise InputError("secant: give the link amplitude(s) [m]")
        amp = np.broadcast_to(np.asarray(amplitude, float), (n,)).copy()
        if not np.all(np.isfinite(amp)) or np.any(amp < 0):
            raise InputError(f"secant: amplitudes must be finite and >= 0 m, got {amplitude!r}")
    elif method != "tangent":
        raise InputError(f"method must be one of {METHODS}, got {method!r}")
    kc = []
    for j, lk in enumerate(boom.links):
        try:
            kc.append(link_linearization(lk.law, float(d0[j]), method,
                                         None if amp is None else float(amp[j]), frequency))
        except (InputError, NumericalError) as exc:
            raise type(exc)(f"{boom.source}: link {j + 1}: {exc}") from None
    k = np.array([v[0] for v in kc])
    c = np.array([v[1] for v in kc])
    kinks = np.array([v[2] for v in kc], bool)
    free = boom.base == "free"
    M, K, C = assemble(boom.masses, k, c, boom.base_mass if free else None)
    dofs = (("x[0]",) if free else ()) + tuple(f"x[{i}]" for i in range(1, n + 1))
    return LinearBoom(M, K, C, k, c, d0, dofs, method, amp,
                      None if frequency is None else float(frequency), kinks, free,
                      tuple(v[3] for v in kc))
