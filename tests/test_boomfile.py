"""The boom TOML reader (structure.boomfile) and the packed arrays of the C core (structure.simulate.pack)."""

import json

import numpy as np
import pytest

from joints.errors import InputError
from joints.io.jointfile import Joint, save_joint
from joints.laws.surface import Surface
from joints.laws.table import Table
from joints.laws.terms import Constant, Coulomb, Cubic, Deadband, Linear, QuadraticDamping
from structure.boom import Boom, Link
from structure.boomfile import boom_to_toml, load_boom, save_boom
from structure.simulate.pack import NPARAM, PackedBoom, link_forces, pack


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
    # deadband params in the header's order: gap, k, c (then unused slots: FS_NPARAM is the
    # most parameters any registered law has)
    assert p.term_param.reshape(-1, NPARAM)[6].tolist()[:3] == [2e-3, 5e5, 40.0]
    assert not np.any(p.term_param.reshape(-1, NPARAM)[6, 3:])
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


# -- the boom TOML ---------------------------------------------------------------------------

GOOD = """
[boom]
base = "free"
base_mass = 120.0

[[boom.node]]
mass = 1.2
joint = "j/cubic.json"

[[boom.node]]
mass = 0.8
joint = "j/both.json"
law = "table"

[[boom.node]]
mass = 0.8
terms = [{type = "linear", k = 8000.0, c = 2.0}, {type = "coulomb", fc = 3.0}]

[[boom.node]]
mass = 0.5
k = 2.0e4
c = 1.5

[gravity]
g = 9.81
offload = 0.5
"""


@pytest.fixture
def boom_dir(tmp_path):
    (tmp_path / "j").mkdir()
    save_joint(Joint(surface=Surface((Linear(k=5e3, c=1.0), Cubic(k3=3e9)))),
               tmp_path / "j" / "cubic.json")
    save_joint(Joint(surface=Surface((Linear(k=1.0),)), table=_table("clamp")),
               tmp_path / "j" / "both.json")
    (tmp_path / "boom.toml").write_text(GOOD)
    return tmp_path


def test_load_good_boom(boom_dir):
    b = load_boom(boom_dir / "boom.toml")
    assert b.masses == (1.2, 0.8, 0.8, 0.5)
    assert (b.base, b.base_mass, b.g, b.offload) == ("free", 120.0, 9.81, 0.5)
    assert b.g_eff == pytest.approx(4.905, rel=1e-15)
    assert [lk.kind for lk in b.links] == ["joint", "joint", "joint", "linear"]
    assert b.links[0].law.types() == ["linear", "cubic"]
    assert isinstance(b.links[1].law, Table)  # law = "table" picks the table over the surface
    assert b.links[2].source == "inline" and b.links[2].law.types() == ["linear", "coulomb"]
    assert float(b.links[3].law.force(1e-3, 0.1)) == pytest.approx(20.15, rel=1e-14)


def test_save_load_round_trip(boom_dir, tmp_path):
    b = load_boom(boom_dir / "boom.toml")
    save_boom(b, boom_dir / "copy.toml")
    c = load_boom(boom_dir / "copy.toml")
    assert c.masses == b.masses and c.base_mass == b.base_mass and c.offload == b.offload
    x = np.linspace(-0.02, 0.02, 11)
    for lb, lc in zip(b.links, c.links, strict=True):
        assert lb.kind == lc.kind and type(lb.law) is type(lc.law)
        np.testing.assert_array_equal(lb.law.force(x, 0.3 * x), lc.law.force(x, 0.3 * x))
    assert boom_to_toml(c, boom_dir) == boom_to_toml(b, boom_dir)


def _with(text: str, old: str, new: str) -> str:
    assert old in text
    return text.replace(old, new, 1)


@pytest.mark.parametrize(("old", "new", "message"), [
    ("mass = 0.5\n", "", "node 4: missing 'mass'"),
    ("k = 2.0e4", "k = -5", "node 4: k must be >= 0, got -5"),
    ("c = 1.5", "c = -0.5", "node 4: c must be >= 0, got -0.5"),
    ('joint = "j/cubic.json"', 'joint = "j/x.json"', "node 1: joint file 'j/x.json' does not load:"),
    ('mass = 1.2\n', 'mass = 1.2\nk = 3.0\n',
     "node 1: give only one of 'joint', 'terms', 'k'; got joint and k"),
    ("mass = 0.5\n", "mass = 0.5\nstiffness = 3\n", "node 4: unknown key(s) ['stiffness']"),
    ("base_mass = 120.0\n", "", "[boom]: a free base needs 'base_mass'"),
    ('base = "free"', 'base = "floating"', "base must be \"fixed\" or \"free\", got 'floating'"),
    ("g = 9.81\n", "", "[gravity]: missing 'g'"),
    ("offload = 0.5", "offload = 1.5", "offload must be within 0..1, got 1.5"),
    ("mass = 1.2", "mass = 0", "node 1: mass must be > 0 kg, got 0"),
    ("mass = 1.2", 'mass = "heavy"', "node 1: mass must be a number, got 'heavy'"),
    ('law = "table"', 'law = "spline"', "node 2: law must be 'surface' or 'table', got 'spline'"),
    ('{type = "coulomb", fc = 3.0}', '{type = "coulomb", fc = -3.0}', "node 3: terms[1]:"),
    ('{type = "coulomb", fc = 3.0}', '{type = "magic"}', "unknown term type 'magic'"),
    ("k = 2.0e4\n", "", "node 4: 'c' given without 'k'"),
    ("[gravity]", "[gravity]\ng_vector = 3\n[other]", "unknown key(s) ['other']"),
    ("[[boom.node]]\nmass = 1.2\njoint", "[[boom.node]]\nmass = 1.2\nlaw = \"table\"\njoint",
     "node 1: joint file 'j/cubic.json' has no table"),
])
def test_bad_boom_files_name_the_entry(boom_dir, old, new, message):
    (boom_dir / "bad.toml").write_text(_with(GOOD, old, new))
    with pytest.raises(InputError) as err:
        load_boom(boom_dir / "bad.toml")
    assert message in str(err.value)
    assert str(err.value).startswith(str(boom_dir / "bad.toml"))


def test_missing_and_malformed_files(tmp_path):
    with pytest.raises(InputError, match="boom file does not exist"):
        load_boom(tmp_path / "none.toml")
    (tmp_path / "b.toml").write_text("[boom\nbase = 1")
    with pytest.raises(InputError, match="not valid TOML"):
        load_boom(tmp_path / "b.toml")
    (tmp_path / "c.toml").write_text('[boom]\nbase = "fixed"\n[gravity]\ng = 0.0\n')
    with pytest.raises(InputError, match="at least one"):
        load_boom(tmp_path / "c.toml")
