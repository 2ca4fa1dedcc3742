"""Hysteresis loops about the 1 g and orbit states, and the dashpot as one Maxwell law."""

from __future__ import annotations

import math

import numpy as np
import pytest

from cases.paper.dashpot import fit_maxwell
from joints.errors import InputError
from joints.laws.memory import Jenkins, Maxwell, jenkins_secant
from joints.laws.surface import Surface
from joints.laws.terms import Cubic, Linear
from joints.linearize.hysteresis import earth_space_loops

#: the cycle integration steps across the slip onsets (the slider's rate switches inside a
#: step), so it converges to first order in the steps per cycle: c_eq of a Jenkins loop just
#: above slip was measured 7.9e-3 / 3.9e-3 / 2.0e-3 low at 400 / 800 / 1600 steps and k_eq
#: 2.0e-3 / 1.0e-3 / 0.5e-3 high; at 800 steps asserted at 5e-3
LOOP_REL = 5e-3
LOOP_STEPS = 800


def test_jenkins_loops_match_closed_form_in_both_states() -> None:
    # a linear flexure with a Jenkins slider: the slider's periodic loop is the same about any
    # state, so orbit and 1 g give the closed-form describing function plus the flexure's k
    k_flex, k, fs, f = 2000.0, 3000.0, 3.0, 5.0
    law = Surface((Linear(k=k_flex), Jenkins(k=k, fs=fs)))
    amps = [0.5e-3, 2e-3, 6e-3]          # below, just above and well above slip (1 mm)
    h = earth_space_loops(law, preload=10.0, amplitudes=amps, frequency=f, steps=LOOP_STEPS)
    assert h.reference["earth"].load == pytest.approx(10.0, rel=1e-9)
    assert h.reference["earth"].x0 > 0 and h.reference["space"].x0 == 0.0
    w = 2 * math.pi * f
    for name in ("space", "earth"):
        for lp in h.states[name]:
            ke, ce = jenkins_secant(k, fs, lp.amplitude, w)
            assert lp.k_eq == pytest.approx(k_flex + ke, rel=LOOP_REL)
            assert lp.c_eq == pytest.approx(ce, rel=LOOP_REL, abs=1e-6 * k / w)
            assert lp.energy == pytest.approx(math.pi * ce * w * lp.amplitude**2,
                                              rel=LOOP_REL, abs=1e-9)
            # the loop closes: one period, first and last force equal
            assert lp.force[0] == pytest.approx(lp.force[-1], rel=1e-6, abs=1e-9)


def test_preloaded_cubic_is_stiffer_on_earth() -> None:
    law = Surface((Linear(k=2000.0), Cubic(k3=2e7), Jenkins(k=3000.0, fs=3.0)))
    h = earth_space_loops(law, 19.6, [3e-4, 3e-3], 5.0, steps=200)
    for s, e in zip(h.states["space"], h.states["earth"], strict=True):
        assert e.k_eq > s.k_eq                                    # tangent of the cubic
        assert e.c_eq == pytest.approx(s.c_eq, rel=1e-2, abs=1e-6)  # the slider's loop
    d = h.to_dict()
    assert set(d["states"]) == {"space", "earth"} and len(d["states"]["earth"]["loops"]) == 2


@pytest.mark.parametrize("bad", [[], [0.0], [-1e-3], [float("nan")]])
def test_bad_amplitudes_are_refused(bad: list[float]) -> None:
    law = Surface((Linear(k=2000.0), Jenkins(k=3000.0, fs=3.0)))
    with pytest.raises(InputError, match="amplitudes"):
        earth_space_loops(law, 1.0, bad, 5.0)


def test_memoryless_law_is_refused() -> None:
    with pytest.raises(InputError, match="no term with memory"):
        earth_space_loops(Surface((Linear(k=1.0),)), 1.0, [1e-3], 5.0)


def _points(k: float, c: float, freqs: tuple[float, ...], rel_noise: float, seed: int
            ) -> list[dict[str, float]]:
    rng = np.random.default_rng(seed)
    law = Maxwell(k=k, c=c)
    out = []
    for f in freqs:
        ke, ce = law.secant(1.0, 2 * math.pi * f)
        sk, sc = rel_noise * (ke + 100.0), rel_noise * ce
        out.append({"f": f, "k": ke + sk * rng.standard_normal(), "k_std": sk,
                    "c": ce + sc * rng.standard_normal(), "c_std": sc})
    return out


