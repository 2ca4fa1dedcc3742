"""Boom-file fields by name, read and set on a :class:`~structure.boom.Boom`: what a sweep varies.

Names follow the boom file: ``gravity.g`` [m/s^2], ``gravity.offload`` (0..1),
``boom.base_mass`` [kg], ``node[i].mass`` [kg] (``i`` from 1, base outward), and for link
``j`` (1-based, joining node ``j-1`` to ``j``) its surface terms' parameters
``link[j].<type>.<param>`` (``link[2].linear.k`` [N/m] of a linear element or a joint,
``link[5].deadband.gap`` [m]; a second term of one type is ``<type>#2``).

Examples
--------
>>> from joints.laws.surface import Surface
>>> from joints.laws.terms import Linear
>>> from structure.boom import Boom, Link
>>> b = Boom((1.0, 2.0), (Link(Surface((Linear(k=3.0),))), Link(Surface((Linear(k=5.0),)))), g=9.81)
>>> b2 = set_field(b, "link[2].linear.k", 7.0)
>>> get_field(b2, "link[2].linear.k"), get_field(set_field(b, "node[1].mass", 1.5), "node[1].mass")
(7.0, 1.5)
"""

from __future__ import annotations

import dataclasses
import math
import re
from typing import Any

from joints.errors import InputError
from joints.laws.base import term_labels
from joints.laws.surface import Surface
from structure.boom import Boom

_NODE = re.compile(r"^node\[(\d+)\]\.mass$")
_LINK = re.compile(r"^link\[(\d+)\]\.([a-z_]+(?:#\d+)?)\.([a-z0-9_]+)$")
SCALARS = ("gravity.g", "gravity.offload", "boom.base_mass")


def _locate(boom: Boom, name: str, where: str) -> tuple[str, Any]:
    """What the name points at: ("scalar", field), ("node", i), ("link", (j, term, param))."""
    if name in SCALARS:
        if name == "boom.base_mass" and boom.base != "free":
            raise InputError(f"{where}: {name!r}: the boom's base is fixed (no base_mass)")
        return "scalar", {"gravity.g": "g", "gravity.offload": "offload",
                          "boom.base_mass": "base_mass"}[name]
    m = _NODE.match(name)
    if m:
        i = int(m.group(1))
        if not 1 <= i <= boom.n_nodes:
            raise InputError(f"{where}: {name!r}: node {i} is not within 1..{boom.n_nodes}")
        return "node", i - 1
    m = _LINK.match(name)
    if m:
        j, label, par = int(m.group(1)), m.group(2), m.group(3)
        if not 1 <= j <= boom.n_nodes:
            raise InputError(f"{where}: {name!r}: link {j} is not within 1..{boom.n_nodes}")
        law = boom.links[j - 1].law
        if not isinstance(law, Surface):
            raise InputError(f"{where}: {name!r}: link {j} is a lookup table, it has no terms")
        labels = term_labels(law.terms)
        if label not in labels:
            raise InputError(f"{where}: {name!r}: link {j} has no {label!r} term "
                             f"(it has: {', '.join(labels)})")
        term = law.terms[labels.index(label)]
        if par not in term.PARAMS:
            raise InputError(f"{where}: {name!r}: a {term.type} term has no parameter {par!r} "
                             f"(it has: {', '.join(term.PARAMS)})")
        return "link", (j - 1, labels.index(label), par)
    raise InputError(f"{where}: unknown parameter {name!r} (boom fields: gravity.g, "
                     "gravity.offload, boom.base_mass, node[i].mass, link[j].<type>.<param>; "
                     "analysis options: analysis.<name>)")


def check_field(boom: Boom, name: str, where: str = "sweep") -> None:
    """Raise :class:`InputError` naming ``where`` unless ``name`` is a field of ``boom``."""
    _locate(boom, name, where)


def get_field(boom: Boom, name: str) -> float:
    """The value of a boom field [SI units]."""
    kind, at = _locate(boom, name, "field")
    if kind == "scalar":
        return float(getattr(boom, at))
    if kind == "node":
        return float(boom.masses[at])
    j, ti, par = at
    return float(getattr(boom.links[j].law.terms[ti], par))


def set_field(boom: Boom, name: str, value: float) -> Boom:
    """The boom with one field set (a new Boom; the boom's own checks apply).

    Raises
    ------
    InputError
        An unknown field, a value that is not a finite number, or one the boom or the
        term refuses (a negative mass, an off-load fraction beyond 0..1, ...).
    """
    kind, at = _locate(boom, name, "field")
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise InputError(f"{name} must be a finite number, got {value!r}")
    v = float(value)
    if kind == "scalar":
        return boom.replace(**{at: v})
    if kind == "node":
        masses = list(boom.masses)
        masses[at] = v
        return boom.replace(masses=tuple(masses))
    j, ti, par = at
    link = boom.links[j]
    law = link.law
    assert isinstance(law, Surface)
    terms = list(law.terms)
    terms[ti] = dataclasses.replace(terms[ti], **{par: v})
    links = list(boom.links)
    links[j] = dataclasses.replace(link, law=dataclasses.replace(law, terms=tuple(terms)))
    return boom.replace(links=tuple(links))
