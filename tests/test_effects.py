"""Candidate effects and residual maps on synthetic residuals built from joints.laws.terms."""

import math

import numpy as np
import pytest

from joints.effects.library import (
    LIBRARY,
    MaxwellElement,
    _maxwell_state,
    effect,
    fit_effect,
    rank_effects,
    refit_surface,
)
from joints.errors import InputError
from joints.identify.residual import residual_force, residual_map
from joints.laws.surface import Surface
from joints.laws.terms import (
    Constant,
    Coulomb,
    Cubic,
    Deadband,
    Linear,
    QuadraticDamping,
    QuadraticStiffness,
)
from tests.closeness import (
    EFFECT_CONTACT_C_REL,
    EFFECT_MAXWELL_REL,
    EFFECT_PARAM_REL,
    MAXWELL_EXACT_REL,
    RESIDUAL_NOISE_EXPLAINED_MAX,
)

BASE = Linear(k=9500.0, c=3.0)


def motion(n: int = 20001, duration: float = 10.0):
    """A ramped two-tone motion that fills the (x, v) plane (the paper's spiral)."""
    t = np.linspace(0.0, duration, n)
    x = (6e-3 * np.sin(2 * np.pi * 5 * t) * np.sin(np.pi * t / duration)
         + 1.5e-3 * np.sin(2 * np.pi * 13.7 * t))
    v = (6e-3 * 2 * np.pi * 5 * np.cos(2 * np.pi * 5 * t) * np.sin(np.pi * t / duration)
         + 6e-3 * np.pi / duration * np.sin(2 * np.pi * 5 * t) * np.cos(np.pi * t / duration)
         + 1.5e-3 * 2 * np.pi * 13.7 * np.cos(2 * np.pi * 13.7 * t))
    return t, x, v


def noisy(f, rng, rel=0.005):
    return f + rng.normal(0.0, rel * np.std(f), f.shape)


HIDDEN = [
    Coulomb(fc=5.0, v_slip=0.004),
    Cubic(k3=1.2e9),
    Deadband(gap=3e-3, k=6e4, c=4.0),
    QuadraticDamping(c2=60.0),
    QuadraticStiffness(k2=4e5),
    Constant(f0=3.0),
]


@pytest.mark.parametrize("hidden", HIDDEN, ids=lambda h: h.type)
def test_rank_names_the_hidden_effect_and_its_parameters(hidden, rng):
    t, x, v = motion()
    f = noisy(Surface((BASE, hidden)).force(x, v), rng)
    # the model lacks the effect and has a stiffness 5 % off: refitting must fix it alongside
    model = Surface((Linear(k=0.95 * BASE.k, c=BASE.c),))
    ranking = rank_effects(x, v, f, model, t=t)
    win = ranking.winner
    assert win is not None, ranking.table()
    assert win.effect.type == hidden.type, ranking.table()
    for name, true in hidden.params.items():
        tol = EFFECT_CONTACT_C_REL if (hidden.type, name) == ("deadband", "c") else EFFECT_PARAM_REL
        assert win.params[name] == pytest.approx(true, rel=tol), name
    assert win.refit["term0.k"] == pytest.approx(BASE.k, rel=EFFECT_PARAM_REL)
    new = refit_surface(model, win)
    assert new.types() == ["linear", hidden.type]
    assert new.terms[0].k == pytest.approx(BASE.k, rel=EFFECT_PARAM_REL)
    assert win.gain > 0.9


def test_rank_names_nothing_on_noise(rng):
    t, x, v = motion()
    f = noisy(BASE.force(x, v), rng)
    ranking = rank_effects(x, v, f, Surface((Linear(k=9000.0),)), t=t)
    assert ranking.winner is None, ranking.table()
    assert "nothing explains the residual better than noise" in ranking.message
    # the refitted baseline absorbs the wrong stiffness
    assert ranking.baseline_refit["term0.k"] == pytest.approx(BASE.k, rel=EFFECT_PARAM_REL)
    assert all(not c.earns_place for c in ranking.candidates)


def test_rank_estimates_the_mass_as_an_extra_column(rng):
    t, x, v = motion()
    a = np.gradient(v, t)
    m = 2.0
    F = m * a + Surface((BASE, Cubic(k3=1e9))).force(x, v)
    ranking = rank_effects(x, v, noisy(F, rng), Surface((BASE,)), t=t, columns={"mass": a})
    assert ranking.winner.effect.type == "cubic"
    assert ranking.winner.refit["mass"] == pytest.approx(m, rel=EFFECT_PARAM_REL)


def test_memory_effect_is_named_but_not_addable(rng):
    # a broadband velocity: the Maxwell element's force is not a function of (x, v)
    n = 40000
    t = np.arange(n) / 2000.0
    from scipy.signal import butter, sosfiltfilt

    v = sosfiltfilt(butter(4, 40.0, fs=2000.0, output="sos"), rng.normal(0.0, 0.05, n))
    x = np.cumsum(v) / 2000.0
    x -= np.mean(x)
    mx = MaxwellElement(k=3000.0, c=30.0)
    f = noisy(BASE.force(x, v) + mx.force(t, x), rng)
    ranking = rank_effects(x, v, f, Surface((BASE,)), t=t)
    win = ranking.winner
    assert win.effect.type == "maxwell" and not win.effect.addable, ranking.table()
    assert win.params["k"] == pytest.approx(mx.k, rel=EFFECT_MAXWELL_REL)
    assert win.params["c"] == pytest.approx(mx.c, rel=EFFECT_MAXWELL_REL)
    with pytest.raises(InputError, match="cannot be added"):
        refit_surface(Surface((BASE,)), win)


