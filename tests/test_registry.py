"""The law registry: every registered law type, every implementation of it, on random states.

For each type in ``joints.laws.base.TERM_TYPES`` the Python law (force, slopes, basis, energy
split, potential, closed-form secant, step bounds) is checked against itself and against
every other place the law lives: the packed arrays (``structure.simulate.pack``), the rig's
scalar copy (``joints.rig.rk4``, where it has one), the C core through ctypes
(``fs_link_forces`` with the generated ``fs_laws.h``), its sign limits in C, and an FMU holding
one link of every type.  A law added to the registry is covered here without a new line.
"""

from __future__ import annotations

import math

import closeness as tol
import numpy as np
import pytest

from joints.errors import InputError
from joints.laws.base import TERM_TYPES, Term, by_code
from joints.laws.surface import Surface
from joints.linearize.linearization import secant
from structure.boom import Boom, Link
from structure.native import lawgen
from structure.simulate import compiled
from structure.simulate.pack import NPARAM, TERM_CODES, link_forces, pack

TYPES = sorted(TERM_TYPES)
X_SCALE, V_SCALE = 4e-3, 0.2   # [m], [m/s]: the states drawn below


def sample_term(cls: type[Term], rng: np.random.Generator) -> Term:
    """A term with random positive parameters of each parameter's physical scale (by its unit).

    Laws with memory get parameters whose hysteresis shows within the states drawn below:
    Iwan's microslip exponent in (-0.8, -0.2) (its physical range), Bouc-Wen's ``nu`` in
    [1, 2], ``gamma >= delta`` (admissible) and ``beta`` so that it saturates near 4 N.
    """
    scale = {"m": 0.3 * X_SCALE, "m/s": 0.3 * V_SCALE, "N/m": 5e3, "N s/m": 8.0, "N/m^3": 3e8,
             "N": 4.0, "N s^2/m^2": 20.0, "N/m^2": 3e5}
    vals = {}
    for p in cls.PARAMS:
        s = scale.get(cls.UNITS.get(p, ""), 1.0)
        vals[p] = s * rng.uniform(0.2, 1.0)
    if cls.type == "iwan":
        vals["chi"] = rng.uniform(-0.8, -0.2)
    if cls.type == "bouc_wen":
        vals["nu"] = rng.uniform(1.0, 2.0)
        vals["gamma"] = rng.uniform(0.5, 1.0)
        vals["delta"] = rng.uniform(-0.5, 1.0) * vals["gamma"]
        vals["beta"] = vals["alpha"] / ((vals["gamma"] + vals["delta"]) * 4.0 ** vals["nu"])
    return cls(**vals)


def sample_states(t: Term, rng: np.random.Generator, n: int) -> np.ndarray:
    """Internal states (n, N_STATES) a law can reach: on its loading curves within X_SCALE."""
    x = rng.uniform(-X_SCALE, X_SCALE, (n, 1))
    z = t.static_state(x[:, 0])
    # a share of the states away from the virgin curve: unloaded part of the way back
    back = rng.uniform(0.0, 1.0, (n, 1)) * t.static_state(np.full(n, X_SCALE / 4))
    return z - np.sign(x) * back


def states(rng: np.random.Generator, n: int = 400) -> tuple[np.ndarray, np.ndarray]:
    return rng.uniform(-X_SCALE, X_SCALE, n), rng.uniform(-V_SCALE, V_SCALE, n)


def away_from_kinks(t: Term, x: np.ndarray, v: np.ndarray, hx: float, hv: float) -> np.ndarray:
    xb, vb = t.breaks()
    ok = np.ones(x.shape, bool)
    for b in xb:
        ok &= np.abs(x - b) > 20 * hx
    for b in vb:
        ok &= np.abs(v - b) > 20 * hv
    return ok & (np.abs(v) > 20 * hv)


@pytest.fixture(params=TYPES)
def law(request) -> type[Term]:
    return TERM_TYPES[request.param]


def test_every_law_states_its_facts(law):
    assert law.PARAMS and set(law.LINEAR) <= set(law.PARAMS)
    assert set(law.UNITS) == set(law.PARAMS)
    assert set(law.NONNEGATIVE) <= set(law.PARAMS)
    assert law.C_CODE > 0 and law.C_CASE.strip(), "every law runs in the C core and the FMU"
    assert len(law.PARAMS) <= NPARAM
    assert law.EFFECT is not None, "every law is a candidate of the effect library"
    if law.SWITCH is not None:
        assert law.SWITCH.band_param in law.PARAMS and not law.SMOOTH
    assert by_code()[law.C_CODE] is law and TERM_CODES[law.type] == law.C_CODE


