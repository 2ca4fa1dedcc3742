"""Pack a :class:`~structure.boom.Boom` into the plain arrays the C core reads (``boom_core.h``).

The packed form is the boom as data: node masses, the terms of every link as codes and
parameter triples, and the lookup tables as flat row-major grids.  ``structure``'s compiled
path hands these arrays to ``fs_model`` through ctypes, and ``export`` writes the same arrays
into an FMU's data header, so both run exactly one description of the boom.

The link force is, as in ``boom_core.h``,

    f_j(d, w) = sum over terms t of link j: term_t(d, w; term_param[t])  +  table_j(d, w)

with ``d = x_j - x_{j-1}`` [m], ``w = v_j - v_{j-1}`` [m/s].  Codes, parameter order and the
number of slots per term come from the law registry (``joints.laws``), like the C of every
law (``structure.native.lawgen``).  :func:`link_forces` evaluates the packed arrays by
rebuilding each term from its code and parameters through the registry (used to test the
packing and the C).

Examples
--------
>>> from joints.laws.surface import Surface
>>> from joints.laws.terms import Linear, Cubic
>>> from structure.boom import Boom, Link
>>> boom = Boom((2.0, 1.0), (Link(Surface((Linear(k=1e4, c=2.0), Cubic(k3=1e9)))),
...                          Link(Surface((Linear(k=5e3),)), kind="linear")))
>>> p = pack(boom)
>>> p.n_terms, p.term_link.tolist(), p.term_type.tolist()
(3, [0, 0, 1], [1, 2, 1])
>>> float(link_forces(p, [0.01, 0.0], [0.0, 0.0])[0])
1100.0
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from joints.errors import InputError
from joints.laws.base import TERM_TYPES, by_code
from joints.laws.surface import Surface
from joints.laws.table import Table, bilinear
from structure.boom import Boom
from structure.native.lawgen import nparam

Array = NDArray[np.float64]
IntArray = NDArray[np.int32]

#: parameters per term in ``term_param`` (``FS_NPARAM``): the most any registered law has
NPARAM = nparam()
#: ``enum fs_term_type`` by the term's ``type`` in the joint file
TERM_CODES: dict[str, int] = {cls.type: cls.C_CODE for cls in TERM_TYPES.values() if cls.C_CODE}
#: the joint-file parameter names in the order of ``term_param`` (unused slots omitted)
TERM_PARAMS: dict[str, tuple[str, ...]] = {t: TERM_TYPES[t].PARAMS for t in TERM_CODES}
#: ``enum fs_extrap`` by the table's extrapolation policy
EXTRAP_CODES: dict[str, int] = {"clamp": 0, "linear": 1, "error": 2}

_TYPE_BY_CODE = {v: k for k, v in TERM_CODES.items()}


def _frozen(a: ArrayLike, dtype: Any) -> NDArray[Any]:
    out = np.ascontiguousarray(np.array(a, dtype=dtype))
    out.setflags(write=False)
    return out


@dataclass(frozen=True, eq=False)
class PackedTable:
    """One lookup table as ``fs_table`` reads it.

    Parameters
    ----------
    xc : ndarray (nx,)  [m]     cell centres in displacement
    vc : ndarray (nv,)  [m/s]   cell centres in velocity
    f : ndarray (nx * nv,)  [N]  forces, row-major: ``f[i * nv + j]`` at ``(xc[i], vc[j])``
    x_lo, x_hi : float  [m]     measured range in displacement
    v_lo, v_hi : float  [m/s]   measured range in velocity
    extrap : int   ``EXTRAP_CODES``: 0 clamp, 1 linear, 2 error
    """

    xc: Array
    vc: Array
    f: Array
    x_lo: float
    x_hi: float
    v_lo: float
    v_hi: float
    extrap: int

    def __post_init__(self) -> None:
        xc, vc, f = _frozen(self.xc, np.float64), _frozen(self.vc, np.float64), _frozen(self.f, np.float64)
        if xc.ndim != 1 or vc.ndim != 1 or xc.size < 2 or vc.size < 2:
            raise InputError("packed table: xc and vc must hold >= 2 centres each")
        if f.shape != (xc.size * vc.size,):
            raise InputError(f"packed table: f must have {xc.size * vc.size} values, got {f.shape}")
        if int(self.extrap) not in EXTRAP_CODES.values():
            raise InputError(f"packed table: extrap must be 0, 1 or 2, got {self.extrap!r}")
        for name, val in (("xc", xc), ("vc", vc), ("f", f)):
            object.__setattr__(self, name, val)
        for name in ("x_lo", "x_hi", "v_lo", "v_hi"):
            object.__setattr__(self, name, float(getattr(self, name)))
        object.__setattr__(self, "extrap", int(self.extrap))

    @property
    def nx(self) -> int:
        """Number of centres in x."""
        return int(self.xc.size)

    @property
    def nv(self) -> int:
        """Number of centres in v."""
        return int(self.vc.size)

    @classmethod
    def from_table(cls, table: Table) -> PackedTable:
        """Pack a :class:`~joints.laws.table.Table` (its filled force grid and measured range)."""
        return cls(table.x, table.v, table.force_grid.ravel(order="C"), table.x_range[0],
                   table.x_range[1], table.v_range[0], table.v_range[1],
                   EXTRAP_CODES[table.extrapolation])

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready form (lists and numbers)."""
        return {"nx": self.nx, "nv": self.nv, "xc": self.xc.tolist(), "vc": self.vc.tolist(),
                "f": self.f.tolist(), "x_lo": self.x_lo, "x_hi": self.x_hi,
                "v_lo": self.v_lo, "v_hi": self.v_hi, "extrap": self.extrap}

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> PackedTable:
        """Inverse of :meth:`to_dict`."""
        return cls(d["xc"], d["vc"], d["f"], d["x_lo"], d["x_hi"], d["v_lo"], d["v_hi"],
                   d["extrap"])


