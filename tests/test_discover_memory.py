"""The kind of memory discover names from how a residual's loop changes across the record."""

import numpy as np
import pytest

from joints.errors import InputError
from joints.identify.memory import LAW_KIND, maxwell_state, play
from structure.discover.memory import KIND_CYCLES, memory_kind

T = np.arange(0.0, 8.0, 1e-3)
RNG = np.random.default_rng(7)


def ramped(f=15.0, amp=3e-3, ramp=4.0):
    """A ramped sine of displacement [m]: the loop is seen at every amplitude up to ``amp``."""
    return amp * np.sin(np.pi * T / ramp) ** 2 * np.sin(2 * np.pi * f * T)


def broadband(seed=3):
    """A band-limited random displacement [m] (1-40 Hz): the loop is seen at many frequencies."""
    from scipy.signal import butter, sosfiltfilt

    w = np.random.default_rng(seed).normal(size=T.size)
    sos = butter(4, [1.0, 40.0], btype="band", fs=1000.0, output="sos")
    x = sosfiltfilt(sos, w)
    return 3e-3 * x / np.std(x)


def states(x):
    return x, np.gradient(x, T)


def test_a_jenkins_loop_is_rate_independent_hysteresis():
    x, v = states(ramped())
    r = 1.5e4 * play(x, 4.0 / 1.5e4) + RNG.normal(0.0, 0.05, T.size)
    mk = memory_kind(T, x, v, r)
    assert mk.kind == "hysteresis", mk.explanation
    # the fitted laws of that kind, and only of it
    assert "jenkins" in mk.laws and "maxwell" not in mk.laws
    assert all(LAW_KIND[lw] == "hysteresis" for lw in mk.laws)
    # the play operators predict the windows they were not fitted on, Maxwell states do not
    assert mk.shares["hysteresis"] > 0.9 > 0.5 > mk.shares["relaxation"]
    # windows of KIND_CYCLES carrier cycles: 15 Hz over 8 s
    assert len(mk.loops) == round(15.0 * T[-1] / KIND_CYCLES)
    amps = [lp.amplitude for lp in mk.loops]
    assert max(amps) > 3.0 * min(amps), "the windows see the loop at different amplitudes"
    assert "rate-independent" in mk.explanation


def test_a_maxwell_loop_is_rate_dependent_relaxation():
    x, v = states(broadband())
    r = 3000.0 * maxwell_state(T, x, 20.0 / 3000.0) + RNG.normal(0.0, 0.05, T.size)
    mk = memory_kind(T, x, v, r)
    assert mk.kind == "relaxation", mk.explanation
    assert mk.laws == ("maxwell",)
    # wide play operators act much like springs, so they hold some of a linear loop; the
    # Maxwell states hold nearly all of it
    assert mk.shares["relaxation"] > 0.9
    assert mk.shares["relaxation"] > mk.shares["hysteresis"] + 0.2
    assert "rate-dependent" in mk.explanation


def test_a_linear_or_noise_residual_names_no_kind():
    x, v = states(ramped())
    # a spring-and-damper error of the model plus noise: a linear fit holds it, no family
    # predicts anything beyond it
    r = 300.0 * x + 2.0 * v + RNG.normal(0.0, 0.2, T.size)
    mk = memory_kind(T, x, v, r)
    assert mk.kind == "none" and mk.laws == ()
    assert max(mk.shares.values()) < 0.05
    assert "not determined" in mk.explanation
    assert mk.to_dict()["kind"] == "none"


def test_bad_input_is_named():
    x, v = states(ramped())
    with pytest.raises(InputError, match="windows"):
        memory_kind(T, x, v, x, windows=1)
    with pytest.raises(InputError, match="one length"):
        memory_kind(T, x, v[:-1], x)
    with pytest.raises(InputError, match="too few"):
        memory_kind(T[:100], x[:100], v[:100], x[:100], windows=4)
    bad = x.copy()
    bad[5] = np.nan
    with pytest.raises(InputError, match="finite"):
        memory_kind(T, x, v, bad)
