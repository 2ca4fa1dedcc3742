"""A measured (or simulated) record of one joint test: time, force and the motion channels.

Loading, validation and writing live in :mod:`joints.io.recordio`; this module is only the noun.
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


class _Sampled:
    """What a single-joint record and a boom record share: the time base, required channels."""

    t: Array
    source: str

    @property
    def dt(self) -> float:
        """Median sample interval [s]."""
        return float(np.median(np.diff(self.t)))

    @property
    def fs(self) -> float:
        """Sample rate [Hz]."""
        return 1.0 / self.dt

    def require(self, name: str) -> Array:
        """The channel ``name`` [SI units of the channel]; :class:`InputError` if it is absent."""
        val = getattr(self, name)
        if val is None:
            raise InputError(f"{self.source}: no {name!r} channel")
        return val


def _sliced(rec: Any, names: tuple[str, ...], start: int, stop: int | None) -> dict[str, Any]:
    s = np.s_[start:stop]
    return {n: (None if getattr(rec, n) is None else getattr(rec, n)[s]) for n in names}


@dataclass(frozen=True, eq=False)
class Record(_Sampled):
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

    def replace(self, **changes: Any) -> Record:
        """A copy with channels changed (``dataclasses.replace``)."""
        return dataclasses.replace(self, **changes)

    def slice(self, start: int, stop: int | None = None) -> Record:
        """The samples ``start:stop``."""
        return self.replace(**_sliced(self, ("t", *CHANNELS), start, stop))


BOOM_CHANNELS = ("force", "x", "v", "a", "link_force")


@dataclass(frozen=True, eq=False)
class BoomRecord(_Sampled):
    """A record of a boom test or simulation: every node's channels, time first.

    Node ``i`` (1-based, 1 next to the base) is column ``i - 1`` of each array; link ``j`` joins
    node ``j - 1`` (0 is the base) to node ``j``, so a chain of N nodes has N links.

    Parameters
    ----------
    t : ndarray (n,)  [s]   strictly increasing sample times
    force : ndarray (n, N) or None  [N]      external force on each node (a node without a
        force column in the file carries none: its column is zero, see ``meta["forced_nodes"]``)
    x : ndarray (n, N) or None  [m]          node displacements
    v : ndarray (n, N) or None  [m/s]        node velocities
    a : ndarray (n, N) or None  [m/s^2]      node accelerations
    link_force : ndarray (n, N) or None  [N] force carried by each link (response files)
    source : str   where the record came from (file name), used in error messages
    meta : dict    free-form notes

    Examples
    --------
    >>> import numpy as np
    >>> r = BoomRecord(t=np.arange(4) * 0.1, x=np.zeros((4, 3)))
    >>> r.n, r.n_nodes
    (4, 3)
    """

    t: Array
    force: Array | None = None
    x: Array | None = None
    v: Array | None = None
    a: Array | None = None
    link_force: Array | None = None
    source: str = "<memory>"
    meta: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        t = np.asarray(self.t, dtype=float)
        if t.ndim != 1:
            raise InputError(f"{self.source}: column 't' must be 1-D, got shape {t.shape}")
        object.__setattr__(self, "t", t)
        n_nodes = None
        for name in BOOM_CHANNELS:
            val = getattr(self, name)
            if val is None:
                continue
            arr = np.asarray(val, dtype=float)
            if arr.ndim != 2 or arr.shape[0] != t.size:
                raise InputError(
                    f"{self.source}: channel {name!r} must have shape (n_samples={t.size}, "
                    f"n_nodes), got {arr.shape}")
            if n_nodes is None:
                n_nodes = arr.shape[1]
            elif arr.shape[1] != n_nodes:
                raise InputError(
                    f"{self.source}: channel {name!r} has {arr.shape[1]} nodes, "
                    f"other channels have {n_nodes}")
            object.__setattr__(self, name, arr)
        if n_nodes is None or n_nodes == 0:
            raise InputError(f"{self.source}: a boom record needs at least one node channel")

    @property
    def n(self) -> int:
        """Number of samples."""
        return int(self.t.size)

    @property
    def n_nodes(self) -> int:
        """Number of nodes N."""
        return next(getattr(self, c).shape[1] for c in BOOM_CHANNELS if getattr(self, c) is not None)

    def replace(self, **changes: Any) -> BoomRecord:
        """A copy with channels changed (``dataclasses.replace``)."""
        return dataclasses.replace(self, **changes)

    def slice(self, start: int, stop: int | None = None) -> BoomRecord:
        """The samples ``start:stop``."""
        return self.replace(**_sliced(self, ("t", *BOOM_CHANNELS), start, stop))

    def node(self, i: int) -> Record:
        """Node ``i`` (1-based) as a single-joint :class:`Record` of its absolute motion.

        Raises :class:`~joints.errors.InputError` when ``i`` is out of range or the record
        has no force channel (a :class:`Record` needs one).
        """
        if isinstance(i, bool) or not isinstance(i, (int, np.integer)) or not 1 <= i <= self.n_nodes:
            raise InputError(f"{self.source}: node must be an integer in 1..{self.n_nodes}, got {i!r}")
        if self.force is None:
            raise InputError(f"{self.source}: no force channel, so node {i} is not a joint record")
        col = int(i) - 1
        return Record(t=self.t, force=self.force[:, col],
                      **{c: (None if getattr(self, c) is None else getattr(self, c)[:, col])
                         for c in ("x", "v", "a")},
                      source=f"{self.source}[node {i}]", meta=dict(self.meta))
