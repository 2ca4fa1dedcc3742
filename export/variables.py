"""The FMU's variables: names, value references, causality, units and start values.

One layout serves the generated data header (:mod:`export.datagen`, which the C reads) and
the model description (:mod:`export.model_description`), so the two cannot disagree.

Names follow the boom file (docs/boom-file.md), 1-based like the CLI, structured naming convention:

=========================  ===========  =========  ======================================
name                       causality    unit       meaning
=========================  ===========  =========  ======================================
``time``                   independent  s          FMI 3.0 only
``force[i]``               input        N          external force on node i
``force[0]``               input        N          external force on the free base (node 0,
                                                   e.g. a spacecraft's actuator), free base
                                                   only
``x[i]``, ``v[i]``         output       m, m/s     node i (continuous states; the start
                                                   value is the initial state)
``x[0]``, ``v[0]``         output       m, m/s     the free base (node 0), free base only
``link_force[j]``          output       N          force carried by link j (joint law
                                                   restoring force, acts -f on node j)
``der(x[i])``, ...         local        m/s, m/s2  Model Exchange only
``mass[i]``                parameter    kg         tunable, > 0
``base_mass``              parameter    kg         tunable, free base only
``gravity.g``              parameter    m/s2       tunable, along the boom axis
``gravity.offload``        parameter    1          tunable, 0..1
``link[j].<type>.<p>``     parameter    per term   tunable, e.g. ``link[2].linear.k``;
                                                   ``link[j].<type>[n].<p>`` when link j has
                                                   several terms of one type
``coulomb_v_reg``          parameter    m/s        Model Exchange only, fixed: the ramp
                                                   width that replaces an ideal Coulomb
                                                   step (v_slip = 0)
``event_indicator[k]``     local                   FMI 3.0 Model Exchange only
=========================  ===========  =========  ======================================

Value references are blocks in that order (the ``FS_VR_*`` macros of the data header):
0 time, then ``force`` (n_dof = N + 1 for a free base, N for a fixed one, in the core's order
of ``f_ext``: ``force[0]`` first, so ``force[i]`` is ``FS_VR_FORCE + i`` with a free base and
``FS_VR_FORCE + i - 1`` with a fixed one), the state (2 n_dof, in the core's order), its
derivatives,
``link_force`` (N), ``mass`` (N), base mass, g, offload, v_reg, the term parameters
(3 per term, ``FS_VR_PARAM + 3 t + p``), the event indicators.  Numbers that a variable of
this FMU does not use stay unused (there are no aliases).

Examples
--------
>>> from joints.laws.surface import Surface
>>> from joints.laws.terms import Linear
>>> from structure.boom import Boom, Link
>>> boom = Boom((1.0,), (Link(Surface((Linear(k=100.0, c=0.5),))),))
>>> lay = layout(boom, fmi=2, kind="cs")
>>> [v.name for v in lay.variables][:4]
['force[1]', 'x[1]', 'v[1]', 'link_force[1]']
>>> lay.by_name["link[1].linear.k"].start
100.0
>>> free = Boom((1.0,), (Link(Surface((Linear(k=100.0, c=0.5),))),), base="free", base_mass=5.0)
>>> [(v.name, v.vr) for v in layout(free, fmi=2, kind="cs").inputs]
[('force[0]', 1), ('force[1]', 2)]
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from functools import cached_property

import numpy as np

from joints.errors import InputError
from joints.laws.terms import TERM_TYPES
from structure.boom import Boom
from structure.simulate.pack import NPARAM, TERM_CODES, TERM_PARAMS, PackedBoom, pack

_BASE = {"N": {"kg": 1, "m": 1, "s": -2}, "kg": {"kg": 1}, "m": {"m": 1}, "s": {"s": 1}}


def fmi_unit(unit: str) -> tuple[str, dict[str, int]]:
    """FMI unit name and SI base exponents of a joint-file unit string.

    >>> fmi_unit("N s^2/m^2")
    ('N.s2/m2', {'kg': 1, 'm': -1})
    """
    if unit == "1":
        return "1", {}
    num, _, den = unit.partition("/")
    parts: list[list[str]] = [[], []]
    exps = {"kg": 0, "m": 0, "s": 0}
    for side, text in enumerate((num, den)):
        for tok in text.split():
            sym, _, power = tok.partition("^")
            if sym not in _BASE or (power and not power.isdigit()):
                raise InputError(f"export: cannot declare the unit {unit!r} (symbol {tok!r})")
            n = int(power or 1)
            parts[side].append(sym + (power if n != 1 else ""))
            for base, e in _BASE[sym].items():
                exps[base] += e * n * (1 if side == 0 else -1)
    name = ".".join(parts[0]) + ("/" + ".".join(parts[1]) if parts[1] else "")
    return name, {k: e for k, e in exps.items() if e}


#: the FMU's own units (the term parameters' come from joints.laws.terms through fmi_unit, see
#: Layout.units)
UNITS: dict[str, dict[str, int]] = {
    name: fmi_unit(text)[1] for name, text in
    (("s", "s"), ("m", "m"), ("m/s", "m/s"), ("m/s2", "m/s^2"), ("N", "N"), ("kg", "kg"), ("N/s", "N/s"))}
UNITS["1"] = {}


def _term_unit(kind: str, param: str) -> str:
    return fmi_unit(TERM_TYPES[kind].UNITS[param])[0]


_TYPE_BY_CODE = {code: kind for kind, code in TERM_CODES.items()}
#: term codes of the laws that switch pieces: each gets two Model Exchange event indicators
NONSMOOTH = tuple(TERM_CODES[t] for t in TERM_CODES if TERM_TYPES[t].SWITCH is not None)


@dataclass(frozen=True)
class Variable:
    """One scalar float64 variable of the FMU.

    Parameters
    ----------
    name : str   structured name, e.g. ``"x[2]"``
    vr : int   value reference
    causality : str   "independent", "input", "output", "parameter" or "local"
    variability : str   "continuous", "tunable" or "fixed"
    initial : str or None   "exact", "calculated" or None (inputs, time)
    start : float or None   start value [unit]
    unit : str or None   a key of :data:`UNITS`
    description : str
    derivative_of : int or None   value reference of the state this is the derivative of
    nominal : float or None   scale of a continuous state [unit]
    min, max : float or None   declared bounds [unit]
    """

    name: str
    vr: int
    causality: str
    variability: str
    initial: str | None
    start: float | None
    unit: str | None
    description: str
    derivative_of: int | None = None
    nominal: float | None = None
    min: float | None = None
    max: float | None = None


@dataclass(frozen=True)
class Layout:
    """All variables of one FMU and the value-reference blocks the C reads.

    Parameters
    ----------
    variables : tuple of Variable   in model-description order
    blocks : dict   first value reference of each block (``FS_VR_*`` without the prefix)
    packed : PackedBoom   the arrays of the C core
    fmi : int   2 or 3
    kind : str   "cs" or "me"
    n_event : int   number of event indicators (Model Exchange)
    """

    variables: tuple[Variable, ...]
    blocks: dict[str, int]
    packed: PackedBoom
    fmi: int
    kind: str
    n_event: int
    state_names: tuple[str, ...] = field(default=())

    @cached_property
    def by_name(self) -> dict[str, Variable]:
        """Variables by name."""
        return {v.name: v for v in self.variables}

    @cached_property
    def by_vr(self) -> dict[int, Variable]:
        """Variables by value reference."""
        return {v.vr: v for v in self.variables}

    @property
    def inputs(self) -> list[Variable]:
        """The inputs ``force[i]`` (``force[0]`` first for a free base)."""
        return [v for v in self.variables if v.causality == "input"]

    @property
    def outputs(self) -> list[Variable]:
        """The outputs (states and link forces)."""
        return [v for v in self.variables if v.causality == "output"]

    @property
    def parameters(self) -> list[Variable]:
        """The parameters."""
        return [v for v in self.variables if v.causality == "parameter"]

    @property
    def derivatives(self) -> list[Variable]:
        """Model Exchange: the state derivatives, in state order."""
        return [v for v in self.variables if v.derivative_of is not None]

    @property
    def units(self) -> dict[str, dict[str, int]]:
        """SI base exponents of every unit a variable uses, by FMI unit name."""
        out: dict[str, dict[str, int]] = {}
        for v in self.variables:
            if v.unit and v.unit not in out:
                out[v.unit] = UNITS[v.unit] if v.unit in UNITS else fmi_unit(_joint_unit(v))[1]
        return out

    @property
    def vr_end(self) -> int:
        """One past the last value reference."""
        return self.blocks["END"]


def _joint_unit(v: Variable) -> str:
    """The joint-file unit string of a term-parameter variable ``link[j].<type>.<p>``."""
    _, kind, param = v.name.split(".")
    return TERM_TYPES[kind.split("[")[0]].UNITS[param]


def term_names(packed: PackedBoom) -> list[tuple[int, str, str]]:
    """FMU names of the term parameters, as ``(slot, name, unit)``.

    ``slot`` indexes ``packed.term_param``; the name is ``link[j].<type>.<param>`` (j 1-based),
    or ``link[j].<type>[n].<param>`` when link j has more than one term of that type.
    """
    links = packed.term_link.tolist()
    kinds = [_TYPE_BY_CODE[c] for c in packed.term_type.tolist()]
    total: dict[tuple[int, str], int] = {}
    for j, kind in zip(links, kinds, strict=True):
        total[(j, kind)] = total.get((j, kind), 0) + 1
    seen: dict[tuple[int, str], int] = {}
    out = []
    for t, (j, kind) in enumerate(zip(links, kinds, strict=True)):
        seen[(j, kind)] = seen.get((j, kind), 0) + 1
        label = kind if total[(j, kind)] == 1 else f"{kind}[{seen[(j, kind)]}]"
        for p, pname in enumerate(TERM_PARAMS[kind]):
            out.append((t * NPARAM + p, f"link[{j + 1}].{label}.{pname}", _term_unit(kind, pname)))
    return out


def state_names(packed: PackedBoom) -> list[str]:
    """Names of the state components in the core's order (``boom_core.h``)."""
    first = 0 if packed.base_free else 1
    pos = [f"x[{i}]" for i in range(first, packed.n_nodes + 1)]
    vel = [f"v[{i}]" for i in range(first, packed.n_nodes + 1)]
    return pos + vel + packed.internal_names()


