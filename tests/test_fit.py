"""Surface fitting: exact recovery, honest standard errors, known biases, errors."""

import numpy as np
import pytest

from joints.errors import InputError, NumericalError
from joints.identify.fit import fit_map, fit_surface, resolve_terms
from joints.identify.fsmap import force_state_map
from joints.laws.surface import Surface
from joints.laws.terms import Constant, Coulomb, Cubic, Deadband, Linear, QuadraticDamping
from tests.closeness import (
    FIT_EIV_REL,
    FIT_EXACT_REL,
    FIT_HESSIAN_REL,
    FIT_SIGMAS,
    FIT_STD_RATIO,
)

FS = 2000.0


def motion(duration=10.0, f_drive=5.0, amp=3e-3, seed=0):
    """Ramped sine (the paper's spiral) plus a little broadband motion, sampled at FS."""
    rng = np.random.default_rng(seed)
    t = np.arange(0.0, duration, 1.0 / FS)
    w = 2 * np.pi * f_drive
    env = np.sin(np.pi * t / duration)
    ph = rng.uniform(0, 2 * np.pi)
    x = amp * env * np.sin(w * t + ph)
    v = amp * (env * w * np.cos(w * t + ph) + np.pi / duration * np.cos(np.pi * t / duration)
               * np.sin(w * t + ph))
    return t, x, v


def value(fit, name):
    return fit.params[name][0]


def sigma(fit, name):
    return fit.params[name][1]


@pytest.mark.parametrize("law", [
    Surface((Linear(k=9500.0, c=3.0),)),
    Surface((Linear(k=9500.0, c=3.0), Cubic(k3=4.5e8))),
    Surface((Linear(k=9500.0, c=3.0), QuadraticDamping(c2=20.0), Constant(f0=-1.5))),
])
def test_linear_parameters_are_exact_without_noise(law):
    _, x, v = motion()
    fit = fit_surface(x, v, law.force(x, v), law.types())
    for got, want in zip(fit.surface.terms, law.terms, strict=True):
        for p in want.LINEAR:
            assert getattr(got, p) == pytest.approx(getattr(want, p), rel=FIT_EXACT_REL)
    assert fit.success and fit.r2 == pytest.approx(1.0, abs=1e-12)
    assert fit.surface.valid == ((x.min(), x.max()), (v.min(), v.max()))


@pytest.mark.parametrize("law, nonlinear", [
    (Surface((Linear(k=9500.0, c=3.0), Coulomb(fc=5.0, v_slip=0.02))), {"coulomb.v_slip": 0.02}),
    (Surface((Linear(k=9500.0), Deadband(gap=1.2e-3, k=4e4, c=15.0))), {"deadband.gap": 1.2e-3}),
    (Surface((Linear(k=9500.0, c=2.0), Coulomb(fc=4.0, v_slip=0.03),
              Deadband(gap=1.5e-3, k=3e4, c=10.0))),
     {"coulomb.v_slip": 0.03, "deadband.gap": 1.5e-3}),
])
def test_nonlinear_parameters_are_found_from_the_data(law, nonlinear):
    # the terms are given by type only: the gap and slip width are scanned for, then refined
    _, x, v = motion()
    fit = fit_surface(x, v, law.force(x, v), law.types())
    for name, want in nonlinear.items():
        assert value(fit, name) == pytest.approx(want, rel=1e-6)
    assert fit.rms < 1e-6 * np.std(law.force(x, v))
    assert fit.nfev > 0


def test_noisy_fit_is_within_its_standard_errors():
    _, x, v = motion(seed=4)
    law = Surface((Linear(k=9500.0, c=3.0), Coulomb(fc=5.0, v_slip=0.02)))
    f = law.force(x, v)
    f = f + np.random.default_rng(4).normal(0.0, 0.01 * f.std(), f.size)
    fit = fit_surface(x, v, f, ["linear", "coulomb"])
    for name, want in {"linear.k": 9500.0, "linear.c": 3.0, "coulomb.fc": 5.0,
                       "coulomb.v_slip": 0.02}.items():
        assert abs(value(fit, name) - want) < FIT_SIGMAS * sigma(fit, name), name
    # the standard errors are attached to the terms
    assert fit.surface.terms[0].std["k"] == sigma(fit, "linear.k") > 0
    assert set(fit.surface.terms[1].std) == {"fc", "v_slip"}


