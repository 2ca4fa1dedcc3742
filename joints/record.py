"""A measured (or simulated) record of one joint test: time, force and the motion channels.

Loading, validation and writing live in :mod:`joints.recordio`; this module is only the noun.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from joints.errors import InputError

Array = NDArray[np.float64]
CHANNELS = ("force", "x", "v", "a")


@dataclass(frozen=True, eq=False)
class Record:
    """One joint record, samples along axis 0 (time first).

    Parameters
    ----------
    t : ndarray (n,)  [s]      strictly increasing sample times
    force : ndarray (n,)  [N]  applied (shaker) force
    x : ndarray (n,) or None  [m]      displacement
    v : ndarray (n,) or None  [m/s]    velocity
    a : ndarray (n,) or None  [m/s^2]  acceleration
    source : str   where the record came from (file name), used in error messages
    meta : dict    free-form notes (drive frequency, instrument settings, ...)
    """

    t: Array
    force: Array
    x: Array | None = None
    v: Array | None = None
    a: Array | None = None
    source: str = "<memory>"
    meta: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        t = np.asarray(self.t, dtype=float)
        if t.ndim != 1:
            raise InputError(f"{self.source}: column 't' must be 1-D, got shape {t.shape}")
        object.__setattr__(self, "t", t)
        for name in CHANNELS:
            val = getattr(self, name)
            if val is None:
                continue
            arr = np.asarray(val, dtype=float)
            if arr.shape != t.shape:
                raise InputError(
                    f"{self.source}: column {name!r} has {arr.shape[0] if arr.ndim else 0} "
                    f"samples, column 't' has {t.size}")
            object.__setattr__(self, name, arr)

    @property
    def n(self) -> int:
        """Number of samples."""
        return int(self.t.size)

    @property
    def dt(self) -> float:
        """Median sample interval [s]."""
        return float(np.median(np.diff(self.t)))

    @property
    def fs(self) -> float:
        """Sample rate [Hz]."""
        return 1.0 / self.dt

    def replace(self, **changes: Any) -> Record:
        """A copy with channels changed (``dataclasses.replace``)."""
        return dataclasses.replace(self, **changes)

    def slice(self, start: int, stop: int | None = None) -> Record:
        """The samples ``start:stop``."""
        s = np.s_[start:stop]
        return self.replace(**{n: (None if getattr(self, n) is None else getattr(self, n)[s])
                               for n in ("t", *CHANNELS)})
