"""Read, validate and write the boom file (docs/boom-file.md): a TOML chain of masses and links.

::

    [boom]
    base = "free"              # "fixed" (a rigid spacecraft held still) or "free"
    base_mass = 120.0          # [kg], required for a free base

    [[boom.node]]              # node 1, next to the base; its link joins it to the base
    mass = 1.2                 # [kg]
    joint = "joints/cubic.json"   # relative to this file; optional law = "surface" | "table"

    [[boom.node]]
    mass = 0.8
    terms = [{type = "linear", k = 8000.0, c = 2.0}, {type = "coulomb", fc = 3.0}]

    [[boom.node]]
    mass = 0.5
    k = 2.0e4                  # a linear connecting element [N/m]
    c = 1.5                    # [N s/m], optional (0: undamped)

    [gravity]
    g = 9.81                   # [m/s^2] along the boom axis (+x outward); 0 for orbit only
    offload = 0.0              # fraction carried by an off-loading suspension, 0..1 (default 0)

Without a ``[gravity]`` table the boom has ``g = 0`` (a model that never sees gravity), and
:func:`gravity_note` gives the one line the commands print to say so; with the table, ``g``
is required in it.  Joint paths are read relative to the boom file's folder.
Every error names the file and the entry: ``boom.toml: node 3: missing 'mass'``.

Examples
--------
>>> text = '''
... [boom]
... base = "fixed"
... [[boom.node]]
... mass = 2.0
... k = 1.0e4
... [gravity]
... g = 9.81
... '''
>>> b = boom_from_dict(tomllib.loads(text))
>>> b.masses, b.links[0].kind, float(b.links[0].law.force(0.001, 0.0))
((2.0,), 'linear', 10.0)
"""

from __future__ import annotations

import math
import os
import tomllib
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from joints.errors import InputError
from joints.io.files import write_text
from joints.io.jointfile import load_joint
from joints.laws.surface import Surface
from joints.laws.table import Table
from joints.laws.terms import Linear, term_from_dict
from structure.boom import Boom, Link

TOP_KEYS = {"boom", "gravity"}
BOOM_KEYS = {"base", "base_mass", "node"}
NODE_KEYS = {"mass", "joint", "law", "terms", "k", "c"}
GRAVITY_KEYS = {"g", "offload"}
#: The largest boom file read [bytes]
BOOM_MAX_BYTES = 16 << 20


def _note(path: str | os.PathLike[str], has_gravity: bool) -> str:
    if has_gravity:
        return ""
    return (f"note: {path} has no [gravity]: g = 0 (orbit only); add [gravity] g = 9.81 "
            f"for the 1 g state")


def gravity_note(path: str | os.PathLike[str]) -> str:
    """The line to print when the boom file has no ``[gravity]`` (g = 0); ``""`` otherwise
    (and for a file that cannot be read: :func:`load_boom` says why).  A command that loads
    the boom too takes both from one parse with :func:`read_boom`."""
    from joints.io.files import read_text_file

    try:
        text = read_text_file(path, "boom file", max_bytes=BOOM_MAX_BYTES)
        return _note(path, "gravity" in tomllib.loads(text))
    except (InputError, tomllib.TOMLDecodeError, RecursionError):
        return ""


def _number(val: Any, where: str, name: str) -> float:
    if isinstance(val, bool) or not isinstance(val, (int, float)):
        raise InputError(f"{where}: {name} must be a number, got {val!r}")
    try:
        out = float(val)
    except OverflowError:
        raise InputError(f"{where}: {name} is an integer of {len(str(abs(val)))} digits, "
                         f"beyond float range") from None
    if not math.isfinite(out):
        raise InputError(f"{where}: {name} must be finite, got {val!r}")
    return out


def _unknown(d: Mapping[str, Any], allowed: set[str], where: str) -> None:
    extra = sorted(set(d) - allowed)
    if extra:
        raise InputError(f"{where}: unknown key(s) {extra} (allowed: {sorted(allowed)})")