def test_maxwell_state_is_exact_for_a_constant_velocity():
    # x = V t from rest: z = V tau (1 - exp(-t / tau))
    t = np.linspace(0.0, 1.0, 1001)
    speed, tau = 2.0, 0.05
    z = _maxwell_state(t, 0.3 + speed * t, tau)
    exact = speed * tau * (1.0 - np.exp(-t / tau))
    assert np.max(np.abs(z - exact)) <= MAXWELL_EXACT_REL * np.max(np.abs(exact))


def test_maxwell_equivalent_stiffness_rises_with_frequency():
    # steady sine: k_eff = k (w tau)^2 / (1 + (w tau)^2), the paper's Table 2 trend
    mx = MaxwellElement(k=2000.0, c=20.0)
    for f_hz in (2.0, 20.0):
        w = 2 * np.pi * f_hz
        t = np.arange(0.0, 40 * mx.tau + 10 / f_hz, 1e-4)
        x = 1e-3 * np.sin(w * t)
        f = mx.force(t, x)
        last = t > t[-1] - 5 / f_hz
        k_eff = np.sum(f[last] * x[last]) / np.sum(x[last] ** 2)
        wt = w * mx.tau
        assert k_eff == pytest.approx(mx.k * wt ** 2 / (1 + wt ** 2), rel=1e-3)


def test_fit_effect_alone_to_a_residual():
    t, x, v = motion()
    c = fit_effect("quadratic_damping", x, v, 25.0 * v * np.abs(v), t=t)
    assert c.params["c2"] == pytest.approx(25.0, rel=1e-9)
    assert c.term == QuadraticDamping(c2=c.params["c2"])


def test_unphysical_fit_is_ranked_invalid(rng):
    # negative friction (the force falls with |v|): not a Coulomb term
    t, x, v = motion()
    f = noisy(BASE.force(x, v) - 4.0 * np.sign(v), rng)
    ranking = rank_effects(x, v, f, Surface((BASE,)), t=t, effects=["coulomb", "cubic"])
    coul = next(c for c in ranking.candidates if c.effect.type == "coulomb")
    assert not coul.valid and not coul.earns_place and coul.term is None
    assert "not physical" in coul.evidence
    assert ranking.candidates[-1] is coul


def test_library_lists_each_effect_with_a_signature():
    types = [e.type for e in LIBRARY]
    for need in ("coulomb", "cubic", "deadband", "quadratic_damping", "maxwell"):
        assert need in types
    assert all(e.signature for e in LIBRARY)
    assert effect("cubic").params == ("k3",)
    with pytest.raises(InputError, match="unknown effect"):
        effect("gremlin")


@pytest.mark.parametrize("kwargs, match", [
    ({"x": np.array([0.0, np.nan] * 20)}, "NaN"),
    ({"v": np.zeros(7)}, "samples"),
    ({"folds": 1}, "folds"),
    ({"min_gain": 1.5}, "min_gain"),
])
def test_rank_rejects_bad_input(kwargs, match):
    n = 40
    args = {"x": np.linspace(-1, 1, n), "v": np.cos(np.arange(n)), "force": np.ones(n)}
    args.update(kwargs)
    force = args.pop("force")
    x, v = args.pop("x"), args.pop("v")
    with pytest.raises(InputError, match=match):
        rank_effects(x, v, force, None, **args)


# -- residual maps -------------------------------------------------------------------------


def test_residual_map_of_a_missing_friction_step():
    t, x, v = motion()
    fc = 4.0
    f = Surface((BASE, Coulomb(fc=fc))).force(x, v)
    rm = residual_map(x, v, f, Surface((BASE,)), link=2)
    assert np.allclose(rm.residual, residual_force(x, v, f, Surface((BASE,))))
    assert rm.rms == pytest.approx(fc, rel=1e-12)
    # cells straddling v = 0 mix both signs; the rest carry +-fc exactly
    assert rm.explained > 0.9
    assert rm.link == 2 and rm.to_dict()["link"] == 2
    pos = rm.map.v[None, :] > rm.map.v_edges[1] - rm.map.v_edges[0]
    cells = rm.map.valid & np.broadcast_to(pos, rm.map.shape)
    assert np.allclose(rm.map.mean[cells], fc)


def test_residual_map_of_noise_explains_almost_nothing(rng):
    t, x, v = motion()
    f = BASE.force(x, v) + rng.normal(0.0, 2.0, x.size)
    rm = residual_map(x, v, f, BASE)
    assert rm.explained < RESIDUAL_NOISE_EXPLAINED_MAX
    assert rm.noise_rms == pytest.approx(2.0, rel=0.05)
    assert math.isclose(rm.rms, float(np.std(f - BASE.force(x, v))), rel_tol=0.01)


def test_residual_rejects_unequal_lengths():
    with pytest.raises(InputError, match="equal length"):
        residual_force(np.zeros(3), np.zeros(4), np.zeros(3), None)
