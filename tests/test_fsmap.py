"""Force-state maps: cell statistics against a brute-force count, tables, errors."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from joints.errors import InputError
from joints.identify.fsmap import (
    DEFAULT_GRID,
    DEFAULT_MIN_COUNT,
    ForceStateMap,
    force_state_map,
    map_record,
    net_force,
    residual_map,
)
from joints.io.record import Record
from joints.laws.surface import Surface
from joints.laws.terms import Coulomb, Linear
from tests.closeness import FSMAP_STAT_REL


def spiral(n=20_000, seed=0):
    """A ramped 5 Hz sine trajectory (the paper's spiral) with a noisy linear+friction force."""
    rng = np.random.default_rng(seed)
    t = np.linspace(0.0, 4.0, n)
    env = np.sin(np.pi * t / 4.0)
    w = 2 * np.pi * 5
    x = 2e-3 * env * np.sin(w * t)
    v = 2e-3 * env * w * np.cos(w * t)
    law = Surface((Linear(k=8000.0, c=5.0), Coulomb(fc=3.0)))
    f = law.force(x, v) + rng.normal(0.0, 0.2, n)
    return t, x, v, f, law


def brute(x, v, f, xe, ve):
    """Cell statistics by a loop over cells with searchsorted (the slow, obvious way)."""
    nx, nv = xe.size - 1, ve.size - 1
    ix = np.clip(np.searchsorted(xe, x, side="right") - 1, 0, nx - 1)
    iv = np.clip(np.searchsorted(ve, v, side="right") - 1, 0, nv - 1)
    count = np.zeros((nx, nv), int)
    mean = np.full((nx, nv), np.nan)
    std = np.full((nx, nv), np.nan)
    for i in range(nx):
        for j in range(nv):
            s = f[(ix == i) & (iv == j)]
            count[i, j] = s.size
            if s.size:
                mean[i, j] = s.mean()
            if s.size > 1:
                std[i, j] = s.std(ddof=1)
    return count, mean, std


def test_defaults_are_the_papers_grid():
    _, x, v, f, _ = spiral()
    m = force_state_map(x, v, f)
    assert m.shape == (DEFAULT_GRID, DEFAULT_GRID) == (20, 20)
    assert m.min_count == DEFAULT_MIN_COUNT
    assert m.x_range == (x.min(), x.max()) and m.v_range == (v.min(), v.max())


def near_edges(a, edges):
    """Samples within rounding of an inner edge: either neighbouring cell is right for them."""
    tol = 1e-12 * (edges[-1] - edges[0])
    return np.any(np.abs(a[:, None] - edges[None, 1:-1]) <= tol, axis=1)


def test_cell_statistics_match_brute_force():
    _, x, v, f, _ = spiral()
    rng = np.random.default_rng(1)
    x = x + rng.uniform(-1e-9, 1e-9, x.size)  # no sample on an edge, so the cell is unique
    m = force_state_map(x, v, f, grid=(12, 9))
    assert not (near_edges(x, m.x_edges) | near_edges(v, m.v_edges)).any()
    count, mean, std = brute(x, v, f, m.x_edges, m.v_edges)
    np.testing.assert_array_equal(m.count, count)
    assert m.n == x.size
    np.testing.assert_allclose(m.mean, mean, rtol=FSMAP_STAT_REL, equal_nan=True)
    np.testing.assert_allclose(m.std, std, rtol=FSMAP_STAT_REL, equal_nan=True)


def test_edges_belong_to_the_upper_cell_and_the_maximum_to_the_last():
    x = np.array([0.0, 0.5, 1.0, 1.0])
    v = np.array([0.0, 1.0, 0.25, 1.0])
    m = force_state_map(x, v, np.ones(4), grid=2, min_count=1)
    assert m.count.tolist() == [[1, 0], [1, 2]]


def test_spread_survives_a_large_offset():
    # sum(f^2) - n mean^2 would cancel to noise at an offset 1e9 times the spread
    rng = np.random.default_rng(3)
    x, v = rng.uniform(-1, 1, 5000), rng.uniform(-1, 1, 5000)
    d = rng.normal(0.0, 1e-3, 5000)
    m = force_state_map(x, v, 1e6 + d, grid=4)
    ref = force_state_map(x, v, d, grid=4)
    np.testing.assert_allclose(m.std, ref.std, rtol=1e-6)


def test_min_count_masks_sparse_cells_and_table_keeps_valid_means():
    _, x, v, f, law = spiral()
    m = force_state_map(x, v, f, min_count=30)
    assert np.array_equal(m.valid, m.count >= 30) and np.array_equal(m.mask, ~m.valid)
    assert m.mask.any() and m.valid.any()  # the spiral leaves the corners empty
    tab = m.to_table(fill="nearest", extrapolation="clamp")
    X, V = np.meshgrid(m.x, m.v, indexing="ij")
    np.testing.assert_allclose(tab.force(X, V)[m.valid], m.mean[m.valid], rtol=1e-12)
    assert np.array_equal(tab.valid, m.valid)
    assert tab.x_range == m.x_range and tab.v_range == m.v_range


def test_cell_means_follow_the_law():
    # a linear law is averaged exactly: the cell mean is the law at the cell's mean state,
    # which lies inside the cell; so |mean - law(centre)| <= half a cell of slope
    rng = np.random.default_rng(0)
    x, v = rng.uniform(-1e-3, 1e-3, 200_000), rng.uniform(-0.1, 0.1, 200_000)
    law = Surface((Linear(k=8000.0, c=5.0),))
    m = force_state_map(x, v, law.force(x, v), grid=10)
    X, V = np.meshgrid(m.x, m.v, indexing="ij")
    half = 8000.0 * np.diff(m.x_edges)[0] / 2 + 5.0 * np.diff(m.v_edges)[0] / 2
    assert np.all(np.abs(m.mean - law.force(X, V)) <= half)


def test_given_ranges_leave_out_samples_outside():
    x = np.array([-2.0, -0.5, 0.5, 2.0])
    v = np.array([0.0, -0.5, 0.5, 0.0])
    m = force_state_map(x, v, np.ones(4), grid=2, x_range=(-1, 1), v_range=(-1, 1), min_count=1)
    assert m.n == 2
    assert m.cell_index(np.array([5.0, -0.5]), np.array([0.0, -0.5])).tolist() == [-1, 0]


def test_residual_map_of_the_true_law_is_noise():
    _, x, v, f, law = spiral()
    m = force_state_map(x, v, f)
    r = residual_map(m, x, v, f, law)
    ok = r.valid
    # noise 0.2 N: a cell mean of n samples scatters by 0.2/sqrt(n); allow 5 of those
    assert np.all(np.abs(r.mean[ok]) < 5 * 0.2 / np.sqrt(r.count[ok]))
    assert np.array_equal(r.x_edges, m.x_edges)


def test_map_record_uses_net_force():
    t, x, v, f, _ = spiral()
    a = np.gradient(v, t)
    rec = Record(t, f + 2.0 * a, x, v, a)
    m = map_record(rec, 2.0)
    ref = force_state_map(x, v, f)
    np.testing.assert_allclose(m.mean, ref.mean, rtol=1e-9, atol=1e-9, equal_nan=True)
    assert m.mass == 2.0
    with pytest.raises(InputError, match="'a'"):
        map_record(Record(t, f, x, v), 2.0)


def test_net_force_is_eq3():
    np.testing.assert_allclose(net_force([3.0, 1.0], [1.0, -1.0], 2.0), [1.0, 3.0])
    with pytest.raises(InputError, match="mass"):
        net_force([1.0], [1.0], -2.0)
    with pytest.raises(InputError, match="shape"):
        net_force([1.0, 2.0], [1.0], 2.0)


@pytest.mark.parametrize("bad, match", [
    ({"x": [0.0, np.nan, 1.0]}, "x contains NaN"),
    ({"f": [0.0, np.inf, 1.0]}, "f_net contains NaN"),
    ({"v": [0.0, 1.0]}, "equal length"),
    ({"x": [1.0, 1.0, 1.0]}, "no range"),
    ({"grid": 1}, "grid"),
    ({"grid": (3, 4, 5)}, "grid"),
    ({"grid": 2.5}, "grid"),
])
def test_bad_input_names_the_problem(bad, match):
    args = {"x": [0.0, 0.5, 1.0], "v": [1.0, 0.0, -1.0], "f": [0.0, 1.0, 2.0], "grid": 2}
    args.update(bad)
    with pytest.raises(InputError, match=match):
        force_state_map(args["x"], args["v"], args["f"], args["grid"])


def test_the_map_is_frozen():
    _, x, v, f, _ = spiral(2000)
    m = force_state_map(x, v, f, grid=4)
    with pytest.raises(ValueError):
        m.mean[0, 0] = 1.0
    assert isinstance(m.replace(min_count=1), ForceStateMap)


@settings(max_examples=30, deadline=None)
@given(st.integers(2, 15), st.integers(2, 15), st.integers(0, 10_000))
def test_every_sample_is_counted_once(nx, nv, seed):
    rng = np.random.default_rng(seed)
    x, v = rng.normal(size=300), rng.standard_cauchy(300)
    m = force_state_map(x, v, np.ones(300), grid=(nx, nv), min_count=1)
    assert m.n == 300
    np.testing.assert_allclose(m.mean[m.count > 0], 1.0)


def test_plots_draw_on_the_axes_they_are_given():
    from matplotlib.figure import Figure

    from joints.plots.maps import plot_projection, plot_residual_map, plot_surface

    _, x, v, f, law = spiral()
    m = force_state_map(x, v, f)
    fig = Figure()
    ax3 = fig.add_subplot(1, 3, 1, projection="3d")
    arts = plot_surface(m, ax=ax3, fitted=law)
    assert len(arts) == 2 and arts[0].axes is ax3  # surface and wire frame
    ax = fig.add_subplot(1, 3, 2)
    arts = plot_projection(m, ax=ax, fitted=law, samples=(x, f), colorbar=False)
    assert all(a.axes is ax for a in arts)
    assert ax.get_xlabel() == "displacement x [mm]" and "[N]" in ax.get_ylabel()
    # one line of cell means per velocity column with >= 2 valid cells, one fitted each
    cols = int((m.valid.sum(axis=0) >= 2).sum())
    assert len(arts) == 1 + 2 * cols
    ax = fig.add_subplot(1, 3, 3)
    mesh, _ = plot_residual_map(residual_map(m, x, v, f, law), ax=ax)
    lo, hi = mesh.get_clim()
    assert lo == -hi > -1.0  # symmetric colour scale; the true law leaves noise only
