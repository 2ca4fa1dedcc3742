"""The joint file (docs/joint-file.md): a surface, a table, or both, and an estimated test mass.

No pickle: a joint file is JSON, and loading it never executes code.
"""

from __future__ import annotations

import math
import os
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol, runtime_checkable

import numpy as np
from numpy.typing import ArrayLike, NDArray

from joints.errors import InputError
from joints.io.files import write_json
from joints.laws.surface import Surface
from joints.laws.table import Table

FORMAT = "forcestate/joint"
VERSION = 1
#: The largest joint file read [bytes] (a 1000 x 1000 table with std and counts is ~60 MB).
JOINT_MAX_BYTES = 256 << 20


@runtime_checkable
class JointLaw(Protocol):
    """What ``structure`` needs of a joint: its force and slopes over (x, v)."""

    def force(self, x: ArrayLike, v: ArrayLike) -> NDArray[np.float64]: ...
    def dfdx(self, x: ArrayLike, v: ArrayLike) -> NDArray[np.float64]: ...
    def dfdv(self, x: ArrayLike, v: ArrayLike) -> NDArray[np.float64]: ...


@dataclass(frozen=True)
class TestMass:
    """Mass estimated together with the joint law.

    Parameters
    ----------
    value : float  [kg]
    std : float  [kg]   standard error
    """

    __test__ = False  # not a pytest test class
    value: float
    std: float = 0.0


@dataclass(frozen=True, eq=False)
class ParameterCovariance:
    """Covariance of a joint's identified parameters (the surface terms and the test mass).

    Stored in the joint file beside the terms, as ``"surface": {"terms": [...],
    "covariance": {"names": [...], "matrix": [[...]]}}``.  A name is
    ``"<term index>.<type>.<param>"`` (term index 0-based in the surface's ``terms`` list,
    e.g. ``"0.linear.k"``, ``"2.deadband.gap"``) or ``"test_mass"``; parameters that were not
    fitted (held at 0, or fixed) have no row.

    Parameters
    ----------
    names : tuple of str
    matrix : ndarray (p, p)  [products of the parameters' SI units]   symmetric, positive
        semi-definite
    """

    names: tuple[str, ...]
    matrix: NDArray[np.float64]

    def __post_init__(self) -> None:
        names = tuple(str(n) for n in self.names)
        m = np.array(self.matrix, dtype=float)
        object.__setattr__(self, "names", names)
        object.__setattr__(self, "matrix", m)
        if m.shape != (len(names), len(names)):
            raise InputError(f"covariance: matrix must be {len(names)} x {len(names)} for "
                             f"{len(names)} names, got shape {m.shape}")
        if len(set(names)) != len(names):
            raise InputError(f"covariance: names must be unique, got {list(names)}")
        if not np.all(np.isfinite(m)):
            raise InputError("covariance: matrix has non-finite entries")
        scale = np.sqrt(np.outer(np.abs(np.diag(m)), np.abs(np.diag(m)))) + 1e-300
        if np.any(np.abs(m - m.T) > 1e-9 * scale):
            raise InputError("covariance: matrix must be symmetric")
        if np.any(np.diag(m) < 0):
            i = int(np.flatnonzero(np.diag(m) < 0)[0])
            raise InputError(f"covariance: variance of {names[i]!r} must be >= 0, got {m[i, i]!r}")

    @property
    def std(self) -> NDArray[np.float64]:
        """Standard errors, the square roots of the diagonal [SI units]."""
        return np.sqrt(np.diag(self.matrix))

    def to_dict(self) -> dict[str, Any]:
        """The ``"covariance"`` object of the joint file."""
        return {"names": list(self.names), "matrix": self.matrix.tolist()}

    @classmethod
    def from_dict(cls, d: Any, where: str = "covariance") -> ParameterCovariance:
        """Read the ``"covariance"`` object of the joint file."""
        if not isinstance(d, Mapping) or "names" not in d or "matrix" not in d:
            raise InputError(f"{where}: expected {{'names': [...], 'matrix': [[...]]}}")
        names, matrix = d["names"], d["matrix"]
        if not isinstance(names, list) or not all(isinstance(n, str) for n in names):
            raise InputError(f"{where}: names must be a list of strings, got {names!r}")
        try:
            arr = np.array(matrix, dtype=float)
        except (TypeError, ValueError):
            raise InputError(f"{where}: matrix must be a list of lists of numbers") from None
        if arr.size == 0:
            arr = arr.reshape(0, 0)
        try:
            return cls(tuple(names), arr)
        except InputError as exc:
            raise InputError(f"{where}: {str(exc).removeprefix('covariance: ')}") from None


