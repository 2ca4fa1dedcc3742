"""Energy consistency check: passive laws pass, energy-pumping fits are caught and located."""

import json

import numpy as np
import pytest

from joints.errors import InputError
from joints.laws.passivity import check_energy
from joints.laws.surface import Surface
from joints.laws.table import Table
from joints.laws.terms import Coulomb, Cubic, Deadband, Linear, QuadraticDamping

RANGE = ((-3e-3, 3e-3), (-0.3, 0.3))
K = 8291.0


@pytest.mark.parametrize("terms", [
    (Linear(k=K, c=5.0),),
    (Linear(k=K), Cubic(k3=4.5e9)),                    # lossless: E = 0 must not be flagged
    (Linear(k=K), Coulomb(fc=5.0)),
    (Linear(k=K), Coulomb(fc=5.0, v_slip=0.05)),
    (Deadband(gap=1e-3, k=5e4, c=10.0), Coulomb(fc=2.0)),
    (Linear(k=K, c=1.0), QuadraticDamping(c2=3.0)),
], ids=lambda ts: "+".join(t.type for t in ts))
def test_passive_laws_pass(terms):
    chk = check_energy(Surface(terms, valid=RANGE))
    assert chk.ok and chk.warnings == () and chk.n_orbits == 100
    assert chk.min_energy_orbit.energy_per_cycle >= -1e-12


def test_negative_viscous_damping_is_caught_everywhere():
    chk = check_energy(Surface((Linear(k=K, c=-0.5),), valid=RANGE))
    assert not chk.ok
    (region,) = chk.negative_damping
    assert region.x == RANGE[0] and region.v == RANGE[1] and region.worst == pytest.approx(-0.5)
    assert len(chk.negative_energy) == chk.n_orbits
    assert any("pumps energy" in w and "[-0.003, 0.003] m" in w for w in chk.warnings)
    assert any("harmonic orbits gain energy" in w for w in chk.warnings)


def test_negative_damping_region_is_located():
    # c(v) = 2 - 2 * 20 |v| < 0 for |v| > 0.05 m/s: two regions, at high speed either way
    c, c2 = 2.0, -20.0
    chk = check_energy(Surface((Linear(k=K, c=c), QuadraticDamping(c2=c2)), valid=RANGE), n_grid=61)
    assert len(chk.negative_damping) == 2
    dv = (RANGE[1][1] - RANGE[1][0]) / 60
    lo, hi = sorted(chk.negative_damping, key=lambda g: g.v[0])
    assert hi.v[1] == RANGE[1][1] and 0.05 < hi.v[0] <= 0.05 + dv
    assert lo.v[0] == RANGE[1][0] and -0.05 - dv <= lo.v[1] < -0.05
    # orbits gain energy only when they are fast: E = pi w A^2 (c + 8 c2 A w / (3 pi)) < 0
    for o in chk.negative_energy:
        V = 2 * np.pi * o.frequency * o.amplitude
        assert c + 8 * c2 * V / (3 * np.pi) < 0
    slow_ok = [o for o in chk.negative_energy if 2 * np.pi * o.frequency * o.amplitude < 0.09]
    assert slow_ok == []


def _noisy_table(law, rng, sigma=0.3, n=25.0):
    xe, ve = np.linspace(*RANGE[0], 17), np.linspace(*RANGE[1], 17)
    xc, vc = (xe[1:] + xe[:-1]) / 2, (ve[1:] + ve[:-1]) / 2
    X, V = np.meshgrid(xc, vc, indexing="ij")
    mean = law.force(X, V) + rng.normal(0, sigma / np.sqrt(n), X.shape)
    return Table.from_cells(xc, vc, mean, count=np.full(X.shape, n), std=np.full(X.shape, sigma),
                            x_range=RANGE[0], v_range=RANGE[1])


def test_noisy_table_of_a_passive_law_passes_at_three_sigma(rng):
    t = _noisy_table(Surface((Linear(k=K, c=3.0), Cubic(k3=4.5e9))), rng)
    chk = check_energy(t)
    assert chk.ok, chk.warnings


def test_table_of_an_energy_pumping_law_is_caught(rng):
    t = _noisy_table(Surface((Linear(k=K, c=-3.0),)), rng)
    chk = check_energy(t)
    assert not chk.ok and chk.negative_damping and chk.negative_energy


def test_range_is_needed_and_checked():
    with pytest.raises(InputError, match="states no valid range"):
        check_energy(Surface((Linear(k=K, c=1.0),)))
    chk = check_energy(Surface((Linear(k=K, c=1.0),)), x_range=(-1e-3, 1e-3), v_range=(-0.1, 0.1))
    assert chk.ok and chk.x_range == (-1e-3, 1e-3)
    with pytest.raises(InputError, match="v_range must be finite with min < max"):
        check_energy(Surface((Linear(k=K),)), x_range=(-1e-3, 1e-3), v_range=(0.1, -0.1))


def test_result_is_json_ready():
    chk = check_energy(Surface((Linear(k=K, c=-0.5),), valid=RANGE))
    out = json.loads(json.dumps(chk.to_dict(), allow_nan=False))
    assert out["ok"] is False and out["negative_damping"][0]["worst"] == pytest.approx(-0.5)
