"""Identified parameters beside the rig's truth: matching terms and naming them."""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from joints.laws.surface import Surface
from joints.laws.terms import Coulomb


@dataclass(frozen=True)
class Row:
    """One parameter: identified value, standard error, truth, error.

    Parameters
    ----------
    key : str      ``"<type>[#i].<param>"``, e.g. ``"coulomb#2.fc"``
    label : str    what it is on the rig, e.g. ``"LVT friction fc"``
    unit : str
    truth : float
    value : float
    std : float
    """

    key: str
    label: str
    unit: str
    truth: float
    value: float
    std: float

    @property
    def error(self) -> float:
        """``value - truth`` [unit]."""
        return self.value - self.truth

    @property
    def rel_error(self) -> float | None:
        """``(value - truth) / |truth|``; None when the truth is 0."""
        return None if self.truth == 0 else self.error / abs(self.truth)

    @property
    def sigmas(self) -> float | None:
        """``|value - truth| / std``; None without a standard error."""
        return abs(self.error) / self.std if self.std > 0 else None

    def to_dict(self) -> dict[str, Any]:
        return {"label": self.label, "unit": self.unit, "truth": self.truth,
                "value": self.value, "std": self.std, "rel_error": self.rel_error}


def keyed(surface: Surface) -> dict[str, tuple[float, float, str]]:
    """``{key: (value, std, unit)}`` with Coulomb terms numbered by falling level ``fc``.

    The rig and the fit list friction terms in no particular order; sorting by level pairs
    the friction device (the larger) with the device and the transducer's with its own.
    """
    coul = sorted((t for t in surface.terms if isinstance(t, Coulomb)), key=lambda t: -t.fc)
    others = [t for t in surface.terms if not isinstance(t, Coulomb)]
    out: dict[str, tuple[float, float, str]] = {}
    for i, ct in enumerate(coul):
        for p in ct.PARAMS:
            out[f"coulomb#{i + 1}.{p}"] = (getattr(ct, p), ct.std.get(p, 0.0), ct.UNITS[p])
    seen: dict[str, int] = {}
    for t in others:
        seen[t.type] = seen.get(t.type, 0) + 1
        name = t.type if seen[t.type] == 1 else f"{t.type}#{seen[t.type]}"
        for p in t.PARAMS:
            out[f"{name}.{p}"] = (getattr(t, p), t.std.get(p, 0.0), t.UNITS[p])
    return out


def compare(truth: Surface, fitted: Surface, labels: Mapping[str, str]) -> list[Row]:
    """Rows for the parameters named in ``labels`` (key -> label), in that order."""
    tk, fk = keyed(truth), keyed(fitted)
    rows = []
    for key, label in labels.items():
        if key not in fk:
            continue
        val, std, unit = fk[key]
        tru = tk.get(key, (0.0, 0.0, unit))[0]
        rows.append(Row(key, label, unit, float(tru), float(val), float(std)))
    return rows


def fmt(x: float | None, digits: int = 4) -> str:
    """A number for a table: ``g`` format, or an en dash for None."""
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return "–"
    return f"{x:.{digits}g}"


def fmt_pct(x: float | None) -> str:
    """A relative error in percent with its sign."""
    return "–" if x is None else f"{100 * x:+.2f} %"
