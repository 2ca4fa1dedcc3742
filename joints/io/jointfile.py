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


@dataclass(frozen=True)
class Joint:
    """Contents of a joint file.

    Parameters
    ----------
    surface : Surface or None
    table : Table or None
    test_mass : TestMass or None
    meta : dict   free-form, JSON-serialisable notes (source record, grid, fit scores)
    """

    surface: Surface | None = None
    table: Table | None = None
    test_mass: TestMass | None = None
    meta: dict[str, Any] = field(default_factory=dict, compare=False)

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
        return cls(surface, table, tm, dict(d.get("meta", {})))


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
