"""Hysteresis loops of a joint with memory about its 1 g and orbit states (paper Fig. 13).

A joint with memory (:mod:`joints.laws.memory`: Jenkins, Iwan, Bouc-Wen sliders, Maxwell
relaxation) has no single force-state surface, so the paper's Fig. 13 becomes a family of
loops: the force over one periodic cycle ``x = x0 + A cos(w t)`` at several amplitudes ``A``,
about the orbit state (``x0`` of the unloaded joint) and about the 1 g state (``x0`` where the
joint carries its preload).  Each loop gives the describing function (``k_eq``, ``c_eq``, the
energy dissipated per cycle and the loss factor).

The loading path: the 1 g state is reached with the load ramped on slowly from rest (the
virgin loading curve, :meth:`joints.laws.base.Term.static_state`); the loop is the periodic
cycle reached after that, cycle after cycle (:func:`joints.laws.memory.describing_function`).

Examples
--------
>>> from joints.laws.memory import Jenkins
>>> from joints.laws.surface import Surface
>>> from joints.laws.terms import Cubic, Linear
>>> law = Surface((Linear(k=2000.0, c=0.5), Cubic(k3=2e7), Jenkins(k=3000.0, fs=3.0)))
>>> h = earth_space_loops(law, preload=19.6133, amplitudes=[3e-3], frequency=5.0, steps=100)
>>> cs, ce = h.states["space"][0].c_eq, h.states["earth"][0].c_eq   # the slider's loop
>>> abs(ce / cs - 1.0) < 0.01                                        # is the same in both
True
>>> h.states["earth"][0].k_eq > h.states["space"][0].k_eq   # the cubic spring, preloaded
True
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from joints.errors import InputError
from joints.laws.surface import Surface
from joints.linearize.reference import StaticState, earth_state, space_state

Array = NDArray[np.float64]


@dataclass(frozen=True, eq=False)
class Loop:
    """One periodic cycle of a joint with memory.

    Parameters
    ----------
    amplitude : float  [m]   ``A``
    x : ndarray  [m]   displacement over the cycle, ``x0 + A cos(w t)``
    force : ndarray  [N]   the joint's force over the cycle
    k_eq : float  [N/m]   c_eq : float  [N s/m]   first-harmonic stiffness and damping
    energy : float  [J]   dissipated per cycle, ``pi c_eq w A^2``
    loss_factor : float   ``c_eq w / k_eq``
    cycles : int   cycles integrated until periodic
    """

    amplitude: float
    x: Array
    force: Array
    k_eq: float
    c_eq: float
    energy: float
    loss_factor: float
    cycles: int

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready numbers (without the cycle's samples)."""
        return {"amplitude": self.amplitude, "k_eq": self.k_eq, "c_eq": self.c_eq,
                "energy": self.energy, "loss_factor": self.loss_factor, "cycles": self.cycles}


@dataclass(frozen=True, eq=False)
class EarthSpaceLoops:
    """Loops about the orbit (``"space"``) and 1 g (``"earth"``) states.

    Parameters
    ----------
    frequency : float  [Hz]
    preload : float  [N]
    reference : dict   state name -> :class:`StaticState`
    states : dict   state name -> list of :class:`Loop`, one per amplitude (ascending)
    """

    frequency: float
    preload: float
    reference: dict[str, StaticState]
    states: dict[str, list[Loop]]

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready summary: the states and every loop's describing function."""
        return {"frequency": self.frequency, "preload": self.preload,
                "loading_path": "load ramped on slowly from rest (virgin loading curve)",
                "states": {n: {"x0": self.reference[n].x0, "load": self.reference[n].load,
                               "loops": [lp.to_dict() for lp in loops]}
                           for n, loops in self.states.items()}}


def earth_space_loops(law: Surface, preload: float, amplitudes: Sequence[float] | ArrayLike,
                      frequency: float, offload: float = 0.0, steps: int = 400) -> EarthSpaceLoops:
    """Periodic loops of a joint with memory at several amplitudes, in orbit and in 1 g.

    Parameters
    ----------
    law : Surface   a surface holding at least one law with memory
    preload : float  [N]   the weight the joint carries in 1 g
    amplitudes : sequence of float  [m]   each > 0
    frequency : float  [Hz]   drive frequency of the cycles (> 0)
    offload : float   fraction 0..1 of the preload carried by a suspension
    steps : int   RK4 steps per cycle (the loop's samples)

    Returns
    -------
    EarthSpaceLoops

    Raises
    ------
    InputError
        A law without memory (its force-state surface says it all: use
        :func:`joints.linearize.reference.earth_vs_space`), an amplitude or frequency that is
        not a positive number.
    """
    from joints.laws.memory import describing_function

    if not isinstance(law, Surface) or not any(t.N_STATES for t in law.terms):
        raise InputError("hysteresis loops: the law has no term with memory (maxwell, jenkins, "
                         "iwan, bouc_wen); its force-state surface is its linearization")
    amps = np.sort(np.asarray(amplitudes, dtype=float).ravel())
    if amps.size == 0 or not np.all(np.isfinite(amps)) or np.any(amps <= 0.0):
        raise InputError(f"hysteresis loops: amplitudes must be numbers > 0 m, got "
                         f"{np.asarray(amplitudes).tolist()!r}")
    if not (math.isfinite(frequency) and frequency > 0.0):
        raise InputError(f"hysteresis loops: frequency must be a number > 0 Hz, got {frequency!r}")
    reference = {"space": space_state(law), "earth": earth_state(law, preload, offload)}
    w = 2.0 * math.pi * frequency
    states: dict[str, list[Loop]] = {}
    for name, st in reference.items():
        loops = []
        for a in amps:
            d = describing_function(law.terms, st.x0, float(a), w, steps=steps, loop=True)
            loops.append(Loop(float(a), d["x"], d["force"], float(d["k_eq"]), float(d["c_eq"]),
                              float(d["energy"]), float(d["loss_factor"]), int(d["cycles"])))
        states[name] = loops
    return EarthSpaceLoops(float(frequency), float(preload), reference, states)