@dataclass(frozen=True)
class Joint:
    """Contents of a joint file.

    Parameters
    ----------
    surface : Surface or None
    table : Table or None
    test_mass : TestMass or None
    meta : dict   free-form, JSON-serialisable notes (source record, grid, fit scores)
    covariance : ParameterCovariance or None   of the surface's parameters and the test mass
        (written inside the ``"surface"`` object; None: only the terms' ``std`` are known)
    """

    surface: Surface | None = None
    table: Table | None = None
    test_mass: TestMass | None = None
    meta: dict[str, Any] = field(default_factory=dict, compare=False)
    covariance: ParameterCovariance | None = field(default=None, compare=False)

    def __post_init__(self) -> None:
        if self.surface is None and self.table is None:
            raise InputError("joint: needs a surface, a table, or both")

    def law(self, prefer: str = "surface") -> Surface | Table:
        """The law to evaluate: ``prefer`` ("surface" or "table") when present, else the other."""
        if prefer not in ("surface", "table"):
            raise InputError(f"joint: prefer must be 'surface' or 'table', got {prefer!r}")
        first, second = (self.surface, self.table) if prefer == "surface" else (self.table, self.surface)
        return first if first is not None else second  # type: ignore[return-value]

    def to_dict(self) -> dict[str, Any]:
        """The joint file's JSON object."""
        d: dict[str, Any] = {"format": FORMAT, "version": VERSION}
        if self.surface is not None:
            d["surface"] = self.surface.to_dict()
            if self.covariance is not None:
                d["surface"]["covariance"] = self.covariance.to_dict()
        if self.table is not None:
            d["table"] = self.table.to_dict()
        if self.test_mass is not None:
            d["test_mass"] = {"value": self.test_mass.value, "std": self.test_mass.std, "unit": "kg"}
        if self.meta:
            d["meta"] = self.meta
        return d

    @classmethod
    def from_dict(cls, d: Mapping[str, Any], where: str = "joint") -> Joint:
        """Read a joint file's JSON object; ``where`` names the file in errors."""
        if not isinstance(d, Mapping):
            raise InputError(f"{where}: a joint file holds a JSON object")
        if d.get("format") != FORMAT:
            raise InputError(f"{where}: field 'format' must be {FORMAT!r}, got {d.get('format')!r}")
        if d.get("version") != VERSION:
            raise InputError(f"{where}: field 'version' must be {VERSION}, got {d.get('version')!r}")
        surface = Surface.from_dict(d["surface"], f"{where}: surface") if "surface" in d else None
        cov = None
        if surface is not None and isinstance(d["surface"], Mapping) and "covariance" in d["surface"]:
            cov = ParameterCovariance.from_dict(d["surface"]["covariance"],
                                                f"{where}: surface.covariance")
            _check_names(cov, surface, f"{where}: surface.covariance")
        table = Table.from_dict(d["table"], f"{where}: table") if "table" in d else None
        tm = None
        if "test_mass" in d:
            m = d["test_mass"]
            try:
                tm = TestMass(float(m["value"]), float(m.get("std", 0.0)))
            except (TypeError, KeyError, ValueError):
                raise InputError(
                    f"{where}: test_mass must be {{'value': kg, 'std': kg}}, got {m!r}") from None
            if not (math.isfinite(tm.value) and tm.value > 0):
                raise InputError(f"{where}: test_mass value must be > 0, got {tm.value!r}")
        if surface is None and table is None:
            raise InputError(f"{where}: needs a 'surface', a 'table', or both")
        return cls(surface, table, tm, dict(d.get("meta", {})), cov)


def _check_names(cov: ParameterCovariance, surface: Surface, where: str) -> None:
    """Every covariance name must be a parameter of the surface (or the test mass)."""
    for name in cov.names:
        if name == "test_mass":
            continue
        idx, _, rest = name.partition(".")
        typ, _, par = rest.partition(".")
        ok = idx.isdigit() and int(idx) < len(surface.terms)
        t = surface.terms[int(idx)] if ok else None
        if t is None or t.type != typ or par not in t.PARAMS:
            raise InputError(f"{where}: name {name!r} is not a parameter of the surface "
                             "(expected '<term index>.<type>.<param>' or 'test_mass')")


def load_joint(path: str | os.PathLike[str]) -> Joint:
    """Load a joint file.

    Raises
    ------
    InputError
        Naming the file and the field when it does not exist or is malformed.
    """
    from joints.io.files import load_json_text, read_text_file

    p = Path(path)
    text = read_text_file(p, "joint file", max_bytes=JOINT_MAX_BYTES)
    d = load_json_text(text, str(p))
    return Joint.from_dict(d, str(p))


def save_joint(joint: Joint, path: str | os.PathLike[str]) -> None:
    """Write a joint file atomically (full float precision, exact round trip)."""
    write_json(path, joint.to_dict())
