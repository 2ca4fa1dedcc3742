"""1 g versus orbit (structure.earthorbit) and the boom figures (structure.plots.boom)."""

import json
import math

import numpy as np
import pytest
from closeness import MODES_REL, STATICS_CLOSED_REL
from matplotlib.figure import Figure

from joints.laws.surface import Surface
from joints.laws.terms import Coulomb, Cubic, Deadband, Linear
from joints.linearize.reference import EarthSpace
from structure.boom import Boom, Link
from structure.earthorbit import earth_orbit
from structure.plots.boom import (
    plot_link_properties,
    plot_mode_comparison,
    plot_mode_shapes,
    plot_responses,
    plot_static_deflection,
)


def _boom(**kw) -> Boom:
    laws = [Surface((Linear(k=8e3, c=2.0), Cubic(k3=4.5e9))),
            Surface((Linear(k=2e4, c=1.0),)),
            Surface((Linear(k=8e3, c=1.0), Coulomb(fc=4.0))),
            Surface((Linear(k=8e3, c=1.0), Coulomb(fc=2.0), Deadband(gap=1e-3, k=2e5, c=20.0)))]
    kinds = ["joint", "linear", "joint", "joint"]
    return Boom((1.0, 0.5, 0.8, 0.6), tuple(Link(s, kind=k) for s, k in zip(laws, kinds, strict=True)),
                **({"base": "free", "base_mass": 50.0, "g": 9.81} | kw))


def test_single_cubic_joint_closed_form():
    k, k3, m, g = 8e3, 4.5e9, 2.0, 9.81
    eo = earth_orbit(Boom((m,), (Link(Surface((Linear(k=k), Cubic(k3=k3)))),), g=g))
    (e,), (o,) = eo.earth_links, eo.orbit_links
    assert k * e.x0 + k3 * e.x0**3 == pytest.approx(m * g, rel=STATICS_CLOSED_REL)
    assert e.k == pytest.approx(k + 3 * k3 * e.x0**2, rel=1e-12) and o.k == k and o.x0 == 0.0
    (d,) = eo.link_differences()
    assert d["dk"] == pytest.approx(o.k - e.k, rel=1e-15)
    assert d["dk_rel"] == pytest.approx((o.k - e.k) / e.k, rel=1e-15)
    ((me, mo, mac),) = eo.mode_pairs()
    assert me.frequency == pytest.approx(math.sqrt(e.k / m) / (2 * math.pi), rel=MODES_REL)
    assert mo.frequency == pytest.approx(math.sqrt(k / m) / (2 * math.pi), rel=MODES_REL)
    assert mac == pytest.approx(1.0)


def test_linear_boom_is_the_same_in_both_states():
    boom = Boom((1.0, 2.0), (Link(Surface((Linear(k=5e3, c=1.0),)), kind="linear"),
                             Link(Surface((Linear(k=3e3, c=2.0),)), kind="linear")), g=9.81)
    eo = earth_orbit(boom)
    for d in eo.link_differences():
        assert d["dk"] == 0.0 and d["dc"] == 0.0
    for d in eo.mode_differences():
        assert d["df"] == pytest.approx(0.0, abs=1e-12) and d["mac"] == pytest.approx(1.0)
    # the static deflection is not zero, only the slopes are the same
    assert eo.earth_links[1].x0 == pytest.approx(2.0 * 9.81 / 3e3, rel=1e-12)


def test_free_boom_comparison_contract_and_numbers():
    boom = _boom()
    eo = earth_orbit(boom)
    d = json.loads(json.dumps(eo.to_dict(), allow_nan=False))
    assert len(d["links"]) == 4 and set(d["links"][0]) == {"earth", "orbit"}
    assert {"x0", "k", "c"} <= set(d["links"][0]["earth"])
    assert [m["kind"] for m in d["modes"]["earth"]][0] == "rigid"
    for state in ("earth", "orbit"):
        f = [m["frequency"] for m in d["modes"][state]]
        assert f == sorted(f) and len(f) == 5
    # the cubic joint is stiffer in 1 g; the friction links are flagged (tangent at the step)
    assert d["links"][0]["earth"]["k"] > d["links"][0]["orbit"]["k"] == 8e3
    assert [lk["earth"]["kink"] for lk in d["links"]] == [False, False, True, True]
    # 1 g loads are the outboard weights
    loads = [lk["earth"]["load"] for lk in d["links"]]
    assert loads == pytest.approx(np.cumsum([0.6, 0.8, 0.5, 1.0])[::-1] * 9.81, rel=1e-14)
    assert "dk" in d["differences"]["links"][0] and "mac" in d["differences"]["modes"][1]
    text = eo.table()
    assert "1 g versus orbit" in text and "tangent at a kink" in text
    assert f"{eo.earth_links[0].k:.5g}" in text


def test_secant_comparison_and_joint_states():
    eo = earth_orbit(_boom(), amplitude=1e-3)
    assert eo.to_dict()["method"] == "secant"
    for lk in (*eo.earth_links, *eo.orbit_links):
        assert lk.method == "secant" and lk.amplitude == 1e-3 and lk.frequency > 0
        assert not lk.kink
    # Coulomb friction gives damping at a finite amplitude: c grows by ~4 fc / (pi A w)
    e3 = eo.earth_links[2]
    assert e3.c > 1.0 + 0.9 * 4 * 4.0 / (math.pi * 1e-3 * 2 * math.pi * e3.frequency)
    es = eo.joint_states(4)
    assert isinstance(es, EarthSpace)
    assert es.earth.state.load == pytest.approx(0.6 * 9.81, rel=1e-14)
    assert es.earth.secant is not None and es.space.state.load == 0.0
    with pytest.raises(ValueError, match="link must be within 1..4"):
        eo.joint_states(5)


def test_plots_return_labelled_artists():
    eo = earth_orbit(_boom())
    fig = Figure()
    axes = fig.subplots(1, 2)
    arts = plot_mode_comparison(eo, axes)
    assert arts and axes[0].get_ylabel() == "natural frequency [Hz]"
    assert len(axes[0].get_xticklabels()) == 4  # the flexible modes only
    axes = Figure().subplots(1, 2)
    assert plot_link_properties(eo, axes) and axes[0].get_ylabel() == "stiffness k [N/m]"
    ax = Figure().add_subplot()
    assert len(plot_mode_shapes(eo.orbit, ax, n_modes=2)) == 3 and "mode shape" in ax.get_ylabel()
    ax = Figure().add_subplot()
    assert plot_static_deflection(eo, ax) and ax.get_ylabel().endswith("[mm]")

    class Run:
        t = np.linspace(0.0, 1.0, 11)
        x = np.outer(np.sin(t), [1e-3, 2e-3, 3e-3, 4e-3])

    ax = Figure().add_subplot()
    lines = plot_responses({"earth": Run(), "orbit": Run()}, 4, ax)
    assert len(lines) == 2 and ax.get_xlabel() == "time t [s]" and "about t = 0" in ax.get_ylabel()
    np.testing.assert_allclose(lines[0].get_ydata(), 4.0 * np.sin(Run.t))
