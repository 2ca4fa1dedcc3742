"""Linearized M, K, C (structure.linear) and modes (structure.modes) against exact answers."""

import math

import numpy as np
import pytest
import scipy.linalg
from closeness import MODES_REL, MODES_SHAPE_ABS, SECANT_MODE_REL

from joints.errors import InputError
from joints.laws.surface import Surface
from joints.laws.terms import Coulomb, Cubic, Deadband, Linear
from structure.boom import Boom, Link
from structure.linear import assemble, linearize, link_linearization
from structure.modes import boom_modes, eigenmodes
from structure.statics import equilibrium


def _direct_eigenvalues(M, K, C):
    """The quadratic eigenproblem as the generalized pencil (A - s B) z = 0, solved directly."""
    n = M.shape[0]
    A = np.block([[np.zeros((n, n)), np.eye(n)], [-K, -C]])
    B = np.block([[np.eye(n), np.zeros((n, n))], [np.zeros((n, n)), M]])
    return scipy.linalg.eigvals(A, B)


def test_modes_against_direct_eigen_solution(rng):
    # a non-proportionally damped 4-DOF system with a hand-built, full K and C
    M = np.diag([2.0, 1.0, 0.5, 1.5])
    L = rng.normal(size=(4, 4))
    K = L @ L.T * 1e3 + np.eye(4) * 500.0
    D = rng.normal(size=(4, 4))
    C = D @ D.T * 0.5
    modes = eigenmodes(M, K, C)
    s = _direct_eigenvalues(M, K, C)
    s = np.sort_complex(s[s.imag > 0])
    got = np.sort_complex(np.array([m.eigenvalue for m in modes]))
    np.testing.assert_allclose(got, s, rtol=MODES_REL)
    for m in modes:
        assert m.frequency == pytest.approx(abs(m.eigenvalue) / (2 * math.pi), rel=MODES_REL)
        assert m.damping_ratio == pytest.approx(-m.eigenvalue.real / abs(m.eigenvalue), rel=MODES_REL)
        # the complex shape solves the quadratic eigenproblem
        r = (m.eigenvalue**2 * M + m.eigenvalue * C + K) @ m.shape_complex
        assert np.max(np.abs(r)) <= 1e-9 * np.max(np.abs(K))
    assert [m.frequency for m in modes] == sorted(m.frequency for m in modes)


def test_two_dof_chain_closed_form():
    m1, m2, k1, k2 = 2.0, 0.5, 8e3, 3e3
    alpha, beta = 0.4, 2e-4  # proportional damping C = alpha M + beta K
    M, K, _ = assemble([m1, m2], [k1, k2], [0.0, 0.0])
    C = alpha * M + beta * K
    # det(K - w^2 M) = 0: m1 m2 w^4 - (m1 k2 + m2 (k1 + k2)) w^2 + k1 k2 = 0
    a, b, c = m1 * m2, -(m1 * k2 + m2 * (k1 + k2)), k1 * k2
    root = math.sqrt(b * b - 4 * a * c)
    w2 = np.array([(-b - root) / (2 * a), (-b + root) / (2 * a)])
    w = np.sqrt(w2)
    modes = eigenmodes(M, K, C)
    np.testing.assert_allclose([m.frequency for m in modes], w / (2 * math.pi), rtol=MODES_REL)
    np.testing.assert_allclose([m.damping_ratio for m in modes], alpha / (2 * w) + beta * w / 2,
                               rtol=MODES_REL)
    for m, wr in zip(modes, w, strict=True):
        ratio = (k1 + k2 - m1 * wr**2) / k2  # x2 / x1 from the first row
        shape = np.array([1.0, ratio])
        shape = shape / shape[np.argmax(np.abs(shape))]  # largest component +1
        np.testing.assert_allclose(m.shape, shape, atol=MODES_SHAPE_ABS)


def test_free_base_rigid_mode_and_free_free_frequency():
    m0, m1, k = 50.0, 2.0, 1e4
    boom = Boom((m1,), (Link(Surface((Linear(k=k, c=0.0),))),), base="free", base_mass=m0)
    res = boom_modes(boom, "orbit")
    assert [m.kind for m in res.modes] == ["rigid", "flexible"]
    assert res.modes[0].frequency == 0.0 and res.modes[0].shape.tolist() == [1.0, 1.0]
    w = math.sqrt(k * (m0 + m1) / (m0 * m1))
    assert res.modes[1].frequency == pytest.approx(w / (2 * math.pi), rel=MODES_REL)
    # the flexible shape keeps the centre of mass still: m0 x0 + m1 x1 = 0
    assert res.modes[1].shape == pytest.approx([-m1 / m0, 1.0], abs=MODES_SHAPE_ABS)
    assert res.dofs == ("x[0]", "x[1]")


def test_boom_modes_equal_hand_assembled_matrices():
    m = [1.2, 0.8, 0.6]
    k = [9e3, 6e3, 4e3]
    c = [3.0, 1.0, 2.0]
    boom = Boom(tuple(m), tuple(Link(Surface((Linear(k=kj, c=cj),)), kind="linear")
                                for kj, cj in zip(k, c, strict=True)))
    lin = linearize(boom, equilibrium(boom))
    K = np.array([[k[0] + k[1], -k[1], 0], [-k[1], k[1] + k[2], -k[2]], [0, -k[2], k[2]]])
    C = np.array([[c[0] + c[1], -c[1], 0], [-c[1], c[1] + c[2], -c[2]], [0, -c[2], c[2]]])
    np.testing.assert_array_equal(lin.K, K)
    np.testing.assert_array_equal(lin.C, C)
    np.testing.assert_array_equal(lin.M, np.diag(m))
    got = np.array([md.eigenvalue for md in boom_modes(boom, "earth").modes])
    s = _direct_eigenvalues(np.diag(m), K, C)
    np.testing.assert_allclose(np.sort_complex(got), np.sort_complex(s[s.imag > 0]), rtol=MODES_REL)


