"""The projected residual along a kink parameter from sorted sums equals the projection's.

:mod:`joints.identify.sortedsums` replaces a pass over the samples per trial value of a gap
or a ramp width by cumulative sums; the variable projection of :mod:`joints.identify.fit`
(one pass per value) is the reference.  Both compute the same residual sum of squares, in
different orders of summation, so they agree to rounding: tested within 1e-9 of the residual
sum of squares (the sums cancel to about 1e-12 of the target's own sum of squares; the
residual here is 1e-3..1e-1 of it).
"""

from __future__ import annotations

import numpy as np
import pytest

from joints.identify import sortedsums
from joints.identify.fit import _Design, _Nonlinear, _Projector
from joints.laws.terms import Coulomb, Cubic, Deadband, Linear, Stribeck


def _record(seed: int, n: int = 6000) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    t = np.arange(n) / 1000.0
    x = 2e-3 * np.sin(2 * np.pi * 3.1 * t) + 0.7e-3 * np.sin(2 * np.pi * 7.3 * t + 1.0)
    v = np.gradient(x, t)
    a = np.gradient(v, t)
    f = (9000.0 * x + 4.0 * v + 2.5 * np.clip(v / 0.01, -1, 1)
         + np.where(np.abs(x) > 1.5e-3, 4e4 * (x - np.sign(x) * 1.5e-3) + 30.0 * v, 0.0)
         + 0.3 * a + rng.normal(0.0, 0.05, n))
    return x, v, f, a


def _projector(terms: list, moving: list[tuple[int, str]], with_mass: bool,
               active: np.ndarray | None = None, seed: int = 1) -> tuple[_Projector, list]:
    x, v, f, a = _record(seed)
    nl = [_Nonlinear(i, p, float(getattr(terms[i], p)), 1.0, True) for i, p in moving]
    design = _Design(terms, nl, with_mass, active)
    return _Projector(design, x, v, f, a if with_mass else None, None), nl


CASES = {
    "deadband gap": ([Linear(), Deadband(gap=1e-3)], [(1, "gap")],
                     np.linspace(0.0, 2.8e-3, 23)),
    "coulomb ramp": ([Linear(), Cubic(), Coulomb(v_slip=0.01)], [(2, "v_slip")],
                     np.array([0.0, 1e-4, 0.002, 0.01, 0.03, 0.06, 0.2])),
    "stribeck ramp": ([Linear(), Stribeck(vs=0.02, v_slip=0.01)], [(1, "vs"), (1, "v_slip")],
                      np.array([0.0, 0.001, 0.008, 0.02, 0.05, 0.5])),
    "gap beside a ramp": ([Linear(), Coulomb(v_slip=0.01), Deadband(gap=1e-3)],
                          [(1, "v_slip"), (2, "gap")], np.linspace(2e-4, 2.5e-3, 9)),
}


@pytest.mark.parametrize("with_mass", [False, True])
@pytest.mark.parametrize("case", sorted(CASES))
def test_line_equals_projection(case: str, with_mass: bool) -> None:
    terms, moving, values = CASES[case]
    proj, nl = _projector(list(terms), moving, with_mass)
    i = len(nl) - 1                   # the kink parameter: the last one listed
    theta = np.array([q.start for q in nl])
    f = proj.line(theta, i)
    assert f is not None
    for val in values:
        th = theta.copy()
        th[i] = val
        ref = proj.rss(th)
        r = proj(th)
        assert ref == pytest.approx(float(r @ r), rel=1e-9)
        assert f(float(val)) == pytest.approx(ref, rel=1e-9, abs=1e-12 * proj.rr)
    # the stacked solve of many values at once (the scans') gives the one-by-one values
    one = np.array([f(float(val)) for val in values])
    np.testing.assert_allclose(f.many(values), one, rtol=1e-12, atol=1e-14 * proj.rr)


def test_inactive_column_and_unsupported() -> None:
    """A held column of the term (the contact damping) drops out of the line alike; a law
    without sorted sums (Stribeck's vs) and weighted fits get None (the projection stands)."""
    terms = [Linear(), Deadband(gap=1e-3)]
    active = np.array([True, True, True, False])        # k, c, deadband k; deadband c held
    proj, nl = _projector(terms, [(1, "gap")], False, active)
    f = proj.line(np.array([1e-3]), 0)
    assert f is not None
    for gap in (5e-4, 1.2e-3, 2e-3):
        assert f(gap) == pytest.approx(proj.rss(np.array([gap])), rel=1e-9)
    np.testing.assert_allclose(f.many([5e-4, 1.2e-3, 2e-3]),
                               [f(5e-4), f(1.2e-3), f(2e-3)], rtol=1e-12)
    proj2, _ = _projector([Linear(), Stribeck(vs=0.02, v_slip=0.01)],
                          [(1, "vs"), (1, "v_slip")], False)
    assert proj2.line(np.array([0.02, 0.01]), 0) is None
    assert not sortedsums.supports(Stribeck(), "vs")
    assert sortedsums.supports(Coulomb(), "v_slip") and sortedsums.supports(Deadband(), "gap")


def test_unsorted_samples_are_gathered() -> None:
    """The line sorts samples it is given out of order (the deadband's descending |x|)."""
    terms = [Linear(), Deadband(gap=1e-3)]
    x, v, f, _ = _record(3)
    perm = np.random.default_rng(0).permutation(x.size)
    nl = [_Nonlinear(1, "gap", 1e-3, 1.0, True)]
    p1 = _Projector(_Design(terms, nl, False), x, v, f, None, None)
    p2 = _Projector(_Design(terms, nl, False), x[perm], v[perm], f[perm], None, None)
    f1, f2 = p1.line(np.array([1e-3]), 0), p2.line(np.array([1e-3]), 0)
    assert f1 is not None and f2 is not None
    for gap in (3e-4, 1.1e-3, 1.9e-3):
        assert f1(gap) == pytest.approx(f2(gap), rel=1e-9)


def test_stacked_solve_drops_what_the_single_solve_drops() -> None:
    """A singular Gram matrix in the stack (two equal columns) is solved as the single
    pseudo-inverse solves it, and the regular ones beside it are untouched."""
    from joints.identify.fit import _pinv_solve
    rng = np.random.default_rng(2)
    A = rng.normal(size=(50, 3))
    sing = np.column_stack([A[:, 0], A[:, 0], A[:, 2]])
    Gs = np.stack([A.T @ A, sing.T @ sing, np.zeros((3, 3))])
    y = rng.normal(size=50)
    bs = np.stack([A.T @ y, sing.T @ y, np.zeros(3)])
    z = sortedsums.pinv_solve_many(Gs, bs)
    for k in range(2):
        np.testing.assert_allclose(z[k], _pinv_solve(Gs[k], bs[k]), rtol=1e-10, atol=1e-12)
    assert np.all(z[2] == 0.0)
