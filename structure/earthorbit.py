"""1 g versus orbit: each link's k, c and the boom's modes in both states, with the differences.

The paper's Fig. 13: on the ground the weight outboard of a joint sets it at a static
deflection (the "Earth IC") and small vibrations see the slopes of its force-state surface
there; in orbit the same joint sits at the unloaded "Space IC" and sees other slopes.  For
a nonlinear joint the two can differ completely, and with them the boom's modes.  This
module linearizes the same boom about both states (:mod:`structure.statics`,
:mod:`structure.modes`) and puts the results side by side.

Differences are ``orbit - earth``, and relative ones ``(orbit - earth) / earth``: what a
1 g test misses about the boom in flight.

Examples
--------
>>> from joints.laws.surface import Surface
>>> from joints.laws.terms import Linear, Cubic
>>> from structure.boom import Boom, Link
>>> boom = Boom((2.0,), (Link(Surface((Linear(k=8000.0), Cubic(k3=4.5e9)))),), g=9.81)
>>> eo = earth_orbit(boom)
>>> round(eo.earth_links[0].k), round(eo.orbit_links[0].k)
(30053, 8000)
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from joints.errors import InputError
from joints.linearize.linearization import Linearization, tangent
from joints.linearize.reference import EarthSpace, StateLinearization
from structure.boom import Boom
from structure.linear import LinearBoom
from structure.modes import ModalResult, Mode, boom_modes


@dataclass(frozen=True)
class LinkProperties:
    """A link's reference state and its linearization there.

    Parameters
    ----------
    x0 : float  [m]   representative static displacement of the link (``d_j``)
    load : float  [N]   static load it carries
    band : (float, float)  [m]   its stick band (``(x0, x0)`` when the state is unique)
    k : float  [N/m]   stiffness of the linearization
    c : float  [N s/m]   damping of the linearization
    method : str   "tangent" or "secant"
    amplitude : float or None  [m]   secant amplitude of the link's relative motion
    frequency : float or None  [Hz]   secant frequency (that of the boom's first flexible mode)
    kink : bool   a tangent taken where the law is not differentiable (see ``message``)
    message : str   notes of the static state and the linearization ("" when all is well)
    linearization : joints.linearize.linearization.Linearization or None   the link's linearization itself
    """

    x0: float
    load: float
    band: tuple[float, float]
    k: float
    c: float
    method: str
    amplitude: float | None
    frequency: float | None
    kink: bool
    message: str
    linearization: Linearization | None = field(default=None, compare=False, repr=False)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready form."""
        return {"x0": self.x0, "k": self.k, "c": self.c, "load": self.load,
                "band": list(self.band), "method": self.method, "amplitude": self.amplitude,
                "frequency": self.frequency, "kink": self.kink, "message": self.message}


def _rel(new: float, old: float) -> float | None:
    return (new - old) / old if old != 0 and math.isfinite(new) and math.isfinite(old) else None


def _mac(a: np.ndarray, b: np.ndarray) -> float:
    den = float(np.dot(a, a) * np.dot(b, b))
    return float(np.dot(a, b) ** 2 / den) if den > 0 else 0.0


def _lin_for_links(res: ModalResult) -> LinearBoom:
    """The linearization whose link k, c the table shows: the tangent, or the secant of the
    first flexible mode."""
    flex = res.flexible()
    if len(res.linearizations) == 1 or not flex:
        return res.linearizations[0]
    return res.linearizations[flex[0]]


def _links(res: ModalResult) -> tuple[LinkProperties, ...]:
    lin = _lin_for_links(res)
    out = []
    for j, st in enumerate(res.equilibrium.links):
        amp = None if lin.amplitude is None else float(lin.amplitude[j])
        note = "; ".join(m for m in (st.message, lin.links[j].message if lin.links else "") if m)
        out.append(LinkProperties(st.x0, st.load, st.band, float(lin.k[j]), float(lin.c[j]),
                                  lin.method, amp, lin.frequency, bool(lin.kinks[j]), note,
                                  lin.links[j] if lin.links else None))
    return tuple(out)


@dataclass(frozen=True, eq=False)
class EarthOrbit:
    """A boom linearized about its 1 g and its orbit state.

    Parameters
    ----------
    boom : Boom
    earth, orbit : ModalResult   modes and reference states (``structure.modes``)
    earth_links, orbit_links : tuple of LinkProperties   link ``j`` at index ``j-1``
    amplitude : float or None  [m]   secant amplitude (None: tangent)
    """

    boom: Boom
    earth: ModalResult
    orbit: ModalResult
    earth_links: tuple[LinkProperties, ...]
    orbit_links: tuple[LinkProperties, ...]
    amplitude: float | None

    def mode_pairs(self) -> list[tuple[Mode, Mode, float]]:
        """Earth and orbit modes paired by rank (ascending frequency), with the MAC of their
        real shapes; rigid-body modes pair with each other."""
        return [(a, b, _mac(a.shape, b.shape))
                for a, b in zip(self.earth.modes, self.orbit.modes, strict=False)]

    def link_differences(self) -> list[dict[str, float | None]]:
        """Per link: ``dx0``, ``dk``, ``dc`` (orbit - earth) and ``dk_rel``, ``dc_rel``."""
        return [{"dx0": o.x0 - e.x0, "dk": o.k - e.k, "dc": o.c - e.c,
                 "dk_rel": _rel(o.k, e.k), "dc_rel": _rel(o.c, e.c)}
                for e, o in zip(self.earth_links, self.orbit_links, strict=True)]

    def mode_differences(self) -> list[dict[str, Any]]:
        """Per mode pair: frequencies, damping ratios, their differences (orbit - earth), MAC."""
        out = []
        for a, b, mac in self.mode_pairs():
            za, zb = a.damping_ratio, b.damping_ratio
            dz = zb - za if math.isfinite(za) and math.isfinite(zb) else None
            out.append({"kind": [a.kind, b.kind], "earth_frequency": a.frequency,
                        "orbit_frequency": b.frequency, "df": b.frequency - a.frequency,
                        "df_rel": _rel(b.frequency, a.frequency),
                        "earth_damping_ratio": za if math.isfinite(za) else None,
                        "orbit_damping_ratio": zb if math.isfinite(zb) else None,
                        "dzeta": dz, "mac": mac})
        return out

    def joint_states(self, link: int) -> EarthSpace:
        """Link ``link`` (1-based) as a :class:`joints.linearize.reference.EarthSpace`: its static states
        and linearizations in 1 g and in orbit, for the joint-level figures of
        :mod:`joints.plots.linearization` (the paper's Fig. 13)."""
        if not 1 <= link <= self.boom.n_nodes:
            raise InputError(f"link must be within 1..{self.boom.n_nodes}, got {link!r}")
        law = self.boom.links[link - 1].law
        states = []
        for name, res, props in (("earth", self.earth, self.earth_links),
                                 ("space", self.orbit, self.orbit_links)):
            st = res.equilibrium.links[link - 1]
            lin = props[link - 1].linearization
            sec = lin if lin is not None and lin.kind == "secant" else None
            states.append(StateLinearization(name, st, tangent(law, st.x0, 0.0), sec))
        off = self.boom.offload
        load = self.earth_links[link - 1].load
        return EarthSpace(states[0], states[1], load / (1.0 - off) if off < 1.0 else load, off)

    def to_dict(self) -> dict[str, Any]:
        """The ``forcestate earth-orbit --json`` object."""
        return {
            "source": self.boom.source, "base": self.boom.base, "g_eff": self.boom.g_eff,
            "method": "tangent" if self.amplitude is None else "secant",
            "amplitude": self.amplitude, "dofs": list(self.earth.dofs),
            "links": [{"earth": e.to_dict(), "orbit": o.to_dict()}
                      for e, o in zip(self.earth_links, self.orbit_links, strict=True)],
            "modes": {"earth": self.earth.to_dict()["modes"], "orbit": self.orbit.to_dict()["modes"]},
            "differences": {"convention": "orbit - earth; relative: (orbit - earth) / earth",
                            "links": self.link_differences(), "modes": self.mode_differences()},
            "equilibrium": {"earth": self.earth.equilibrium.to_dict(),
                            "orbit": self.orbit.equilibrium.to_dict()},
        }

    def table(self) -> str:
        """The comparison as plain-text tables (what ``forcestate earth-orbit`` prints)."""
        b = self.boom
        base = f"free base {b.base_mass:g} kg" if b.base == "free" else "fixed base"
        how = ("tangent" if self.amplitude is None else
               f"secant, link amplitude {self.amplitude:g} m at each mode's frequency")
        lines = [f"1 g versus orbit: {b.source} ({b.n_nodes} nodes, {base}, g_eff = {b.g_eff:g} m/s^2)",
                 f"linearization: {how}", "",
                 f"{'link':>4} {'kind':>6} {'load':>9} {'x0 earth':>11} {'x0 orbit':>11} "
                 f"{'k earth':>11} {'k orbit':>11} {'dk':>8} {'c earth':>10} {'c orbit':>10} {'dc':>8}",
                 f"{'':>4} {'':>6} {'[N]':>9} {'[mm]':>11} {'[mm]':>11} {'[N/m]':>11} {'[N/m]':>11} "
                 f"{'[%]':>8} {'[N s/m]':>10} {'[N s/m]':>10} {'[%]':>8}"]
        for j, (e, o, d) in enumerate(zip(self.earth_links, self.orbit_links, self.link_differences(),
                                          strict=True), start=1):
            lines.append(f"{j:>4} {b.links[j - 1].kind:>6} {e.load:>9.4g} {1e3 * e.x0:>11.5g} "
                         f"{1e3 * o.x0:>11.5g} {e.k:>11.5g} {o.k:>11.5g} {_pct(d['dk_rel']):>8} "
                         f"{e.c:>10.4g} {o.c:>10.4g} {_pct(d['dc_rel']):>8}"
                         + ("  *" if e.kink or o.kink else ""))
        if any(e.kink or o.kink for e, o in zip(self.earth_links, self.orbit_links, strict=True)):
            lines.append("  * tangent at a kink of the law (friction step, contact edge): "
                         "its slope there is undefined; see --amplitude")
        lines += ["", f"{'mode':>4} {'kind':>10} {'f earth':>10} {'f orbit':>10} {'df':>8} "
                      f"{'zeta earth':>11} {'zeta orbit':>11} {'dzeta':>10} {'MAC':>6}",
                  f"{'':>4} {'':>10} {'[Hz]':>10} {'[Hz]':>10} {'[%]':>8} {'':>11} {'':>11} {'':>10} {'':>6}"]
        for r, md in enumerate(self.mode_differences(), start=1):
            kind = md["kind"][0] if md["kind"][0] == md["kind"][1] else "/".join(md["kind"])
            lines.append(f"{r:>4} {kind:>10} {md['earth_frequency']:>10.5g} {md['orbit_frequency']:>10.5g} "
                         f"{_pct(md['df_rel']):>8} {_num(md['earth_damping_ratio']):>11} "
                         f"{_num(md['orbit_damping_ratio']):>11} {_num(md['dzeta']):>10} {md['mac']:>6.3f}")
        return "\n".join(lines)


def _pct(v: float | None) -> str:
    return "-" if v is None else f"{100 * v:+.2f}"


def _num(v: float | None) -> str:
    return "-" if v is None else f"{v:.4g}"


def earth_orbit(boom: Boom, amplitude: float | None = None, f_ext: ArrayLike | None = None,
                rule: str = "centre") -> EarthOrbit:
    """Linearize a boom about its 1 g and orbit states and compare.

    Parameters
    ----------
    boom : Boom   its gravity and off-loading define the 1 g state
    amplitude : float, optional  [m]   None: tangent; else the secant at this link amplitude
        (see :func:`structure.modes.boom_modes`)
    f_ext : array (N,), optional  [N]   static external forces, in both states
    rule : str   representative state of a stick band ("centre" or "loaded")

    Returns
    -------
    EarthOrbit
    """
    earth = boom_modes(boom, "earth", amplitude, f_ext, rule=rule)
    orbit = boom_modes(boom, "orbit", amplitude, f_ext, rule=rule)
    return EarthOrbit(boom, earth, orbit, _links(earth), _links(orbit),
                      None if amplitude is None else float(amplitude))
