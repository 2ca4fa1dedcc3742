"""Covariance in the joint file, and its propagation to the boom (delta method, Monte Carlo)."""

import functools
import json
import math

import numpy as np
import pytest

from joints.errors import InputError
from joints.identify.pipeline import identify
from joints.io.jointfile import Joint, ParameterCovariance, load_joint, save_joint
from joints.io.record import Record
from joints.laws.surface import Surface
from joints.laws.terms import Coulomb, Cubic, Linear
from structure.boom import Boom, Link
from structure.boomfile import load_boom
from structure.uncertainty import boom_parameters, delta_method, monte_carlo, with_parameters
from structure.uncertainty.draws import draw
from structure.uncertainty.outputs import earth_orbit_outputs, modal_outputs, response_outputs


def _record(seed: int = 0, n: int = 4000) -> Record:
    rng = np.random.default_rng(seed)
    t = np.arange(n) * 1e-3
    x = 2e-3 * np.sin(np.pi * t / 4) * np.sin(2 * np.pi * (5 + 3 * t) * t)
    v = np.gradient(x, t)
    a = np.gradient(v, t)
    f = 2.0 * a + 9000.0 * x + 3.0 * v + 4e8 * x**3 + rng.normal(0.0, 0.1, n)
    return Record(t, f, x, v, a)


def test_identify_writes_the_fit_covariance_with_the_test_mass(tmp_path):
    ident = identify(_record(), terms=["linear", "cubic"], drift=False, grid=10)
    cov = ident.joint.covariance
    assert cov.names == ("0.linear.k", "0.linear.c", "1.cubic.k3", "test_mass")
    # the same matrix as the fit's (symmetrised), so its diagonal gives the stored std
    np.testing.assert_allclose(cov.matrix, ident.fit.cov, rtol=1e-12, atol=0)
    np.testing.assert_allclose(cov.std[:3], [ident.joint.surface.terms[0].std["k"],
                                             ident.joint.surface.terms[0].std["c"],
                                             ident.joint.surface.terms[1].std["k3"]], rtol=1e-12)
    assert cov.std[3] == pytest.approx(ident.joint.test_mass.std, rel=1e-12)
    save_joint(ident.joint, tmp_path / "j.json")
    d = json.loads((tmp_path / "j.json").read_text())
    assert set(d["surface"]) == {"terms", "valid_range", "covariance"}
    back = load_joint(tmp_path / "j.json")
    assert back.covariance.names == cov.names
    assert np.array_equal(back.covariance.matrix, cov.matrix)  # exact round trip


def test_old_joint_files_without_covariance_still_load_and_write_unchanged(tmp_path):
    d = {"format": "forcestate/joint", "version": 1,
         "surface": {"terms": [{"type": "linear", "k": 9000.0, "c": 2.0, "std": {"k": 30.0}}]}}
    (tmp_path / "old.json").write_text(json.dumps(d))
    j = load_joint(tmp_path / "old.json")
    assert j.covariance is None
    save_joint(j, tmp_path / "again.json")
    assert json.loads((tmp_path / "again.json").read_text()) == d


@pytest.mark.parametrize("cov, msg", [
    ({"names": ["0.linear.k"], "matrix": [[1.0, 0.0]]}, "matrix must be 1 x 1"),
    ({"names": ["0.linear.k", "0.linear.c"], "matrix": [[1.0, 0.5], [0.4, 1.0]]}, "symmetric"),
    ({"names": ["0.linear.k"], "matrix": [[-1.0]]}, "must be >= 0"),
    ({"names": ["1.linear.k"], "matrix": [[1.0]]}, "not a parameter of the surface"),
    ({"names": ["0.cubic.k3"], "matrix": [[1.0]]}, "not a parameter of the surface"),
    ({"names": "0.linear.k", "matrix": [[1.0]]}, "names must be a list"),
])
def test_bad_covariance_is_an_input_error_naming_the_file(tmp_path, cov, msg):
    d = {"format": "forcestate/joint", "version": 1,
         "surface": {"terms": [{"type": "linear", "k": 9000.0, "c": 2.0}], "covariance": cov}}
    (tmp_path / "bad.json").write_text(json.dumps(d))
    with pytest.raises(InputError, match=msg) as exc:
        load_joint(tmp_path / "bad.json")
    assert "bad.json: surface.covariance" in str(exc.value)


def test_draws_are_seeded_and_reproduce_a_correlated_covariance():
    cov = np.array([[4.0, -1.9, 0.0], [-1.9, 1.0, 0.0], [0.0, 0.0, 0.0]])  # singular
    a = draw([1.0, 2.0, 3.0], cov, 40000, seed=7)
    b = draw([1.0, 2.0, 3.0], cov, 40000, seed=np.random.default_rng(7))
    assert np.array_equal(a, b)
    np.testing.assert_allclose(np.cov(a.T), cov, atol=0.06)
    assert np.all(a[:, 2] == 3.0)
    with pytest.raises(InputError, match="not positive semi-definite"):
        draw([0.0, 0.0], [[1.0, 2.0], [2.0, 1.0]], 10, seed=1)


def _sdof(k=1000.0, sk=10.0, m=1.0):
    law = Surface((Linear(k=k, c=0.5, std={"k": sk}),))
    return Boom((m,), (Link(law),))


