"""The boom TOML reader (structure.boomfile) and the packed arrays of the C core (structure.pack)."""

import json

import numpy as np
import pytest

from joints.surface import Surface
from joints.table import Table
from joints.terms import Constant, Coulomb, Cubic, Deadband, Linear, QuadraticDamping
from structure.boom import Boom, Link
from structure.pack import PackedBoom, link_forces, pack


def _table(extrapolation: str) -> Table:
    xc = np.linspace(-0.01, 0.01, 7)
    vc = np.linspace(-0.2, 0.2, 5)
    xx, vv = np.meshgrid(xc, vc, indexing="ij")
    f = 5e3 * xx + 1e8 * xx**3 + 20.0 * np.tanh(vv / 0.05)
    return Table.from_cells(xc, vc, f, extrapolation=extrapolation)


def _mixed_boom(base: str = "free") -> Boom:
    laws = [
        Surface((Linear(k=8e3, c=3.0), Cubic(k3=2e9))),
        Surface((Linear(k=1e4), Coulomb(fc=4.0, v_slip=0.02))),
        _table("clamp"),
        Surface((Linear(k=6e3, c=1.0), Coulomb(fc=3.0), Deadband(gap=2e-3, k=5e5, c=40.0))),
        Surface((QuadraticDamping(c2=7.0), Constant(f0=-1.5), Linear(k=2e3))),
        _table("linear"),
    ]
    links = tuple(Link(law) for law in laws)
    return Boom((1.0, 0.8, 0.6, 0.5, 0.4, 0.3), links, base=base,
                base_mass=50.0 if base == "free" else None, g=9.81, offload=0.25)


def test_packed_link_forces_equal_the_laws(rng):
    boom = _mixed_boom()
    p = pack(boom)
    # states inside and well outside the tables' ranges (clamp and linear extrapolation)
    d = rng.uniform(-0.03, 0.03, (400, boom.n_nodes))
    w = rng.uniform(-0.5, 0.5, (400, boom.n_nodes))
    w[:20] = 0.0  # the Coulomb step itself: sign(0) = 0 in both
    got = link_forces(p, d, w)
    want = np.column_stack([lk.law.force(d[:, j], w[:, j]) for j, lk in enumerate(boom.links)])
    np.testing.assert_allclose(got, want, rtol=1e-13, atol=1e-12)


def test_pack_layout_follows_boom_core_h():
    p = pack(_mixed_boom())
    assert (p.n_nodes, p.base_free, p.base_mass, p.n_dof, p.n_state) == (6, 1, 50.0, 7, 14)
    assert p.g_eff == pytest.approx(9.81 * 0.75, rel=1e-15)
    assert p.link_table.tolist() == [-1, -1, 0, -1, -1, 1]
    assert p.term_link.tolist() == [0, 0, 1, 1, 3, 3, 3, 4, 4, 4]
    assert p.term_type.tolist() == [1, 2, 1, 3, 1, 3, 4, 5, 6, 1]
    assert p.term_param.dtype == np.float64 and p.term_link.dtype == np.int32
    # deadband params in the header's order: gap, k, c
    assert p.term_param.reshape(-1, 3)[6].tolist() == [2e-3, 5e5, 40.0]
    t = p.tables[0]
    assert t.f.shape == (7 * 5,) and t.f[1 * 5 + 2] == _table("clamp").force_grid[1, 2]
    assert [p.tables[0].extrap, p.tables[1].extrap] == [0, 1]
    assert p.param_names()[:3] == ["link1.linear1.k", "link1.linear1.c", "link1.cubic1.k3"]
    assert len(p.param_names()) == 2 + 1 + 2 + 2 + 2 + 2 + 3 + 1 + 1 + 2


def test_pack_fixed_base_and_json_round_trip():
    p = pack(_mixed_boom("fixed"))
    assert (p.base_free, p.base_mass, p.n_dof) == (0, 0.0, 6)
    q = PackedBoom.from_dict(json.loads(json.dumps(p.to_dict(), allow_nan=False)))
    assert q.to_dict() == p.to_dict()


def test_packed_arrays_are_read_only():
    p = pack(_mixed_boom())
    with pytest.raises(ValueError):
        p.mass[0] = 2.0
