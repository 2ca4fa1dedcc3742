"""scipy.fft's plans of long transforms are let go (joints.limits.release_fft_plans)."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest
from scipy import fft

from joints.limits import release_fft_plans

_CHILD = """
import sys
import numpy as np
from scipy import fft
from joints.limits import release_fft_plans

def resident():
    with open("/proc/self/statm") as fh:
        return int(fh.read().split()[1]) * 4096.0

kind, n = sys.argv[1], int(sys.argv[2])
x = np.random.default_rng(0).normal(size=n)
if kind == "rfft":
    fft.rfft(x)
elif kind == "rfft32":
    fft.rfft(x.astype(np.float32))
else:
    fft.dct(x, type=1)
del x
held = resident()
release_fft_plans()
print(held - resident())
"""


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc/self/statm")
@pytest.mark.parametrize("kind", ["rfft", "rfft32", "dct1"])
def test_the_plans_of_a_long_transform_are_let_go(kind):
    # a transform of 2,000,003 samples (a prime: Bluestein, whose plan holds several arrays
    # of about that length) leaves its plan resident; released, the resident memory comes
    # back down by more than 4 bytes a sample, 8 MB (measured: 128 MB for the rfft, 64 MB
    # in single precision, 256 MB for the type-1 DCT).  In a fresh process: in one whose
    # heap earlier tests have used, freed memory can stay with the allocator, so the
    # resident size would not tell
    n = 2_000_003
    out = subprocess.run([sys.executable, "-c", _CHILD, kind, str(n)], capture_output=True,
                         text=True, check=True)
    assert float(out.stdout.split()[-1]) > 0.5 * 8 * n, out.stdout


def test_transforms_after_a_release_are_unchanged():
    x = np.random.default_rng(1).normal(size=4096)
    before = fft.rfft(x), fft.dct(x, type=2)
    release_fft_plans()
    after = fft.rfft(x), fft.dct(x, type=2)
    for b, a in zip(before, after, strict=True):
        np.testing.assert_array_equal(a, b)


def test_the_pipeline_releases_the_plans_of_long_records_only(monkeypatch):
    import joints.identify.pipeline as pipeline

    calls: list[int] = []
    monkeypatch.setattr(pipeline, "release_fft_plans", lambda: calls.append(1))
    pipeline._release_plans(pipeline.RELEASE_PLANS_FROM - 1)
    assert calls == []
    pipeline._release_plans(pipeline.RELEASE_PLANS_FROM)
    assert calls == [1]
