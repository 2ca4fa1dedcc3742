"""Simulation-error refinement of memory laws (structure.refine, generic over term.PARAMS):
from a start 13 % off the truth, the law a record was simulated with comes back.

Only Maxwell here: a Jenkins law refined this way stalls (from 3 % off, k moved the wrong
way, 14550 -> 14328 N/m with the linear part free; 14500 -> 14551 with it held): the core
decides the slip per RK4 stage, so the simulated response jumps as k moves a stage across
the slip level and the forward-difference Jacobian is meaningless.  identify's path fit of
Jenkins (exact slip) needs no refinement (tests/test_memory_rig.py)."""

from __future__ import annotations

import numpy as np
import pytest

from tests.closeness import MEMORY_REFINE_REL


@pytest.mark.parametrize("name", ["maxwell"])
def test_refine_recovers_a_memory_law(name):
    from joints.io.record import Record
    from joints.laws.memory import Jenkins, Maxwell
    from joints.laws.surface import Surface
    from joints.laws.terms import Linear
    from structure.discover.compare import rig_boom
    from structure.refine.fit import refine
    from structure.simulate.integrate import simulate
    from structure.simulate.loads import Sampled

    fs, mass = 500.0, 2.0
    t = np.arange(0.0, 4.0, 1.0 / fs)
    env = 0.55 + 0.45 * np.sin(2 * np.pi * t / 1.37)
    f = 25.0 * env * np.sin(2 * np.pi * 5.0 * t) + 8.0 * np.sin(2 * np.pi * 17.0 * t + 1.0)
    law = Jenkins(k=1.5e4, fs=4.0) if name == "jenkins" else Maxwell(k=4000.0, c=40.0)
    truth = Surface((Linear(k=9500.0, c=1.0), law))
    # the record and the refinement simulate alike: 8 RK4 steps per sample
    r = simulate(rig_boom(truth, mass), Sampled(t, f[:, None], (1,)), float(t[-1]),
                 dt=1.0 / (8 * fs), output_interval=1.0 / fs, energy=False)
    rec = Record(t, f, r.x[:, 0], r.v[:, 0])
    off = 0.87
    start = Surface((Linear(k=9000.0, c=1.2), law.replace(**{p: off * getattr(law, p)
                                                             for p in law.PARAMS})))
    ref = refine(start, mass, rec, n_segments=1, substeps=8, interp="linear")
    got = ref.law.terms[1]
    for p in law.PARAMS:
        assert getattr(got, p) == pytest.approx(getattr(law, p), rel=MEMORY_REFINE_REL), (p, got)
    assert ref.objective_end < 1e-3 * ref.objective_start