def test_basis_slopes_and_symmetry(law):
    rng = np.random.default_rng(1)
    t = sample_term(law, rng)
    x, v = states(rng)
    if law.N_STATES:
        _memory_law_facts(t, rng, x, v)
        return
    lin = np.array([getattr(t, p) for p in t.LINEAR])
    np.testing.assert_allclose(t.basis(x, v) @ lin, t.force(x, v), rtol=1e-13, atol=1e-12)
    hx, hv = 1e-9, 1e-8
    ok = away_from_kinks(t, x, v, hx, hv)
    x, v = x[ok], v[ok]
    fdx = (t.force(x + hx, v) - t.force(x - hx, v)) / (2 * hx)
    fdv = (t.force(x, v + hv) - t.force(x, v - hv)) / (2 * hv)
    fscale = float(np.max(np.abs(t.force(x, v)))) + 1e-30
    # central differences: truncation h^2 f''' and rounding eps f / h, both << 1e-4 here
    np.testing.assert_allclose(t.dfdx(x, v), fdx, rtol=1e-4, atol=1e-4 * fscale / X_SCALE)
    np.testing.assert_allclose(t.dfdv(x, v), fdv, rtol=1e-4, atol=1e-4 * fscale / V_SCALE)
    if t.ODD:
        np.testing.assert_allclose(t.force(-x, -v), -t.force(x, v), rtol=1e-14, atol=1e-12)


def _memory_law_facts(t: Term, rng: np.random.Generator, x: np.ndarray, v: np.ndarray) -> None:
    """A law with memory: no memoryless force; its force, rates and symmetry with states."""
    from joints.laws.base import MemoryLawError

    with pytest.raises(MemoryLawError, match=t.type):
        t.force(x, v)
    assert t.basis(x, v).shape == (x.size, 0) and t.LINEAR == ()
    z = sample_states(t, rng, x.size)
    assert t.initial_state().shape == (t.N_STATES,)
    f, dz = t.force_state(x, v, z), t.state_rate(x, v, z)
    assert f.shape == x.shape and dz.shape == (x.size, t.N_STATES)
    assert np.all(np.isfinite(f)) and np.all(np.isfinite(dz))
    if t.ODD:
        np.testing.assert_allclose(t.force_state(-x, -v, -z), -f, rtol=1e-14, atol=1e-12)
        np.testing.assert_allclose(t.state_rate(-x, -v, -z), -dz, rtol=1e-13, atol=1e-9)
    # the initial loading slope: a small quick motion dx from rest moves the states by
    # dz = state_rate(0, v, z0) dx / v
    z0, dx = t.initial_state(), 1e-9
    z1 = z0 + t.state_rate(0.0, 1.0, z0) * dx
    slope = float(t.force_state(dx, 0.0, z1) - t.force_state(0.0, 0.0, z0)) / dx
    assert float(t.dfdx(0.0, 0.0)) == pytest.approx(slope, rel=1e-6)


def _memory_energy(t: Term, rng: np.random.Generator, x: np.ndarray, v: np.ndarray) -> None:
    """Stored power is the rate of the stored energy; the rest of f v is never negative."""
    z = sample_states(t, rng, x.size)
    dz = t.state_rate(x, v, z)
    assert np.all(t.stored_energy(z) >= 0) and float(np.sum(t.stored_energy(
        t.initial_state()[None, :]))) == 0.0
    h = 1e-7
    du = (t.stored_energy(z + h * dz) - t.stored_energy(z - h * dz)) / (2 * h)
    pst = t.stored_power(z, dz)
    np.testing.assert_allclose(pst, du, rtol=1e-6, atol=1e-9 * float(np.max(np.abs(pst))) + 1e-12)
    loss = t.force_state(x, v, z) * v - pst
    scale = float(np.max(np.abs(t.force_state(x, v, z) * v))) + 1e-30
    assert np.all(loss >= -1e-12 * scale), "a memory law never feeds energy in"


