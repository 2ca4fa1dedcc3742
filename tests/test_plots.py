"""joints.plots.maps.quad_surface: faces of finite numbers only, holes where the map has no data."""

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from joints.plots.maps import quad_surface  # noqa: E402


def test_quad_surface_faces():
    X, Y = np.meshgrid(np.arange(5.0), np.arange(4.0), indexing="ij")
    Z = X + 10 * Y
    Z[2, 1] = np.nan            # one missing node: its 4 cells become triangles
    Z[4, 3] = np.nan            # a corner node: its one cell becomes a triangle
    fig = plt.figure()
    ax = fig.add_subplot(projection="3d")
    poly = quad_surface(ax, X, Y, Z, cmap="viridis")
    verts = np.asarray(poly._faces)
    assert verts.shape == (4 * 3, 4, 3)          # all 12 cells drawn, 5 of them as triangles
    assert np.isfinite(verts).all()
    tri = [f for f in verts if len({tuple(p) for p in f}) == 3]
    assert len(tri) == 5
    fig.canvas.draw()                             # projects without warnings (filterwarnings=error)
    plt.close(fig)


def test_quad_surface_keeps_holes():
    X, Y = np.meshgrid(np.arange(6.0), np.arange(6.0), indexing="ij")
    Z = np.ones_like(X)
    Z[2:4, 2:4] = np.nan        # four missing nodes: the cells touching two or more are holes
    fig = plt.figure()
    ax = fig.add_subplot(projection="3d")
    verts = np.asarray(quad_surface(ax, X, Y, Z, color="0.5")._faces)
    centres = verts[:, :, :2].mean(axis=1)
    assert not np.any(np.all(np.abs(centres - 2.5) < 0.6, axis=1))   # the centre cell is a hole
    assert len(verts) < 25
    plt.close(fig)