@pytest.mark.parametrize("correlated", [False, True])
def test_standard_errors_match_the_scatter_over_seeds(correlated):
    # white noise: Gauss-Newton is right; noise low-passed over ~20 samples: it would be
    # ~4x too small, the time-block estimate must catch that
    law = Surface((Linear(k=9500.0, c=3.0), Cubic(k3=2e8)))
    ests, stds = [], []
    for seed in range(40):
        _, x, v = motion(duration=5.0, seed=seed)
        rng = np.random.default_rng(100 + seed)
        e = rng.normal(0.0, 1.0, x.size)
        if correlated:
            e = np.convolve(e, np.ones(20) / np.sqrt(20), mode="same")
        fit = fit_surface(x, v, law.force(x, v) + e, law.types())
        ests.append([value(fit, n) for n in ("linear.k", "linear.c", "cubic.k3")])
        stds.append([sigma(fit, n) for n in ("linear.k", "linear.c", "cubic.k3")])
        assert fit.std_method == "blocks"
    scatter = np.std(ests, axis=0, ddof=1)
    reported = np.sqrt(np.mean(np.square(stds), axis=0))
    ratio = reported / scatter
    assert np.all((ratio > 1 / FIT_STD_RATIO) & (ratio < FIT_STD_RATIO)), ratio


def test_mass_is_estimated_with_the_joint():
    t, x, v = motion(duration=10.0, f_drive=9.0)
    a = np.gradient(v, t)
    law = Surface((Linear(k=9500.0, c=3.0), Coulomb(fc=2.0, v_slip=0.01)))
    force = 2.0 * a + law.force(x, v)
    fit = fit_surface(x, v, force, ["linear", "coulomb"], a=a)
    assert fit.mass.value == pytest.approx(2.0, rel=1e-6)
    assert value(fit, "linear.k") == pytest.approx(9500.0, rel=1e-6)
    assert "mass" in fit.names
    np.testing.assert_allclose(fit.predict(x, v, a), force, atol=1e-6)
    with pytest.raises(InputError, match="'a'"):
        fit.predict(x, v)


def test_chunking_does_not_change_the_answer():
    _, x, v = motion()
    f = Surface((Linear(k=9500.0, c=3.0), Cubic(k3=2e8))).force(x, v)
    f = f + np.random.default_rng(0).normal(0, 0.1, f.size)
    a = fit_surface(x, v, f, ["linear", "cubic"])
    b = fit_surface(x, v, f, ["linear", "cubic"], chunk=997)
    np.testing.assert_allclose(a.values, b.values, rtol=1e-10)
    np.testing.assert_allclose(a.cov, b.cov, rtol=1e-8)


def test_errors_in_variables_attenuate_the_stiffness_as_predicted():
    # noise on the regressor x (not on the force) shrinks k by 1 / (1 + s^2 / var(x))
    rng = np.random.default_rng(7)
    x = rng.normal(0.0, 1e-3, 400_000)
    v = rng.normal(0.0, 0.1, x.size)
    f = 9500.0 * x + 3.0 * v
    s = 0.2e-3  # 20 % noise makes the bias measurable; at 0.5 % it is 2.5e-5
    fit = fit_surface(x + rng.normal(0.0, s, x.size), v, f, ["linear"])
    predicted = 9500.0 / (1.0 + (s / 1e-3) ** 2)
    assert value(fit, "linear.k") == pytest.approx(predicted, rel=FIT_EIV_REL)
    assert value(fit, "linear.k") < 9500.0 * 0.97