def _link(node: Mapping[str, Any], where: str, base_dir: Path) -> Link:
    forms = [name for name in ("joint", "terms", "k") if name in node]
    if "c" in node and "k" not in node:
        raise InputError(f"{where}: 'c' given without 'k' (a linear element needs k [N/m])")
    if not forms:
        raise InputError(f"{where}: no link: give 'joint' (a joint file), 'terms', or 'k' (and 'c')")
    if len(forms) > 1:
        raise InputError(f"{where}: give only one of 'joint', 'terms', 'k'; got {' and '.join(forms)}")
    if "law" in node and "joint" not in node:
        raise InputError(f"{where}: 'law' chooses a part of a joint file; it needs 'joint'")
    if "c" in node and "terms" in node:
        raise InputError(f"{where}: 'c' belongs to a linear element (k, c), not to 'terms'")
    if "joint" in node:
        rel = node["joint"]
        if not isinstance(rel, str) or not rel:
            raise InputError(f"{where}: joint must be a file path, got {rel!r}")
        law_name = node.get("law")
        if law_name is not None and law_name not in ("surface", "table"):
            raise InputError(f"{where}: law must be 'surface' or 'table', got {law_name!r}")
        path = base_dir / rel
        try:
            joint = load_joint(path)
        except InputError as exc:
            raise InputError(f"{where}: joint file {rel!r} does not load: {exc}") from None
        if law_name == "surface" and joint.surface is None:
            raise InputError(f"{where}: joint file {rel!r} has no surface (law = 'surface')")
        if law_name == "table" and joint.table is None:
            raise InputError(f"{where}: joint file {rel!r} has no table (law = 'table')")
        return Link(joint.law(law_name or "surface"), kind="joint", source=str(path))
    if "terms" in node:
        terms = node["terms"]
        if not isinstance(terms, list) or not terms:
            raise InputError(f"{where}: terms must be a non-empty list of term tables, got {terms!r}")
        return Link(Surface(tuple(term_from_dict(t, f"{where}: terms[{i}]")
                                  for i, t in enumerate(terms))), kind="joint", source="inline")
    k = _number(node["k"], where, "k")
    c = _number(node.get("c", 0.0), where, "c")
    for name, val in (("k", k), ("c", c)):
        if val < 0:
            raise InputError(f"{where}: {name} must be >= 0, got {val:g}")
    return Link(Surface((Linear(k=k, c=c),)), kind="linear", source="inline")


def boom_from_dict(d: Mapping[str, Any], where: str = "boom.toml",
                   base_dir: str | os.PathLike[str] = ".") -> Boom:
    """Build and validate a :class:`~structure.boom.Boom` from the parsed TOML.

    Parameters
    ----------
    d : mapping   the parsed boom file (``tomllib.load``)
    where : str   the file name used in error messages
    base_dir : path   folder that joint-file paths are relative to

    Raises
    ------
    InputError
        Naming ``where`` and the entry (``node 3``, ``[gravity]``, ...) and the bad value.
    """
    base_dir = Path(base_dir)
    _unknown(d, TOP_KEYS, where)
    boom = d.get("boom")
    if not isinstance(boom, Mapping):
        raise InputError(f"{where}: missing table [boom]")
    _unknown(boom, BOOM_KEYS, f"{where}: [boom]")
    base = boom.get("base")
    if base is None:
        raise InputError(f"{where}: [boom]: missing 'base' (\"fixed\" or \"free\")")
    if base not in ("fixed", "free"):
        raise InputError(f"{where}: [boom]: base must be \"fixed\" or \"free\", got {base!r}")
    base_mass = None
    if "base_mass" in boom:
        base_mass = _number(boom["base_mass"], f"{where}: [boom]", "base_mass")
        if base_mass <= 0:
            raise InputError(f"{where}: [boom]: base_mass must be > 0 kg, got {base_mass:g}")
    if base == "free" and base_mass is None:
        raise InputError(f"{where}: [boom]: a free base needs 'base_mass' [kg]")
    nodes = boom.get("node")
    if not isinstance(nodes, list) or not nodes:
        raise InputError(f"{where}: [boom]: needs at least one [[boom.node]] entry")
    masses, links = [], []
    for i, node in enumerate(nodes, start=1):
        at = f"{where}: node {i}"
        if not isinstance(node, Mapping):
            raise InputError(f"{at}: expected a table, got {node!r}")
        _unknown(node, NODE_KEYS, at)
        if "mass" not in node:
            raise InputError(f"{at}: missing 'mass'")
        m = _number(node["mass"], at, "mass")
        if m <= 0:
            raise InputError(f"{at}: mass must be > 0 kg, got {m:g}")
        masses.append(m)
        links.append(_link(node, at, base_dir))
    grav = d.get("gravity", {"g": 0.0})
    if not isinstance(grav, Mapping):
        raise InputError(f"{where}: [gravity] must be a table with 'g' [m/s^2], got {grav!r}")
    _unknown(grav, GRAVITY_KEYS, f"{where}: [gravity]")
    if "g" not in grav:
        raise InputError(f"{where}: [gravity]: missing 'g' [m/s^2] (g = 0 for orbit only)")
    g = _number(grav["g"], f"{where}: [gravity]", "g")
    offload = _number(grav.get("offload", 0.0), f"{where}: [gravity]", "offload")
    if not 0.0 <= offload <= 1.0:
        raise InputError(f"{where}: [gravity]: offload must be within 0..1, got {offload:g}")
    return Boom(tuple(masses), tuple(links), base=base, base_mass=base_mass, g=g,
                offload=offload, source=where)