@dataclass(frozen=True, eq=False)
class PackedBoom:
    """A boom as the arrays of ``fs_model`` (``structure/native/boom_core.h``).

    Parameters
    ----------
    n_nodes : int   N >= 1
    base_free : int   0 fixed base, 1 free base
    base_mass : float  [kg]   mass of a free base (0.0 for a fixed base)
    g_eff : float  [m/s^2]   ``g (1 - offload)`` along the boom axis
    mass : ndarray (N,) float64  [kg]   node masses
    term_link : ndarray (n_terms,) int32   link index 0..N-1 of each term
    term_type : ndarray (n_terms,) int32   ``TERM_CODES``
    term_param : ndarray (n_terms * NPARAM,) float64   parameters in ``TERM_PARAMS`` order,
        unused slots 0
    tables : tuple of PackedTable
    link_table : ndarray (N,) int32   table index of each link, or -1
    """

    n_nodes: int
    base_free: int
    base_mass: float
    g_eff: float
    mass: Array
    term_link: IntArray
    term_type: IntArray
    term_param: Array
    tables: tuple[PackedTable, ...]
    link_table: IntArray

    def __post_init__(self) -> None:
        mass = _frozen(self.mass, np.float64)
        tl, tt = _frozen(self.term_link, np.int32), _frozen(self.term_type, np.int32)
        tp = _frozen(self.term_param, np.float64)
        lt = _frozen(self.link_table, np.int32)
        n = int(self.n_nodes)
        if n < 1 or mass.shape != (n,) or lt.shape != (n,):
            raise InputError(f"packed boom: mass and link_table must have n_nodes={n} entries")
        if tl.shape != tt.shape or tp.shape != (tl.size * NPARAM,):
            raise InputError("packed boom: term_link, term_type and term_param sizes disagree")
        if tl.size and (tl.min() < 0 or tl.max() >= n):
            raise InputError(f"packed boom: term_link must be within 0..{n - 1}")
        bad = set(tt.tolist()) - set(TERM_CODES.values())
        if bad:
            raise InputError(f"packed boom: unknown term type code(s) {sorted(bad)}")
        tables = tuple(self.tables)
        if lt.size and (lt.min() < -1 or lt.max() >= len(tables)):
            raise InputError(f"packed boom: link_table must be -1 or within 0..{len(tables) - 1}")
        for name, val in (("mass", mass), ("term_link", tl), ("term_type", tt),
                          ("term_param", tp), ("link_table", lt), ("tables", tables)):
            object.__setattr__(self, name, val)
        object.__setattr__(self, "n_nodes", n)
        object.__setattr__(self, "base_free", int(self.base_free))
        object.__setattr__(self, "base_mass", float(self.base_mass))
        object.__setattr__(self, "g_eff", float(self.g_eff))

    @property
    def n_terms(self) -> int:
        """Number of surface terms over all links."""
        return int(self.term_type.size)

    @property
    def n_tables(self) -> int:
        """Number of lookup tables."""
        return len(self.tables)

    @property
    def n_dof(self) -> int:
        """Degrees of freedom, ``N + base_free``."""
        return self.n_nodes + self.base_free

    @property
    def term_nstate(self) -> list[int]:
        """Internal states of each term (``N_STATES`` of its law; 0 for memoryless laws)."""
        codes = by_code()      # once: it rebuilds its dict on every call
        return [codes[c].N_STATES for c in self.term_type.tolist()]

    @property
    def n_internal(self) -> int:
        """Internal states of the memory laws, appended after x and v (``boom_core.h``)."""
        return int(sum(self.term_nstate))

    @property
    def n_state(self) -> int:
        """State size ``2 n_dof + n_internal`` (``fs_n_state``)."""
        return 2 * self.n_dof + self.n_internal

    def internal_names(self) -> list[str]:
        """Names of the internal states, ``"link{j}.{type}{t}.z[{i}]"`` (j, t, i 1-based)."""
        names: list[str] = []
        seen: dict[tuple[int, str], int] = {}
        for link, code, nz in zip(self.term_link.tolist(), self.term_type.tolist(),
                                  self.term_nstate, strict=True):
            kind = _TYPE_BY_CODE[code]
            seen[(link, kind)] = seen.get((link, kind), 0) + 1
            names += [f"link{link + 1}.{kind}{seen[(link, kind)]}.z[{i + 1}]" for i in range(nz)]
        return names

    def initial_internal(self) -> Array:
        """Internal states at rest (each law's ``initial_state``), in the core's order."""
        parts = [self.term(k).initial_state() for k, nz in enumerate(self.term_nstate) if nz]
        return np.concatenate([np.zeros(0), *parts])

    def term(self, k: int) -> Any:
        """Term ``k`` rebuilt from its code and parameters through the registry."""
        cls = by_code()[int(self.term_type[k])]
        p = self.term_param.reshape(-1, NPARAM)[k]
        return cls(**dict(zip(cls.PARAMS, p.tolist(), strict=False)))

    def param_names(self) -> list[str]:
        """Names of the used ``term_param`` slots, ``"link{j}.{type}{t}.{param}"`` (j 1-based).

        ``t`` counts the terms of that type on the link from 1, so names are unique; the
        order is that of the used slots in ``term_param``.  Export names FMU parameters so.
        """
        names: list[str] = []
        seen: dict[tuple[int, str], int] = {}
        for link, code in zip(self.term_link.tolist(), self.term_type.tolist(), strict=True):
            kind = _TYPE_BY_CODE[code]
            seen[(link, kind)] = seen.get((link, kind), 0) + 1
            names += [f"link{link + 1}.{kind}{seen[(link, kind)]}.{p}" for p in TERM_PARAMS[kind]]
        return names

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready form: the arrays as lists, the tables as objects."""
        return {
            "n_nodes": self.n_nodes, "base_free": self.base_free, "base_mass": self.base_mass,
            "g_eff": self.g_eff, "mass": self.mass.tolist(), "n_terms": self.n_terms,
            "term_link": self.term_link.tolist(), "term_type": self.term_type.tolist(),
            "term_param": self.term_param.tolist(), "n_tables": self.n_tables,
            "tables": [t.to_dict() for t in self.tables], "link_table": self.link_table.tolist(),
        }

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> PackedBoom:
        """Inverse of :meth:`to_dict`."""
        return cls(d["n_nodes"], d["base_free"], d["base_mass"], d["g_eff"], d["mass"],
                   d["term_link"], d["term_type"], d["term_param"],
                   tuple(PackedTable.from_dict(t) for t in d["tables"]), d["link_table"])


def pack(boom: Boom) -> PackedBoom:
    """The arrays of ``fs_model`` for a boom.

    A link whose law is a :class:`~joints.laws.surface.Surface` contributes its terms (in order);
    a link whose law is a :class:`~joints.laws.table.Table` contributes one table.

    Parameters
    ----------
    boom : Boom

    Returns
    -------
    PackedBoom
    """
    term_link: list[int] = []
    term_type: list[int] = []
    term_param: list[float] = []
    tables: list[PackedTable] = []
    link_table = np.full(boom.n_nodes, -1, dtype=np.int32)
    for j, link in enumerate(boom.links):
        law = link.law
        if isinstance(law, Table):
            link_table[j] = len(tables)
            tables.append(PackedTable.from_table(law))
            continue
        if not isinstance(law, Surface):
            raise InputError(f"{boom.source}: link {j + 1}: cannot pack a {type(law).__name__}")
        for t in law.terms:
            if t.type not in TERM_CODES:
                raise InputError(f"{boom.source}: link {j + 1}: term type {t.type!r} has no C code")
            vals = [float(getattr(t, p)) for p in TERM_PARAMS[t.type]]
            term_link.append(j)
            term_type.append(TERM_CODES[t.type])
            term_param += vals + [0.0] * (NPARAM - len(vals))
    free = boom.base == "free"
    return PackedBoom(
        n_nodes=boom.n_nodes, base_free=int(free),
        base_mass=float(boom.base_mass) if free and boom.base_mass is not None else 0.0,
        g_eff=boom.g_eff, mass=np.array(boom.masses), term_link=np.array(term_link, np.int32),
        term_type=np.array(term_type, np.int32), term_param=np.array(term_param, float),
        tables=tuple(tables), link_table=link_table)


# -- the packed arrays evaluated through the registry ------------------------------------------
def _term_force(code: int, p: Array, d: Array, w: Array) -> Array:
    cls = by_code()[code]
    term = cls(**dict(zip(cls.PARAMS, p.tolist(), strict=False)))
    return np.broadcast_to(term.force(d, w), d.shape)


def _table_force(t: PackedTable, d: Array, w: Array) -> Array:
    if t.extrap == EXTRAP_CODES["clamp"]:
        d, w = np.clip(d, t.x_lo, t.x_hi), np.clip(w, t.v_lo, t.v_hi)
    elif t.extrap == EXTRAP_CODES["error"]:
        out = (d < t.x_lo) | (d > t.x_hi) | (w < t.v_lo) | (w > t.v_hi)
        if np.any(out):
            raise InputError("packed table: a link state is outside the table's measured range")
    return bilinear(t.xc, t.vc, t.f.reshape(t.nx, t.nv), d, w)


def link_forces(packed: PackedBoom, d: ArrayLike, w: ArrayLike, z: ArrayLike | None = None
                ) -> Array:
    """Link forces [N] from the packed arrays alone (what ``fs_link_forces`` computes).

    Parameters
    ----------
    packed : PackedBoom
    d : array (..., N)  [m]     link relative displacements ``x_j - x_{j-1}``
    w : array (..., N)  [m/s]   link relative velocities ``v_j - v_{j-1}``
    z : array (..., n_internal), optional   internal states of the memory laws (default
        each law's ``initial_state``)

    Returns
    -------
    ndarray (..., N)  [N]
        ``f_j = sum of link j's terms (d_j, w_j) + table_j(d_j, w_j)``.
    """
    d, w = np.broadcast_arrays(np.asarray(d, float), np.asarray(w, float))
    if d.shape[-1:] != (packed.n_nodes,):
        raise InputError(f"link_forces: last axis of d, w must have N={packed.n_nodes} links, "
                         f"got shape {d.shape}")
    out = np.zeros(d.shape)
    params = packed.term_param.reshape(-1, NPARAM)
    zall = (np.broadcast_to(packed.initial_internal(), (*d.shape[:-1], packed.n_internal))
            if z is None else np.asarray(z, float))
    off = 0
    nstate = packed.term_nstate   # once: the list is rebuilt on every access
    for k, (link, code, p) in enumerate(zip(packed.term_link.tolist(), packed.term_type.tolist(),
                                            params, strict=True)):
        nz = nstate[k]
        if nz:
            term = packed.term(k)
            out[..., link] += term.force_state(d[..., link], w[..., link],
                                               zall[..., off:off + nz])
            off += nz
            continue
        out[..., link] += _term_force(code, p, d[..., link], w[..., link])
    for link, ti in enumerate(packed.link_table.tolist()):
        if ti >= 0:
            out[..., link] += _table_force(packed.tables[ti], d[..., link], w[..., link])
    return out