def test_energy_split_and_potential(law):
    rng = np.random.default_rng(2)
    t = sample_term(law, rng)
    x, v = states(rng)
    if law.N_STATES:
        _memory_energy(t, rng, x, v)
        return
    parts = t.split()
    assert parts is not None, "every law splits its force into stored and dissipated parts"
    total = sum((p.force(x, v) for p in parts if p is not None), np.zeros(x.shape))
    np.testing.assert_allclose(total, t.force(x, v), rtol=1e-13, atol=1e-12)
    cons = parts[0]
    if cons is not None:
        h = 1e-9
        ok = np.ones(x.shape, bool)
        for b in cons.breaks()[0]:
            ok &= np.abs(x - b) > 20 * h
        d = x[ok]
        dU = (cons.potential(d + h) - cons.potential(d - h)) / (2 * h)
        np.testing.assert_allclose(dU, cons.force(d, 0.0 * d), rtol=1e-5,
                                   atol=1e-6 * float(np.max(np.abs(cons.force(d, 0 * d)))) + 1e-9)
        assert float(cons.potential(0.0)) == 0.0
        np.testing.assert_allclose(cons.force(d, 0.0 * d), cons.force(d, v[ok]), rtol=0, atol=0)
    if parts[1] is not None:
        diss = parts[1]
        assert np.all(diss.force(x, v) * v >= -1e-12), "a dissipative part never feeds energy in"


def test_step_bounds_bound_the_slopes(law):
    rng = np.random.default_rng(3)
    t = sample_term(law, rng)
    x, v = states(rng)
    k, c = t.step_bounds(0.0, 0.0, X_SCALE, V_SCALE)
    if law.type == "quadratic_stiffness":
        # its bound is the slope at the initial state only (stated in the law): not a bound
        return
    assert np.all(np.abs(t.dfdx(x, v)) <= k * (1 + 1e-12) + 1e-12)
    assert np.all(np.abs(t.dfdv(x, v)) <= c * (1 + 1e-12) + 1e-12)


def test_closed_form_secant_matches_the_quadrature(law):
    rng = np.random.default_rng(4)
    t = sample_term(law, rng)
    for amp in (0.2 * X_SCALE, X_SCALE):
        freq = 7.0
        closed = t.secant(amp, 2 * math.pi * freq)
        if closed is None:
            continue
        if law.N_STATES:
            from joints.laws.memory import describing_function

            num = describing_function(t, 0.0, amp, 2 * math.pi * freq, steps=4000)
            th = np.linspace(0, 2 * np.pi, 721)
            scale = abs(float(t.dfdx(0.0, 0.0)))
            assert abs(closed[0] - num["k_eq"]) <= tol.MEMORY_DF_REL * scale
            assert abs(closed[1] - num["c_eq"]) * 2 * math.pi * freq <= tol.MEMORY_DF_REL * scale
            continue
        num = secant(Surface((t,)), 0.0, amp, freq)
        th = np.linspace(0, 2 * np.pi, 721)
        # the scale of k_eq: the largest force over the cycle per amplitude
        scale = float(np.max(np.abs(t.force(amp * np.cos(th), -amp * 2 * np.pi * freq * np.sin(th))))) / amp
        assert abs(closed[0] - num.k) <= tol.LIN_SECANT_CLOSED_REL * scale
        assert abs(closed[1] - num.c) * 2 * math.pi * freq <= tol.LIN_SECANT_CLOSED_REL * scale


def test_json_round_trip_and_sign_limits(law):
    t = sample_term(law, np.random.default_rng(5))
    back = type(t)(**t.params)
    assert back == t and back.to_dict() == t.to_dict()
    for p in law.NONNEGATIVE:
        with pytest.raises(InputError, match=p):
            law(**{**t.params, p: -1.0})


def test_packed_arrays_and_rig_copy_agree(law):
    from joints.rig.rk4 import scalar_force

    rng = np.random.default_rng(6)
    t = sample_term(law, rng)
    x, v = states(rng, 100)
    boom = Boom((1.0,), (Link(Surface((t,))),))
    if law.N_STATES:
        z = sample_states(t, rng, x.size)
        got = link_forces(pack(boom), x[:, None], v[:, None], z)[:, 0]
        np.testing.assert_allclose(got, t.force_state(x, v, z), rtol=1e-14, atol=1e-12)
        return
    got = link_forces(pack(boom), x[:, None], v[:, None])[:, 0]
    np.testing.assert_allclose(got, t.force(x, v), rtol=1e-14, atol=1e-12)
    force, force_at = scalar_force((t,))
    rig = np.array([force(a, b) for a, b in zip(x, v, strict=True)])
    rig_at = np.array([force_at(a, b, a, b) for a, b in zip(x, v, strict=True)])
    np.testing.assert_allclose(rig, t.force(x, v), rtol=1e-13, atol=1e-12)
    np.testing.assert_allclose(rig_at, t.force(x, v), rtol=1e-13, atol=1e-12)


