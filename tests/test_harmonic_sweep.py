"""The sweep's ``frf`` analysis adapter against the harmonic-balance package it calls."""

import numpy as np
import pytest

from joints.errors import InputError
from joints.laws.surface import Surface
from joints.laws.terms import Cubic, Linear
from structure.boom import Boom, Link
from structure.harmonic import continuation as cont
from structure.harmonic import solve
from structure.sweep import frf


def chain() -> Boom:
    return Boom((1.0, 0.5), (Link(Surface((Linear(k=1.0e4, c=4.0), Cubic(k3=5.0e8)))),
                             Link(Surface((Linear(k=2.0e4, c=1.0),)))))


def test_adapter_gives_the_peak_of_the_package_curve():
    opts = {"force": 1.0, "band": [8.0, 40.0], "node": 1, "harmonics": 3, "points": 40}
    out = frf.frf_outputs(chain(), opts)
    pb = solve.problem(chain(), "orbit", 1, 3)
    br = cont.frequency_response(pb, 1.0, 8.0, 40.0, points=40, stability_method=None)
    amp = br.amplitude()
    assert sorted(out) == ["x[1].peak_amplitude", "x[1].peak_frequency",
                           "x[2].peak_amplitude", "x[2].peak_frequency"]
    for i in range(2):
        k = int(np.argmax(amp[:, i]))
        assert out[f"x[{i + 1}].peak_amplitude"] == amp[k, i]
        assert out[f"x[{i + 1}].peak_frequency"] == br.frequency[k]
    # the driven node's peak is near the first tangent mode, above it (a hardening cubic)
    f1 = float(np.sort(np.sqrt(np.linalg.eigvals(pb.K_lin / pb.m[:, None]).real))[0]) / (2 * np.pi)
    assert f1 < out["x[1].peak_frequency"] < 1.5 * f1


def test_adapter_defaults_and_bad_options():
    # default node (the tip), default harmonics (5); the curve's peaks are positive
    out = frf.frf_outputs(chain(), {"force": 0.5, "band": [8.0, 40.0], "points": 30})
    assert out["x[2].peak_amplitude"] > 0 and 8.0 <= out["x[2].peak_frequency"] <= 40.0
    with pytest.raises(InputError, match="force"):
        frf.check({"band": [1.0, 2.0]}, "sweep.analysis")
    with pytest.raises(InputError, match="band"):
        frf.check({"force": 1.0, "band": [2.0, 1.0]}, "sweep.analysis")
    with pytest.raises(InputError, match="node 5 does not exist"):
        frf.frf_outputs(chain(), {"force": 1.0, "band": [8.0, 40.0], "node": 5})