def test_a_late_displacement_channel_shows_up_as_damping():
    # x measured tau late: f = k x(t) = k x_m(t + tau) ~ k x_m + k tau v, so c gains k tau
    t, x, v = motion(duration=10.0)
    tau = 5.0 / FS
    x_late = np.interp(t - tau, t, x)
    v_late = np.interp(t - tau, t, v)
    fit = fit_surface(x_late[20:], v_late[20:], 9500.0 * x[20:] + 3.0 * v[20:], ["linear"])
    assert value(fit, "linear.c") == pytest.approx(3.0 + 9500.0 * tau, rel=0.02)


def test_fit_to_cell_means_is_the_papers_way():
    _, x, v = motion(duration=20.0)
    law = Surface((Linear(k=9500.0, c=3.0),))
    m = force_state_map(x, v, law.force(x, v))
    fit = fit_map(m, ["linear"])
    # a plane is averaged exactly, but the mean state of a cell is not its centre: the
    # estimate is off by about the within-cell offset, a few percent at most
    assert value(fit, "linear.k") == pytest.approx(9500.0, rel=0.05)
    assert fit.method == "cells" and fit.n == int(m.valid.sum())
    assert fit.surface.valid == (m.x_range, m.v_range)


def test_a_negative_friction_level_is_held_at_zero():
    _, x, v = motion()
    f = 9500.0 * x + 3.0 * v - 0.5 * np.sign(v)
    fit = fit_surface(x, v, f, ["linear", "coulomb"])
    assert fit.surface.terms[1].fc == 0.0
    assert "held at 0" in fit.message and "coulomb.fc" not in fit.names


def test_fixed_nonlinear_parameters_stay_put():
    _, x, v = motion()
    f = Surface((Linear(k=9500.0), Coulomb(fc=5.0, v_slip=0.02))).force(x, v)
    fit = fit_surface(x, v, f, [Linear(), Coulomb(v_slip=0.05)], fixed=["v_slip"])
    assert fit.surface.terms[1].v_slip == 0.05 and "coulomb.v_slip" not in fit.names
    with pytest.raises(InputError, match="not nonlinear"):
        fit_surface(x, v, f, ["linear"], fixed=["gap"])


def test_collinear_and_unexcited_terms_are_numerical_errors():
    _, x, v = motion()
    f = 9500.0 * x
    with pytest.raises(NumericalError, match="collinear"):
        fit_surface(x, v, f, ["linear", "linear"])
    with pytest.raises(NumericalError, match="zero"):
        fit_surface(x, v, f, [Linear(), Deadband(gap=1.0)], fixed=["gap"])


@pytest.mark.parametrize("args, match", [
    ({"terms": ["linear", "spring"]}, "unknown term 'spring'"),
    ({"terms": []}, "at least one term"),
    ({"x": np.array([0.0, np.nan, 1.0])}, "'x' has a non-finite value nan at sample 1"),
    ({"f": np.array([0.0, 1.0])}, "'f' must be 1-D with the length"),
])
def test_bad_input_names_the_problem(args, match):
    kw = {"x": np.array([0.0, 0.5, 1.0]), "v": np.array([1.0, -1.0, 0.5]),
          "f": np.array([0.0, 1.0, 2.0]), "terms": ["linear"]}
    kw.update(args)
    with pytest.raises(InputError, match=match):
        fit_surface(kw["x"], kw["v"], kw["f"], kw["terms"])


def test_term_specs():
    ts, given = resolve_terms(["linear", Coulomb(fc=1.0, v_slip=0.1), Cubic])
    assert [t.type for t in ts] == ["linear", "coulomb", "cubic"]
    assert given == [False, True, False]


def test_summary_is_json_ready():
    import json

    _, x, v = motion()
    fit = fit_surface(x, v, 9500.0 * x + np.sin(x * 1e4), ["linear"])
    d = json.loads(json.dumps(fit.to_dict()))
    assert d["terms"][0]["type"] == "linear" and "std" in d["terms"][0]
    assert set(d["quality"]) >= {"rms", "r2", "n", "cond", "success", "message"}


