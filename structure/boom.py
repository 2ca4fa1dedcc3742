"""The lumped boom of the paper's Fig. 1: a chain of masses from the base outward, joined by links.

Link ``j`` (1-based, as in the CLI and the FMU) joins node ``j-1`` (0 is the base) to node ``j``;
its state is the relative motion ``d_j = x_j - x_{j-1}``, ``w_j = v_j - v_{j-1}`` and it carries
the joint law's restoring force ``f_j = law_j(d_j, w_j)`` [N], acting ``-f_j`` on node ``j`` and
``+f_j`` on node ``j-1``.  Gravity acts along the boom axis (+x, outward) on every node with the
acceleration ``g (1 - offload)``.  Reading the boom TOML lives in :mod:`structure.boomfile`.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any

from joints.errors import InputError
from joints.laws.surface import Surface
from joints.laws.table import Table


@dataclass(frozen=True)
class Link:
    """A massless link: an identified joint or a linear connecting element.

    Parameters
    ----------
    law : Surface or Table   the link force f(d, w) [N] over relative displacement d [m] and
        velocity w [m/s]; a linear element is a Surface of one ``linear`` term
    kind : str   "joint" (identified, from a file or inline terms) or "linear"
    source : str   the joint file the law came from, or "inline"
    """

    law: Surface | Table
    kind: str = "joint"
    source: str = "inline"

    def __post_init__(self) -> None:
        if not isinstance(self.law, (Surface, Table)):
            raise InputError(f"link: law must be a Surface or a Table, got {type(self.law).__name__}")
        if self.kind not in ("joint", "linear"):
            raise InputError(f"link: kind must be 'joint' or 'linear', got {self.kind!r}")


@dataclass(frozen=True)
class Boom:
    """A chain of lumped masses on a fixed or free base.

    Parameters
    ----------
    masses : tuple of float  [kg]   node masses, node 1 next to the base
    links : tuple of Link   ``links[j-1]`` joins node ``j-1`` to node ``j``
    base : str   "fixed" (a rigid spacecraft held still) or "free"
    base_mass : float or None  [kg]   mass of a free base
    g : float  [m/s^2]   gravity along the boom axis (+x outward), 0 in orbit
    offload : float   fraction of the weight carried by an off-loading suspension, 0..1
    source : str   the boom file, for messages
    """

    masses: tuple[float, ...]
    links: tuple[Link, ...]
    base: str = "fixed"
    base_mass: float | None = None
    g: float = 0.0
    offload: float = 0.0
    source: str = "<memory>"

    def __post_init__(self) -> None:
        masses = tuple(float(m) for m in self.masses)
        links = tuple(self.links)
        if not masses:
            raise InputError(f"{self.source}: a boom needs at least one node")
        for i, m in enumerate(masses, start=1):
            if not (math.isfinite(m) and m > 0):
                raise InputError(f"{self.source}: node {i}: mass must be > 0 kg, got {m!r}")
        if len(links) != len(masses):
            raise InputError(f"{self.source}: {len(masses)} nodes need {len(masses)} links, got {len(links)}")
        if self.base not in ("fixed", "free"):
            raise InputError(f"{self.source}: base must be 'fixed' or 'free', got {self.base!r}")
        if self.base == "free":
            bm = self.base_mass
            if bm is None or not (math.isfinite(bm) and bm > 0):
                raise InputError(f"{self.source}: a free base needs base_mass > 0 kg, got {bm!r}")
        if not math.isfinite(self.g):
            raise InputError(f"{self.source}: gravity g must be finite, got {self.g!r}")
        if not (0.0 <= self.offload <= 1.0):
            raise InputError(f"{self.source}: gravity offload must be within 0..1, got {self.offload!r}")
        object.__setattr__(self, "masses", masses)
        object.__setattr__(self, "links", links)

    @property
    def n_nodes(self) -> int:
        """Number of nodes N (not counting the base)."""
        return len(self.masses)

    @property
    def free_base_mass(self) -> float:
        """Mass of the free base [kg]; :class:`InputError` on a fixed base."""
        if self.base != "free" or self.base_mass is None:
            raise InputError(f"{self.source}: a {self.base} base has no base mass")
        return float(self.base_mass)

    @property
    def g_eff(self) -> float:
        """Net gravity along the axis after off-loading, ``g (1 - offload)`` [m/s^2]."""
        return self.g * (1.0 - self.offload)

    def replace(self, **changes: Any) -> Boom:
        """A copy with fields changed (``dataclasses.replace``)."""
        return dataclasses.replace(self, **changes)

    def in_orbit(self) -> Boom:
        """The same boom without gravity."""
        return self.replace(g=0.0)
