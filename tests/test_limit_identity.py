"""The compiled driver against an independent implementation: the plainest fused-loop C.

``benchmarks/boom_limit.c`` integrates a chain of linear + cubic + regularised Coulomb links
with one hand-written loop per RK4 stage (no batches, no checks, no energy terms), in the
floating point operations of the core, in its order.  ``simulate`` (with its energy balance,
batches, split node loops for chains of 6 nodes and more, or the fused one below) must give
the same outputs bit for bit.
"""

from __future__ import annotations

import ctypes
from pathlib import Path

import numpy as np
import pytest

from joints.laws.surface import Surface
from joints.laws.terms import Coulomb, Cubic, Linear
from structure.boom import Boom, Link
from structure.native import toolchain
from structure.simulate import compiled
from structure.simulate.integrate import _plan, simulate
from structure.simulate.loads import Sine, combine

LIMIT_C = Path(__file__).resolve().parents[1] / "benchmarks" / "boom_limit.c"
CHAIN = {"k": 2.0e4, "c": 2.0, "k3": 1.0e8, "fc": 3.0, "v_slip": 0.02}
_D = ctypes.POINTER(ctypes.c_double)


@pytest.fixture(scope="module")
def limit() -> ctypes.CDLL:
    if toolchain.find_compiler() is None:
        pytest.skip("no C compiler")
    path = toolchain.build_library({LIMIT_C.name: LIMIT_C.read_bytes()}, LIMIT_C.name,
                                   "test_limit", None, compiled.CFLAGS)
    lib = ctypes.CDLL(str(path))
    lib.limit_run.restype = None
    lib.limit_run.argtypes = [ctypes.c_int, *[_D] * 6, ctypes.c_double, ctypes.c_long,
                              ctypes.c_int, ctypes.POINTER(ctypes.c_int), _D, ctypes.c_long,
                              _D, _D]
    return lib


def _chain(n: int) -> tuple[Boom, object]:
    law = Surface((Linear(k=CHAIN["k"], c=CHAIN["c"]), Cubic(k3=CHAIN["k3"]),
                   Coulomb(fc=CHAIN["fc"], v_slip=CHAIN["v_slip"])))
    boom = Boom(tuple(1.0 + 0.5 * ((j * 7) % 3) for j in range(n)),
                tuple(Link(law) for _ in range(n)))
    load = combine([Sine(node=n, amp=20.0, freq=8.0), Sine(node=n // 2, amp=5.0, freq=13.0)])
    return boom, load


@pytest.mark.parametrize("n", [3, 5, 6, 11])
def test_simulate_equals_the_fused_loop_limit_bit_for_bit(limit, n):
    boom, load = _chain(n)
    h, every, t_end = 5e-4, 4, 0.4
    r = simulate(boom, load, t_end, dt=h, output_interval=every * h)
    assert r.success and r.method == "compiled", r.message
    plan = _plan(boom, load, t_end, "orbit", None, None, h, every * h)
    m = np.array(boom.masses)
    par = [np.full(n, CHAIN[name]) for name in ("k", "c", "k3", "fc", "v_slip")]
    drv = np.ascontiguousarray(plan.driven, dtype=np.intc)
    fd = np.ascontiguousarray(plan.f_drv)
    y = plan.state0.copy()
    out = np.zeros((plan.n_steps // plan.out_every + 1, 2 * n))
    p = [a.ctypes.data_as(_D) for a in (m, *par, fd, y, out)]
    limit.limit_run(n, *p[:6], plan.h, plan.n_steps, drv.size,
                    drv.ctypes.data_as(ctypes.POINTER(ctypes.c_int)), p[6], plan.out_every,
                    p[7], p[8])
    # the chain moves (friction slips, the cubic acts): not a comparison of zeros
    assert np.max(np.abs(r.v)) > 2 * CHAIN["v_slip"]
    assert np.max(np.abs(r.x)) > 1e-4
    np.testing.assert_array_equal(r.x, out[:, :n])
    np.testing.assert_array_equal(r.v, out[:, n:])