def test_a_mass_collinear_with_the_stiffness_is_flagged():
    # at one drive frequency a = -w^2 x: the mass and k separate only through the envelope
    t, x, v = motion(f_drive=5.0)
    a = np.gradient(v, t)
    fit = fit_surface(x, v, 2.0 * a + 9500.0 * x, ["linear"], a=a)
    assert "collinear" in fit.message and fit.success
    # a broadband motion separates them
    rng = np.random.default_rng(2)
    xb, vb, ab = rng.normal(0, 1e-3, 5000), rng.normal(0, 0.1, 5000), rng.normal(0, 10, 5000)
    fit = fit_surface(xb, vb, 2.0 * ab + 9500.0 * xb, ["linear"], a=ab)
    assert "collinear" not in fit.message and fit.mass.value == pytest.approx(2.0)


def _filtered_deadband_record(seed, n=900, fs=2000.0, oversample=8):
    """A bumper joint seen through a 4-pole Bessel filter at 800 Hz (the same on x, v and f)
    plus 0.5 % noise: the filter rounds the contact corners by more than the noise, so the
    sharp law is only approximately in the fitted family near the gap."""
    from scipy.signal import bessel, lfilter

    rng = np.random.default_rng(seed)
    t = np.arange(n * oversample) / (fs * oversample)
    amp = 3e-3 * (0.2 + 0.8 * t / t[-1])
    x = amp * np.sin(2 * np.pi * 20.0 * t)
    v = np.gradient(x, t)
    f = Surface((Linear(k=1e4, c=1.0), Deadband(gap=1e-3, k=5e4, c=20.0))).force(x, v)
    b, a = bessel(4, 800.0 / (fs * oversample / 2), norm="mag")
    chans = [lfilter(b, a, s)[::oversample] for s in (x, v, f)]
    chans = [c + rng.normal(0.0, 0.005 * np.std(c), c.size) for c in chans]
    return chans, (0.005 * np.std(chans[0]), 0.005 * np.std(chans[1]))


def test_the_covariance_uses_the_full_hessian_at_the_optimum():
    # Known answer: a sandwich over independent samples, s^2 H^-1 (J^T J) H^-1, where H is the
    # Hessian of half the residual sum of squares over all parameters (linear and the gap),
    # computed here independently by differencing the model's Jacobian.  Gauss-Newton
    # (H = J^T J) would miss the residual's weight on the curvature in the gap.
    from joints.identify.fit import smoothed_basis

    (x, v, f), noise = _filtered_deadband_record(3)
    fit = fit_surface(x, v, f, ["linear", "deadband"], noise=noise)
    assert fit.std_method == "iid"  # 900 samples: too few for the time blocks
    assert fit.names == ("linear.k", "linear.c", "deadband.k", "deadband.c", "deadband.gap")
    p0 = fit.values.copy()

    def model(p):
        lin = Linear(k=p[0], c=p[1])
        db = Deadband(gap=p[4], k=p[2], c=p[3])
        return lin.force(x, v) + smoothed_basis(db, x, v, *noise) @ np.array([p[2], p[3]])

    h = 1e-2 * fit.std

    def jac(p):
        cols = []
        for k in range(p.size):
            e = np.zeros(p.size)
            e[k] = h[k]
            cols.append((model(p + e) - model(p - e)) / (2 * h[k]))
        return np.stack(cols, axis=1)

    r = f - model(p0)
    J = jac(p0)
    step = np.diag(h)
    curv = np.array([r @ (jac(p0 + step[k]) - jac(p0 - step[k])) / (2 * h[k])
                     for k in range(p0.size)])
    H = J.T @ J - 0.5 * (curv + curv.T)
    s2 = r @ r / (x.size - p0.size)
    Hi = np.linalg.inv(H)
    want = s2 * Hi @ (J.T @ J) @ Hi
    gauss_newton = s2 * np.linalg.inv(J.T @ J)
    np.testing.assert_allclose(np.sqrt(np.diag(fit.cov)), np.sqrt(np.diag(want)),
                               rtol=FIT_HESSIAN_REL)
    # and the correction matters here: the gap's standard error is well above Gauss-Newton's
    assert np.sqrt(want[4, 4] / gauss_newton[4, 4]) > 1.2


