"""The C formatter of CSV numbers writes exactly Python's ``"%.17g" % x``, character for character.

The C path decides a number's 17 digits by one rounding in extended precision and hands the
numbers it cannot decide (near-ties, exponents beyond its table) to ``snprintf``; the
reference is Python's own formatting, correctly rounded.  Equality is exact: a response file
must read back to the same doubles and be the same file whichever path wrote it.
"""

from __future__ import annotations

import platform

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from structure.simulate import csvtext

pytestmark = pytest.mark.skipif(not csvtext.compiled(), reason="no C compiler")


def _same(values: np.ndarray) -> None:
    a = np.asarray(values, float).reshape(-1, 1)
    c, py = csvtext.csv_rows(a), csvtext.csv_rows(a, use_c=False)
    if c != py:
        bad = [(x, s, t) for x, s, t in zip(a[:, 0], c.split("\n"), py.split("\n"), strict=False)
               if s != t]
        raise AssertionError(f"{len(bad)} numbers differ, e.g. {bad[:5]}")


@pytest.mark.skipif(platform.machine() not in ("x86_64", "AMD64", "i686", "i386"),
                    reason="the extended-precision path is for x86's 80-bit long double")
def test_the_fast_path_is_in_use_on_x86():
    # the equalities below would hold through snprintf alone: this says they test the fast path
    assert csvtext.fast_path()


def test_special_values_and_edges():
    p10 = 10.0 ** np.arange(-320, 309, dtype=float)
    edges = np.concatenate([
        [0.0, -0.0, np.nan, np.inf, -np.inf, 5e-324, -5e-324, 2.2250738585072014e-308,
         1.7976931348623157e308, 0.5, 2.5, 0.125, 1e16, 1e17, 9.999999999999999e16,
         123456789012345678.0, 1e-4, 1e-5, 0.1, 1 / 3],
        p10, np.nextafter(p10, 0.0), np.nextafter(p10, np.inf), -p10,
        np.arange(-2000, 2000) * 0.5, np.arange(1, 20000) * 2.0 ** -20])
    _same(edges)


def test_a_million_numbers_over_every_scale():
    rng = np.random.default_rng(7)
    m = rng.random(400_000) + 0.5
    scaled = m * 10.0 ** rng.integers(-40, 48, m.size)
    bits = rng.integers(0, 2**63, size=300_000, dtype=np.uint64)
    raw = bits.view(np.float64)
    rounded = np.round(rng.standard_normal(300_000) * 1e6) / 1e3   # short decimals: ties
    _same(np.concatenate([scaled, -scaled[:50_000], raw, rounded]))


@settings(max_examples=300, deadline=None)
@given(st.lists(st.floats(allow_nan=True, allow_infinity=True), min_size=1, max_size=50))
def test_any_double(xs):
    _same(np.array(xs, float))


def test_rows_and_blocks(tmp_path, monkeypatch):
    rng = np.random.default_rng(3)
    data = rng.standard_normal((37, 11)) * 1e-3
    text = csvtext.csv_rows(data)
    assert text == "".join(",".join(format(x, ".17g") for x in row) + "\n" for row in data.tolist())
    monkeypatch.setattr(csvtext, "BLOCK_NUMBERS", 30)  # several blocks of two rows
    path = tmp_path / "rows.csv"
    with open(path, "wb") as fh:
        csvtext.write_rows(fh, data)
    assert path.read_text() == text
    np.testing.assert_array_equal(np.loadtxt(path, delimiter=","), data)   # round trip
    assert csvtext.csv_rows(np.zeros((0, 3))) == ""
    with pytest.raises(ValueError, match="2-D"):
        csvtext.csv_rows(np.zeros(3))