def test_maxwell_fit_recovers_the_law_exactly_without_noise() -> None:
    m = fit_maxwell(_points(3000.0, 6.0, (5.0, 20.0, 50.0), 0.0, 0))
    assert m["k"] == pytest.approx(3000.0, rel=1e-8)
    assert m["c"] == pytest.approx(6.0, rel=1e-8)
    assert m["dof"] == 4 and m["chi2_red"] == pytest.approx(0.0, abs=1e-10)


def test_maxwell_fit_errors_cover_the_scatter() -> None:
    # 200 noisy point sets: the reported std of k and c match the scatter of the estimates
    # (within 25 %: the std of a std from 200 samples is 5 %, plus the nonlinearity)
    fits = [fit_maxwell(_points(3000.0, 6.0, (5.0, 20.0, 50.0), 0.01, seed))
            for seed in range(200)]
    ks, cs = [m["k"] for m in fits], [m["c"] for m in fits]
    sk, sc = [m["k_std"] for m in fits], [m["c_std"] for m in fits]
    assert np.mean(sk) == pytest.approx(np.std(ks), rel=0.25)
    assert np.mean(sc) == pytest.approx(np.std(cs), rel=0.25)
    assert abs(np.mean(ks) / 3000.0 - 1) < 3 * np.std(ks) / 3000.0 / math.sqrt(200) + 1e-3


def test_planar_path_of_a_sine_gives_the_describing_function() -> None:
    from cases.paper.dashpot import PlanarPath

    # 200 cycles at 20 Hz from rest, fs 5 kHz: the start-up transient (the force starts at 0,
    # not on its loop) decays with tau = 2 ms and weighs about tau / T = 2e-4 of the 10 s
    # record (at 40 cycles k came out 1.0e-3 low, here 4.6e-4 high with the sampling);
    # asserted at 1e-3
    k, c, f, fs = 3000.0, 6.0, 20.0, 5000.0
    t = np.arange(0.0, 200 / f, 1 / fs)
    w = 2 * math.pi * f
    x, v = 1e-3 * np.sin(w * t), 1e-3 * w * np.cos(w * t)
    kp, cp = PlanarPath.of(t, x, v).plane(k, c)
    ke, ce = Maxwell(k=k, c=c).secant(1e-3, w)
    assert kp == pytest.approx(ke, rel=1e-3) and cp == pytest.approx(ce, rel=1e-3)
    # a path that also rings at 11 Hz: the plane blends the two frequencies' planes
    x2 = x + 0.5e-3 * np.sin(2 * math.pi * 11 * t)
    v2 = v + 0.5e-3 * 2 * math.pi * 11 * np.cos(2 * math.pi * 11 * t)
    _, c2 = PlanarPath.of(t, x2, v2).plane(k, c)
    _, c11 = Maxwell(k=k, c=c).secant(1e-3, 2 * math.pi * 11)
    assert ce < c2 < c11


def test_maxwell_fit_along_paths_recovers_the_law() -> None:
    from cases.paper.dashpot import PlanarPath

    k, c, fs = 3000.0, 6.0, 5000.0
    pts = []
    for f in (5.0, 20.0, 50.0):
        t = np.arange(0.0, 20 / f, 1 / fs)
        # each drive rings at 11 Hz too, so its plane is not the describing function at f
        x = 1e-3 * np.sin(2 * math.pi * f * t) + 0.3e-3 * np.sin(2 * math.pi * 11 * t)
        v = np.gradient(x, t)
        path = PlanarPath.of(t, x, v)
        kp, cp = path.plane(k, c)
        pts.append({"f": f, "k": kp, "k_std": 0.01 * (kp + 10), "c": cp, "c_std": 0.002 * cp,
                    "path": path})
    m = fit_maxwell(pts)
    assert m["k"] == pytest.approx(k, rel=1e-6) and m["c"] == pytest.approx(c, rel=1e-6)
    assert all(d["basis"] == "path" for d in m["drives"])
    with pytest.raises(InputError, match="uniform"):
        PlanarPath.of(np.r_[0.0, np.cumsum(np.full(20, 1e-3)) ** 1.5], np.zeros(21), np.zeros(21))