def n_event_indicators(packed: PackedBoom) -> int:
    """Two indicators per Coulomb or deadband term (both edges of the ramp / clearance)."""
    return 2 * int(np.isin(packed.term_type, NONSMOOTH).sum())


def _check_start(start: Sequence[float] | None, n_state: int) -> list[float]:
    if start is None:
        return [0.0] * n_state
    vals = [float(s) for s in start]
    if len(vals) != n_state:
        raise InputError(f"export: start state must have {n_state} values (positions then "
                         f"velocities), got {len(vals)}")
    for i, s in enumerate(vals):
        if not math.isfinite(s):
            raise InputError(f"export: start state [{i}] must be finite, got {s!r}")
    return vals


def layout(boom: Boom, fmi: int, kind: str, start: Sequence[float] | None = None,
           v_reg: float = 0.0, nominal: Sequence[float] | None = None) -> Layout:
    """The variables of the FMU of a boom.

    Parameters
    ----------
    boom : Boom
    fmi : int   2 or 3
    kind : str   "cs" (Co-Simulation) or "me" (Model Exchange)
    start : sequence of float, optional  [m, m/s]   initial state in the core's order
        (positions, then velocities; free base first); default at rest at 0
    v_reg : float  [m/s]   Model Exchange: ramp width replacing ideal Coulomb steps
    nominal : sequence of float, optional   state scales [m, m/s] (default 1)

    Returns
    -------
    Layout
    """
    if fmi not in (2, 3):
        raise InputError(f"export: fmi must be 2 or 3, got {fmi!r}")
    if kind not in ("cs", "me"):
        raise InputError(f"export: kind must be 'cs' or 'me', got {kind!r}")
    packed = pack(boom)
    n, nt = packed.n_nodes, packed.n_terms
    ns = packed.n_state
    ne = n_event_indicators(packed)
    me = kind == "me"
    b: dict[str, int] = {"TIME": 0, "FORCE": 1}
    nd = packed.n_dof  # degrees of freedom: N nodes and a free base
    b["STATE"] = b["FORCE"] + nd  # one input force[i] per degree of freedom
    b["DER"] = b["STATE"] + ns
    b["LINK_FORCE"] = b["DER"] + ns
    b["MASS"] = b["LINK_FORCE"] + n
    b["BASE_MASS"] = b["MASS"] + n
    b["G"] = b["BASE_MASS"] + 1
    b["OFFLOAD"] = b["G"] + 1
    b["V_REG"] = b["OFFLOAD"] + 1
    b["PARAM"] = b["V_REG"] + 1
    b["EVENT"] = b["PARAM"] + NPARAM * nt
    b["END"] = b["EVENT"] + ne
    x0 = _check_start(start, ns)
    nom = [1.0] * ns if nominal is None else [float(a) for a in nominal]
    if len(nom) != ns or not all(math.isfinite(a) and a > 0 for a in nom):
        raise InputError(f"export: nominal must be {ns} positive finite values, got {nominal!r}")
    snames = state_names(packed)

    out: list[Variable] = []
    if fmi == 3:
        out.append(Variable("time", 0, "independent", "continuous", None, None, "s",
                            "simulation time"))
    if packed.base_free:
        out.append(Variable("force[0]", b["FORCE"], "input", "continuous", None, 0.0, "N",
                            "external force on the free base (node 0) along the boom axis"))
    for i in range(n):
        out.append(Variable(f"force[{i + 1}]", b["FORCE"] + packed.base_free + i, "input",
                            "continuous", None, 0.0, "N",
                            f"external force on node {i + 1} along the boom axis"))
    for k, name in enumerate(snames):
        if k >= 2 * nd:
            # an internal state of a memory law: its force [N] (every law here holds forces)
            out.append(Variable(
                name, b["STATE"] + k, "output", "continuous", "exact", x0[k], "N",
                f"internal state of {name.rsplit('.', 1)[0]} (spring / hysteretic force; "
                "start: initial state)", nominal=nom[k] if me else None))
            continue
        pos = k < nd
        node = "the free base" if name[2:-1] == "0" else f"node {name[2:-1]}"
        out.append(Variable(
            name, b["STATE"] + k, "output", "continuous", "exact", x0[k], "m" if pos else "m/s",
            f"{'displacement' if pos else 'velocity'} of {node} (start: initial state)",
            nominal=nom[k] if me else None))
    if me:
        for k, name in enumerate(snames):
            unit = "m/s" if k < nd else ("m/s2" if k < 2 * nd else "N/s")
            out.append(Variable(
                f"der({name})", b["DER"] + k, "local", "continuous", "calculated", None,
                unit, f"time derivative of {name}", derivative_of=b["STATE"] + k))
    for j in range(n):
        out.append(Variable(f"link_force[{j + 1}]", b["LINK_FORCE"] + j, "output", "continuous",
                            "calculated", None, "N",
                            f"force carried by link {j + 1} (acts -f on node {j + 1}, +f on "
                            f"node {j})"))
    for i in range(n):
        out.append(Variable(f"mass[{i + 1}]", b["MASS"] + i, "parameter", "tunable", "exact",
                            float(packed.mass[i]), "kg", f"mass of node {i + 1} (> 0)"))
    if packed.base_free:
        out.append(Variable("base_mass", b["BASE_MASS"], "parameter", "tunable", "exact",
                            float(packed.base_mass), "kg", "mass of the free base (> 0)"))
    out.append(Variable("gravity.g", b["G"], "parameter", "tunable", "exact", float(boom.g),
                        "m/s2", "gravity along the boom axis (+x outward), 0 in orbit"))
    out.append(Variable("gravity.offload", b["OFFLOAD"], "parameter", "tunable", "exact",
                        float(boom.offload), "1",
                        "fraction of the weight carried by an off-loading suspension (0..1)",
                        min=0.0, max=1.0))
    if me:
        out.append(Variable("coulomb_v_reg", b["V_REG"], "parameter", "fixed", "exact",
                            float(v_reg), "m/s",
                            "Model Exchange: ramp width that replaces an ideal Coulomb step "
                            "(v_slip = 0)", min=0.0))
    params = packed.term_param
    for slot, name, unit in term_names(packed):
        t = slot // NPARAM
        kind_t = _TYPE_BY_CODE[int(packed.term_type[t])]
        pname = TERM_PARAMS[kind_t][slot % NPARAM]
        lo = 0.0 if pname in TERM_TYPES[kind_t].NONNEGATIVE else None
        out.append(Variable(name, b["PARAM"] + slot, "parameter", "tunable", "exact",
                            float(params[slot]), unit,
                            f"{kind_t} term of link {int(packed.term_link[t]) + 1}: {pname}",
                            min=lo))
    if me and fmi == 3:
        for k in range(ne):
            out.append(Variable(f"event_indicator[{k + 1}]", b["EVENT"] + k, "local",
                                "continuous", "calculated", None, None,
                                "Model Exchange event indicator (an edge of a switching "
                                "law's band: friction or contact)"))
    return Layout(tuple(out), b, packed, fmi, kind, ne, tuple(snames))
