"""The compiled driver against an independent implementation: the plainest fused-loop C.

``benchmarks/boom_limit.c`` integrates a chain of linear + cubic + regularised Coulomb links
with one hand-written loop per RK4 stage (no batches, no checks, no energy terms), in the
floating point operations of the core, in its order.  ``simulate`` (with its energy balance,
batches, split node loops for chains of 6 nodes and more, or the fused one below) must give
the same outputs bit for bit.  The chain, its load and the limit's loader are the benchmark's
own (``benchmarks/bench_boom.py``), so that this test checks what the benchmark times.
"""

from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np
import pytest

from structure.native import toolchain
from structure.simulate.integrate import _plan, simulate

_BENCH = Path(__file__).resolve().parents[1] / "benchmarks" / "bench_boom.py"


@pytest.fixture(scope="module")
def bench():
    if toolchain.find_compiler() is None:
        pytest.skip("no C compiler")
    spec = importlib.util.spec_from_file_location("bench_boom", _BENCH)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


@pytest.mark.parametrize("n", [3, 5, 6, 11])
def test_simulate_equals_the_fused_loop_limit_bit_for_bit(bench, n):
    boom, load = bench.chain_of(n), bench.chain_load(n)
    h, every, t_end = 5e-4, 4, 0.4
    r = simulate(boom, load, t_end, dt=h, output_interval=every * h)
    assert r.success and r.method == "compiled", r.message
    plan = _plan(boom, load, t_end, "orbit", None, None, h, every * h)
    out = bench.limit_runner(bench.limit_lib(), boom, plan)()
    # the chain moves (friction slips, the cubic acts): not a comparison of zeros
    assert np.max(np.abs(r.v)) > 2 * bench.CHAIN["v_slip"]
    assert np.max(np.abs(r.x)) > 1e-4
    np.testing.assert_array_equal(r.x, out[:, :n])
    np.testing.assert_array_equal(r.v, out[:, n:])