def read_boom(path: str | os.PathLike[str]) -> tuple[Boom, str]:
    """Load and validate a boom file; joint files are read relative to its folder.

    Returns
    -------
    (Boom, str)   the boom, and the line to print when the file has no ``[gravity]``
        (:func:`gravity_note`; ``""`` when it has one), from one parse of the file

    Raises
    ------
    InputError
        When the file is missing, is not TOML, or an entry is bad (the message names it).
    """
    from joints.io.files import read_text_file

    p = Path(path)
    text = read_text_file(p, "boom file", max_bytes=BOOM_MAX_BYTES)
    try:
        d = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise InputError(f"{p}: not valid TOML ({exc})") from None
    except RecursionError:
        raise InputError(f"{p}: TOML nested too deep") from None
    return boom_from_dict(d, str(p), p.parent), _note(path, "gravity" in d)


def load_boom(path: str | os.PathLike[str]) -> Boom:
    """The boom of a boom file (:func:`read_boom` without its note)."""
    return read_boom(path)[0]


# -- writing ----------------------------------------------------------------------------------
def _toml_value(v: Any) -> str:
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (int, float)):
        if not math.isfinite(v):
            raise InputError(f"boom file: cannot write the non-finite number {v!r}")
        return repr(float(v))
    if isinstance(v, Mapping):
        return "{" + ", ".join(f"{k} = {_toml_value(x)}" for k, x in v.items()) + "}"
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    raise InputError(f"boom file: cannot write {v!r}")


def boom_to_toml(boom: Boom, base_dir: str | os.PathLike[str] = ".") -> str:
    """The boom file's text for a boom (floats at full precision, exact round trip).

    Links loaded from joint files are written as ``joint = "<path relative to base_dir>"``
    (with ``law = "table"`` for a table); inline surfaces as ``terms``; linear elements as
    ``k``, ``c``.  A table that did not come from a file cannot be written inline.
    """
    base_dir = Path(base_dir)
    lines = ["[boom]", f"base = {_toml_value(boom.base)}"]
    if boom.base_mass is not None:
        lines.append(f"base_mass = {_toml_value(boom.base_mass)}")
    for i, (m, link) in enumerate(zip(boom.masses, boom.links, strict=True), start=1):
        lines += ["", "[[boom.node]]", f"mass = {_toml_value(m)}"]
        law = link.law
        if link.source != "inline":
            rel = os.path.relpath(Path(link.source), base_dir)
            lines.append(f"joint = {_toml_value(Path(rel).as_posix())}")
            if isinstance(law, Table):
                lines.append('law = "table"')
        elif isinstance(law, Table):
            raise InputError(f"boom file: node {i}: a table link must come from a joint file")
        elif link.kind == "linear" and law.types() == ["linear"] and isinstance(law.terms[0], Linear):
            t = law.terms[0]
            lines += [f"k = {_toml_value(t.k)}", f"c = {_toml_value(t.c)}"]
        else:
            lines.append(f"terms = {_toml_value([t.to_dict() for t in law.terms])}")
    lines += ["", "[gravity]", f"g = {_toml_value(boom.g)}",
              f"offload = {_toml_value(boom.offload)}", ""]
    return "\n".join(lines)


def save_boom(boom: Boom, path: str | os.PathLike[str]) -> None:
    """Write a boom file atomically; joint paths are made relative to its folder."""
    p = Path(path)
    write_text(p, boom_to_toml(boom, p.parent))