def test_tangent_follows_the_1g_state():
    # a hardening joint is stiffer in 1 g, where gravity has stretched it, than in orbit
    k, k3, m, g = 2e3, 4.5e9, 1.5, 9.81
    boom = Boom((m,), (Link(Surface((Linear(k=k), Cubic(k3=k3)))),), g=g)
    earth, orbit = boom_modes(boom, "earth"), boom_modes(boom, "orbit")
    d0 = earth.equilibrium.links[0].x0
    assert k * d0 + k3 * d0**3 == pytest.approx(m * g, rel=1e-12)
    assert earth.modes[0].frequency == pytest.approx(math.sqrt((k + 3 * k3 * d0**2) / m) / (2 * math.pi),
                                                     rel=MODES_REL)
    assert orbit.modes[0].frequency == pytest.approx(math.sqrt(k / m) / (2 * math.pi), rel=MODES_REL)


def test_overdamped_and_mechanism_modes():
    # critical damping ratio 2 on one DOF: two real roots, one overdamped mode
    k, m = 100.0, 1.0
    c = 2 * 2.0 * math.sqrt(k * m)
    (mode,) = eigenmodes(np.eye(1), np.array([[k]]), np.array([[c]]))
    assert mode.kind == "overdamped"
    assert mode.frequency == pytest.approx(math.sqrt(k / m) / (2 * math.pi), rel=MODES_REL)
    assert mode.damping_ratio == pytest.approx(2.0, rel=MODES_REL)
    # a link with no tangent stiffness (inside a deadband) is a zero-frequency mechanism
    boom = Boom((1.0, 1.0), (Link(Surface((Linear(k=1e4),))), Link(Surface((Deadband(gap=1e-3, k=1e5),)))))
    kinds = [md.kind for md in boom_modes(boom, "orbit").modes]
    assert kinds == ["mechanism", "flexible"]
    with pytest.raises(InputError, match="positive definite"):
        eigenmodes(np.zeros((1, 1)), np.eye(1), np.eye(1))


def test_link_linearization_tangent_and_secant():
    law = Surface((Linear(k=8e3, c=2.0), Cubic(k3=3e9)))
    k, c, kink, lin = link_linearization(law, 1e-3)
    assert (k, c, kink) == (8e3 + 3 * 3e9 * 1e-6, 2.0, False) and lin.kind == "tangent"
    a, f = 2e-3, 7.0
    k, c, kink, lin = link_linearization(law, 0.0, "secant", a, f)
    assert k == pytest.approx(8e3 + 0.75 * 3e9 * a**2, rel=SECANT_MODE_REL) and not kink
    assert c == pytest.approx(2.0, rel=SECANT_MODE_REL)
    # at an ideal Coulomb step the tangent has no df/dv: the boom takes the slope beside it
    k, c, kink, lin = link_linearization(Surface((Linear(k=8e3, c=2.0), Coulomb(fc=3.0))), 0.0)
    assert (k, c, kink) == (8e3, 2.0, True) and not lin.differentiable
    with pytest.raises(InputError, match="method must be"):
        link_linearization(law, 0.0, "chord")


def test_secant_mode_of_friction_joint_closed_form():
    # one mass on a spring with Coulomb friction: k_eq = k, c_eq = 4 fc / (pi a w), so at the
    # fixed point w = sqrt(k / m) and zeta = c_eq / (2 m w) = 2 fc / (pi a k)
    m, k, fc, a = 2.0, 8e3, 3.0, 1e-3
    boom = Boom((m,), (Link(Surface((Linear(k=k), Coulomb(fc=fc)))),))
    res = boom_modes(boom, "orbit", amplitude=a)
    (mode,) = res.modes
    assert res.converged == (True,)
    assert mode.frequency == pytest.approx(math.sqrt(k / m) / (2 * math.pi), rel=SECANT_MODE_REL)
    assert mode.damping_ratio == pytest.approx(2 * fc / (math.pi * a * k), rel=SECANT_MODE_REL)
    assert res.linearizations[0].method == "secant"
    # the tangent at v = 0 sits on the friction's kink: flagged, and it sees no friction at all
    tan = boom_modes(boom, "orbit")
    assert tan.linearizations[0].kinks.tolist() == [True]
    assert tan.modes[0].damping_ratio == 0.0


def test_secant_modes_of_a_linear_boom_are_its_tangent_modes():
    boom = Boom((1.0, 0.5), (Link(Surface((Linear(k=9e3, c=2.0),))), Link(Surface((Linear(k=4e3, c=1.0),)))),
                base="free", base_mass=20.0)
    tan = boom_modes(boom, "orbit")
    sec = boom_modes(boom, "orbit", amplitude=1e-3)
    for a, b in zip(tan.modes, sec.modes, strict=True):
        assert a.kind == b.kind
        assert b.frequency == pytest.approx(a.frequency, rel=SECANT_MODE_REL, abs=1e-12)
        assert b.damping_ratio == pytest.approx(a.damping_ratio, rel=SECANT_MODE_REL, abs=1e-12)
    assert all(sec.converged)