def test_delta_method_of_an_sdof_frequency_matches_the_closed_form():
    # f = sqrt(k/m) / 2 pi, so sd(f) / f = sd(k) / (2 k) to first order
    p = delta_method(modal_outputs, _sdof())
    f = math.sqrt(1000.0) / (2 * math.pi)
    assert float(p.nominal["mode[1].frequency"]) == pytest.approx(f, rel=1e-12)
    assert float(p.std["mode[1].frequency"]) == pytest.approx(f * 10.0 / 2000.0, rel=1e-4)
    lo, hi = p.interval("mode[1].frequency")
    assert hi - lo == pytest.approx(2 * 1.6448536 * f * 0.005, rel=1e-4)
    assert p.jacobian.shape == (2, 1)


def test_monte_carlo_agrees_with_the_delta_method_and_is_seeded():
    b = _sdof()
    mc = monte_carlo(modal_outputs, b, 400, seed=11)
    mc2 = monte_carlo(modal_outputs, b, 400, seed=11)
    assert mc.to_dict() == mc2.to_dict()
    f = math.sqrt(1000.0) / (2 * math.pi)
    # 400 draws: the sample std is within ~4 x 3.5 % of the truth
    assert float(mc.std["mode[1].frequency"]) == pytest.approx(f * 0.005, rel=0.15)
    assert float(mc.mean["mode[1].frequency"]) == pytest.approx(f, rel=5 * 0.005 / 20)
    d = mc.to_dict()["outputs"]["mode[1].frequency"]
    assert d["q05"] < d["q50"] < d["q95"]


def test_parameters_of_a_boom_from_files_are_correlated_within_a_joint(tmp_path):
    law = Surface((Linear(k=9000.0, c=0.0), Cubic(k3=4e8)))
    joint = Joint(surface=law, covariance=ParameterCovariance(
        ("0.linear.k", "1.cubic.k3", "test_mass"),
        np.array([[100.0, -3e6, 0.0], [-3e6, 1e12, 0.0], [0.0, 0.0, 1e-6]])))
    save_joint(joint, tmp_path / "j.json")
    (tmp_path / "boom.toml").write_text(
        '[boom]\nbase = "fixed"\n[[boom.node]]\nmass = 1.0\njoint = "j.json"\n'
        '[[boom.node]]\nmass = 1.0\nterms = [{type = "linear", k = 5000.0, c = 1.0, '
        'std = {k = 50.0}}, {type = "coulomb", fc = 1.0, v_slip = 0.01}]\n[gravity]\ng = 9.81\n')
    boom = load_boom(tmp_path / "boom.toml")
    p = boom_parameters(boom)
    assert p.names == ("link[1].linear.k", "link[1].cubic.k3", "link[2].linear.k")
    np.testing.assert_array_equal(p.cov[:2, :2], [[100.0, -3e6], [-3e6, 1e12]])
    assert p.cov[2, 2] == 2500.0 and p.cov[0, 2] == 0.0
    b2 = with_parameters(boom, p, p.values + [1.0, 2.0, -3.0])
    assert b2.links[0].law.terms[0].k == 9001.0 and b2.links[1].law.terms[0].k == 4997.0
    assert b2.links[1].law.terms[1] == Coulomb(fc=1.0, v_slip=0.01)


def test_earth_orbit_delta_and_monte_carlo_agree_on_a_cubic_boom():
    law = Surface((Linear(k=8000.0, c=1.0, std={"k": 40.0}), Cubic(k3=4.5e9, std={"k3": 5e7})))
    boom = Boom((2.0, 1.0), (Link(law), Link(Surface((Linear(k=3e4, c=2.0),)), kind="linear")),
                g=9.81)
    fn = functools.partial(earth_orbit_outputs, n_modes=2)
    d = delta_method(fn, boom)
    mc = monte_carlo(fn, boom, 300, seed=5)
    for k in ("earth.mode[1].frequency", "orbit.mode[1].frequency", "link[1].earth.k"):
        # 300 draws: sample std within ~ 4 x 4 % of the linear propagation
        assert float(mc.std[k]) == pytest.approx(float(d.std[k]), rel=0.2), k
    # orbit link 1 stiffness is k itself: its std is the std of k exactly
    assert float(d.std["link[1].orbit.k"]) == pytest.approx(40.0, rel=1e-6)


def test_response_outputs_and_a_failing_draw_is_recorded_not_raised():
    from structure.simulate.integrate import simulate
    from structure.simulate.loads import Impulse

    b = _sdof()
    r = simulate(b, Impulse(node=1, area=0.01, t0=0.0, width=0.002), 0.2, output_interval=1e-3)
    out = response_outputs(r, series=True)
    assert out["x[1].peak"] == pytest.approx(np.max(np.abs(r.x[:, 0] - r.x[0, 0])))
    assert out["x[1](t)"].shape == r.t.shape

    def flaky(boom):
        if boom.links[0].law.terms[0].k > 1000.0:
            raise InputError("too stiff")
        return modal_outputs(boom)

    mc = monte_carlo(flaky, b, 200, seed=2)
    assert 60 < len(mc.failures) < 140 and mc.failures[0] == "InputError: too stiff"