@pytest.mark.parametrize("n, method", [(900, "iid"), (1742, "blocks"), (4000, "blocks")])
def test_a_short_record_gets_as_many_time_blocks_as_it_holds(n, method):
    # 20 blocks of 100 samples need 2000; a record just short of that still has 17 blocks of
    # 102 samples (the time-block estimate is kept from 10 blocks up), not none
    t = np.arange(n) / FS
    x = 2e-3 * np.sin(2 * np.pi * 7.0 * t)
    v = 2e-3 * 2 * np.pi * 7.0 * np.cos(2 * np.pi * 7.0 * t)
    e = np.convolve(np.random.default_rng(n).normal(0.0, 1.0, n), np.ones(20) / 20, mode="same")
    fit = fit_surface(x, v, 9500.0 * x + 3.0 * v + e, ["linear"])
    assert fit.std_method == method


def test_values_only_fit_gives_the_same_values():
    # uncertainty=False (model selection's call) skips the block scores and the full Hessian,
    # not the search: the same values, rms and R^2, with iid Gauss-Newton standard errors
    t, x, v = motion(duration=5.0, seed=3)
    law = Surface((Linear(k=9500.0, c=3.0), Coulomb(fc=2.0, v_slip=0.01)))
    f = law.force(x, v) + np.random.default_rng(4).normal(0.0, 0.05, x.size)
    full = fit_surface(x, v, f, ["linear", "coulomb"])
    quick = fit_surface(x, v, f, ["linear", "coulomb"], uncertainty=False)
    np.testing.assert_allclose(quick.values, full.values, rtol=1e-9)
    assert quick.rms == pytest.approx(full.rms, rel=1e-9)
    assert quick.r2 == pytest.approx(full.r2, rel=1e-9)
    assert full.std_method == "blocks" and quick.std_method == "iid"
    assert np.all(np.isfinite(np.diag(quick.cov))) and np.all(np.diag(quick.cov) > 0)


def test_a_looser_polish_gain_stops_sooner_and_stays_close():
    # polish_gain ends the LM polish when its first two trial steps gain less than that
    # share of the residual sum of squares.  On a noisy record the scans and the 1-D search
    # on every sample already end at the bottom: polish_gain=0 runs LM on to its own
    # tolerances for nothing (measured: 11 evaluations against 6, identical values), so the
    # loose gain must give the same fit (1e-9: rounding) for fewer evaluations
    t, x, v = motion(duration=5.0, seed=5)
    law = Surface((Linear(k=9500.0, c=3.0), Coulomb(fc=2.0, v_slip=0.01)))
    f = law.force(x, v) + np.random.default_rng(6).normal(0.0, 0.05, x.size)
    tight = fit_surface(x, v, f, ["linear", "coulomb"], polish_gain=0.0)
    loose = fit_surface(x, v, f, ["linear", "coulomb"], polish_gain=0.5)
    assert loose.nfev < tight.nfev
    assert loose.rms == pytest.approx(tight.rms, rel=1e-9)
    np.testing.assert_allclose(loose.values, tight.values, rtol=1e-9)


@pytest.mark.parametrize("bad", [-1e-3, 1.0, float("nan"), "1e-4"])
def test_a_bad_polish_gain_is_refused_by_name(bad):
    t, x, v = motion(duration=1.0, seed=1)
    with pytest.raises(InputError, match="polish_gain"):
        fit_surface(x, v, 9500.0 * x, ["linear", "coulomb"], polish_gain=bad)