needs_cc = pytest.mark.skipif(not compiled.available(), reason="no C compiler")


@needs_cc
def test_c_core_agrees_with_the_law(law):
    rng = np.random.default_rng(7)
    terms = (sample_term(law, rng), sample_term(law, rng))
    n = 50
    x, v = states(rng, n)
    boom = Boom((1.0,) * n, tuple(Link(Surface((terms[j % 2],))) for j in range(n)))
    model = compiled.CModel(pack(boom))
    # a state whose link j has relative motion (x[j], v[j]): cumulative sums
    state = np.concatenate([np.cumsum(x), np.cumsum(v)])
    d = np.diff(np.concatenate([[0.0], np.cumsum(x)]))
    w = np.diff(np.concatenate([[0.0], np.cumsum(v)]))
    if law.N_STATES:
        # internal states appended after x and v; the core gives their rates too
        z = np.concatenate([sample_states(terms[j % 2], rng, 1)[0] for j in range(n)])
        nz = law.N_STATES
        got = compiled.link_forces(model, np.concatenate([state, z]))
        zj = z.reshape(n, nz)
        want = np.array([float(terms[j % 2].force_state(d[j], w[j], zj[j])) for j in range(n)])
        np.testing.assert_allclose(got, want, rtol=1e-13, atol=1e-12)
        ds, _ = compiled.derivatives(model, np.concatenate([state, z]), np.zeros(n))
        rate = np.concatenate([terms[j % 2].state_rate(d[j], w[j], zj[j]) for j in range(n)])
        np.testing.assert_allclose(ds[2 * n:], rate, rtol=1e-12,
                                   atol=1e-12 * float(np.max(np.abs(rate))))
        return
    got = compiled.link_forces(model, state)
    want = np.array([float(terms[j % 2].force(d[j], w[j])) for j in range(n)])
    np.testing.assert_allclose(got, want, rtol=1e-13, atol=1e-12)


@needs_cc
def test_c_core_refuses_what_the_law_refuses(law):
    t = sample_term(law, np.random.default_rng(8))
    for i, p in enumerate(law.PARAMS):
        packed = pack(Boom((1.0,), (Link(Surface((t,))),)))
        params = packed.term_param.copy()
        params[i] = -1.0
        bad = type(packed)(packed.n_nodes, packed.base_free, packed.base_mass, packed.g_eff,
                           packed.mass, packed.term_link, packed.term_type, params, packed.tables,
                           packed.link_table)
        if p in law.NONNEGATIVE:
            with pytest.raises(InputError, match=f"{law.type} {p} must be >= 0"):
                compiled.CModel(bad)
        else:
            compiled.CModel(bad)


def test_generated_header_names_every_law():
    text = lawgen.header()
    for cls in TERM_TYPES.values():
        assert f"case {lawgen.enum_name(cls)}:" in text
    assert f"#define FS_NPARAM {NPARAM}" in text


@needs_cc
@pytest.mark.parametrize("fmi", [2, 3])
def test_fmu_with_every_law_equals_simulate(tmp_path, fmi):
    """One link of every registered type in one boom: FMI CS against the compiled simulate."""
    from export.cosim import FmuComponent, cosimulate
    from export.package import export_fmu
    from structure.simulate.integrate import simulate
    from structure.simulate.loads import Sampled

    rng = np.random.default_rng(9)
    links = [Link(Surface((TERM_TYPES["linear"](k=6e3, c=2.0), sample_term(TERM_TYPES[name], rng))))
             for name in TYPES]
    n = len(links)
    boom = Boom((0.5,) * n, tuple(links))
    # a held force: FMI 2.0 and 3.0 Co-Simulation see exactly what simulate sees
    load = Sampled(np.array([0.0, 1.0]), np.array([[20.0], [20.0]]), (n,))
    h, t_end = 2e-4, 0.3
    ref = simulate(boom, load, t_end, dt=h, output_interval=0.01)
    assert ref.success, ref.message
    path = tmp_path / f"all{fmi}.fmu"
    export_fmu(boom, path, fmi=fmi, kind="cs", step=h)
    res = cosimulate([FmuComponent(path, "b")], [], t_end, 0.01, load=load, load_target="b",
                     ramp=False, record=[f"b.x[{i + 1}]" for i in range(n)])
    assert res.success, res.message
    assert np.max(np.abs(res.values - ref.x)) <= tol.FMU_CS_REL * np.max(np.abs(ref.x))
