"""The C core through ctypes: forces, derivatives, RK4, errors, and the build cache."""

from __future__ import annotations

import ctypes
import dataclasses

import numpy as np
import pytest
from sim_booms import linear_chain, nonsmooth_boom, smooth_boom

from joints.errors import InputError
from structure.simulate import compiled, energy
from structure.simulate.pack import pack

pytestmark = pytest.mark.skipif(not compiled.available(), reason="no C compiler")


def _relative_states(boom, rng, n, scale_x=0.03, scale_v=3.0):
    """Random node states whose link states reach beyond the table's range."""
    nd = boom.n_nodes + (boom.base == "free")
    return [np.concatenate([rng.uniform(-scale_x, scale_x, nd), rng.uniform(-scale_v, scale_v, nd)])
            for _ in range(n)]


def _links(boom, s):
    nd = boom.n_nodes + (boom.base == "free")
    x, v = s[:nd], s[nd:]
    if boom.base == "fixed":
        x, v = np.concatenate([[0.0], x]), np.concatenate([[0.0], v])
    return np.diff(x), np.diff(v)


def _law_forces(boom, d, w):
    return np.array([float(link.law.force(dj, wj))
                     for link, dj, wj in zip(boom.links, d, w, strict=True)])


@pytest.mark.parametrize("make", [smooth_boom, nonsmooth_boom])
@pytest.mark.parametrize("base", ["fixed", "free"])
def test_link_forces_equal_the_laws(make, base, rng):
    boom = make(base=base)
    model = compiled.CModel(pack(boom))
    for s in _relative_states(boom, rng, 50):
        d, w = _links(boom, s)
        want = _law_forces(boom, d, w)
        np.testing.assert_allclose(compiled.link_forces(model, s), want, rtol=1e-14, atol=1e-12)


@pytest.mark.parametrize("base", ["fixed", "free"])
def test_derivatives_are_newtons_law(base, rng):
    boom = nonsmooth_boom(base=base, g=9.81)
    model = compiled.CModel(pack(boom))
    m = np.array(boom.masses)
    for s in _relative_states(boom, rng, 20):
        d, w = _links(boom, s)
        f = _law_forces(boom, d, w)
        fe = rng.normal(0, 10, boom.n_nodes)
        # m_i a_i = f_ext_i + m_i g - f_i + f_{i+1}
        net = fe + m * 9.81 - f + np.append(f[1:], 0.0)
        acc = net / m
        if base == "free":
            acc = np.concatenate([[(50.0 * 9.81 + f[0]) / 50.0], acc])
        nd = acc.size
        ds, er = compiled.derivatives(model, s, fe)
        np.testing.assert_allclose(ds[:nd], s[nd:], rtol=0, atol=0)
        np.testing.assert_allclose(ds[nd:], acc, rtol=1e-13, atol=1e-9)
        # power of the external forces and of gravity; link powers sum to f w
        v_nodes = s[nd:][-boom.n_nodes:]
        assert er[0] == pytest.approx(fe @ v_nodes, rel=1e-12, abs=1e-12)
        m_all = np.concatenate([[50.0], m]) if base == "free" else m
        assert er[1] == pytest.approx(9.81 * (m_all @ s[nd:]), rel=1e-12, abs=1e-12)
        # link powers: dissipated + table + the power into the potential sum to f w
        n = boom.n_nodes
        f_cons = np.array([float(energy.split(lk.law)[0].force(dj, wj))
                           if energy.split(lk.law) is not None else 0.0
                           for lk, dj, wj in zip(boom.links, d, w, strict=True)])
        np.testing.assert_allclose(er[2:2 + n] + er[2 + n:2 + 2 * n] + f_cons * w, f * w,
                                   rtol=1e-12, atol=1e-9)
        np.testing.assert_array_equal(er[2 + 2 * n:], 0.0)   # no memory law here


def test_energy_split_follows_the_terms():
    """Dissipative c, fc, c2, deadband c accumulated; tables apart; the conservative k, k3, f0,
    deadband k not at all (their stored energy is a potential of the state)."""
    boom = nonsmooth_boom()
    model = compiled.CModel(pack(boom))
    n = boom.n_nodes
    # link 1 only: d = 0.01, w = 0.5 (other links at rest relative to it)
    s = np.zeros(2 * n)
    s[:n] = 0.01
    s[n:] = 0.5
    _, er = compiled.derivatives(model, s, np.zeros(n))
    assert er.size == 2 + 3 * n
    diss, table, memory = er[2:2 + n], er[2 + n:2 + 2 * n], er[2 + 2 * n:]
    np.testing.assert_array_equal(memory, 0.0)
    assert diss[0] == pytest.approx((4.0 * 0.5 + 8.0) * 0.5)
    np.testing.assert_array_equal(table, 0.0)


def test_one_step_equals_the_driver_and_energy_does_not_change_the_path():
    boom = smooth_boom(g=3.0)
    model = compiled.CModel(pack(boom))
    s0 = np.linspace(-1e-3, 1e-3, model.n_state)
    f0, f1 = np.array([1.0, 0, 0, 2.0]), np.array([3.0, 0, 0, -1.0])
    lib = model.lib
    dp = compiled._dptr
    s = s0.copy()
    work = np.zeros(5 * model.n_state)
    assert lib.fs_step(model.ref, 1e-3, dp(f0), dp(f1), dp(s), dp(work)) == 0
    s_e = s0.copy()
    e = np.zeros(model.n_energy)
    work_e = np.zeros(5 * model.n_state + 2 * model.n_energy)
    assert lib.fs_step_energy(model.ref, 1e-3, dp(f0), dp(f1), dp(s_e), dp(e), dp(work_e)) == 0
    out = compiled.run(model, 1e-3, 1, [0, 3], np.array([[1.0, 2.0], [3.0, -1.0]]), 1, s0)
    np.testing.assert_array_equal(out.state[-1], s)
    np.testing.assert_array_equal(s_e, s)
    np.testing.assert_array_equal(out.energy[-1], e)
    no_e = compiled.run(model, 1e-3, 1, [0, 3], np.array([[1.0, 2.0], [3.0, -1.0]]), 1, s0,
                        energy=False)
    np.testing.assert_array_equal(no_e.state[-1], s)
    assert no_e.energy is None


def test_rk4_step_of_a_linear_oscillator_is_the_taylor_polynomial():
    """For x' = A x, one RK4 step is exactly I + hA + (hA)^2/2 + (hA)^3/6 + (hA)^4/24."""
    boom = linear_chain(2)
    model = compiled.CModel(pack(boom))
    k = np.array([4.0e4, 2.0e4])
    c = np.array([3.0, 4.0])
    m = np.array(boom.masses)
    K = np.array([[k[0] + k[1], -k[1]], [-k[1], k[1]]])
    C = np.array([[c[0] + c[1], -c[1]], [-c[1], c[1]]])
    A = np.block([[np.zeros((2, 2)), np.eye(2)], [-K / m[:, None], -C / m[:, None]]])
    h = 2e-3
    hA = h * A
    P = np.eye(4) + hA + hA @ hA / 2 + hA @ hA @ hA / 6 + hA @ hA @ hA @ hA / 24
    s0 = np.array([1e-3, -2e-3, 0.1, 0.3])
    out = compiled.run(model, h, 1, [], np.zeros((2, 0)), 1, s0)
    np.testing.assert_allclose(out.state[-1], P @ s0, rtol=1e-13, atol=1e-16)


def test_check_names_the_bad_parameter():
    packed = pack(smooth_boom())
    with pytest.raises(InputError, match=r"mass\[1\] \(node 2\) must be finite and > 0"):
        compiled.CModel(dataclasses.replace(packed, mass=np.array([2.0, 0.0, 1.0, 0.8])))
    tp = packed.term_param.copy()
    tp[1] = np.nan
    with pytest.raises(InputError, match=r"term 0 \(link 1\): parameter 1 is not finite"):
        compiled.CModel(dataclasses.replace(packed, term_param=tp))


def test_table_out_of_range_under_error_policy_is_reported():
    boom = nonsmooth_boom(table_extrapolation="error")
    model = compiled.CModel(pack(boom))
    n_steps = 200
    # a large force on node 3 drives its table link (link 3) out of [-0.0205, 0.0205] m
    fd = np.full((n_steps + 1, 1), 5.0e3)
    out = compiled.run(model, 1e-4, n_steps, [2], fd, 10, np.zeros(model.n_state))
    assert out.status == compiled.FS_OUT_OF_RANGE
    assert out.fail_link == 2
    assert 0 < out.n_done < n_steps
    assert out.state.shape[0] == out.n_done // 10 + 1
    assert np.all(np.isfinite(out.state))


def test_out_of_range_at_the_start_gives_no_output():
    boom = nonsmooth_boom(table_extrapolation="error")
    model = compiled.CModel(pack(boom))
    s0 = np.zeros(model.n_state)
    s0[2] = 0.05  # link 3 at d = 0.05 m, beyond the table
    out = compiled.run(model, 1e-4, 10, [], np.zeros((11, 0)), 1, s0)
    assert out.status == compiled.FS_OUT_OF_RANGE and out.state.shape[0] == 0


def test_non_finite_input_is_reported_not_propagated():
    model = compiled.CModel(pack(smooth_boom()))
    fd = np.zeros((101, 1))
    fd[50, 0] = np.nan
    out = compiled.run(model, 1e-4, 100, [1], fd, 1, np.zeros(model.n_state))
    assert out.status == compiled.FS_NONFINITE
    assert out.n_done == 49 and np.all(np.isfinite(out.state)) and out.state.shape[0] == 50


def test_bad_driver_arguments_are_refused():
    model = compiled.CModel(pack(smooth_boom()))
    out = compiled.run(model, -1e-3, 10, [], np.zeros((11, 0)), 1, np.zeros(model.n_state))
    assert out.status == compiled.FS_BAD_MODEL
    with pytest.raises(InputError, match="multiple of out_every"):
        compiled.run(model, 1e-3, 10, [], np.zeros((11, 0)), 3, np.zeros(model.n_state))


def test_cache_is_keyed_and_reused(tmp_path, monkeypatch):
    monkeypatch.setenv("FORCESTATE_CACHE", str(tmp_path))
    p1 = compiled.library_path()
    assert p1.parent == tmp_path and p1.exists()
    mtime = p1.stat().st_mtime_ns
    assert compiled.library_path() == p1 and p1.stat().st_mtime_ns == mtime
    # another flag set is another library
    monkeypatch.setattr(compiled, "CFLAGS", compiled.CFLAGS + ("-DFS_TEST_FLAG=1",))
    p2 = compiled.library_path()
    assert p2 != p1 and p2.exists()
    assert not list(tmp_path.glob(".boom_core-*"))  # no temporary left behind
    lib = ctypes.CDLL(str(p2))
    assert hasattr(lib, "fs_run")


def test_no_compiler_is_a_build_error(monkeypatch, tmp_path):
    monkeypatch.setenv("FORCESTATE_CACHE", str(tmp_path))
    monkeypatch.setenv("CC", str(tmp_path / "no-such-cc"))
    with pytest.raises(compiled.BuildError, match="does not run"):
        compiled.library_path()
    assert not compiled.available()


def test_cache_dir_follows_the_environment(monkeypatch, tmp_path):
    monkeypatch.delenv("FORCESTATE_CACHE", raising=False)
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    assert compiled.cache_dir() == tmp_path / "forcestate"
    monkeypatch.setenv("FORCESTATE_CACHE", str(tmp_path / "x"))
    assert compiled.cache_dir() == tmp_path / "x"


# -- compiled against the numpy reference (structure.simulate.integrate) ------------------------------
def _max_rel(a, b):
    return max(np.max(np.abs(a.x - b.x)) / np.max(np.abs(b.x)),
               np.max(np.abs(a.v - b.v)) / np.max(np.abs(b.v)),
               np.max(np.abs(a.link_force - b.link_force)) / np.max(np.abs(b.link_force)))


@pytest.mark.parametrize("base", ["fixed", "free"])
@pytest.mark.parametrize("state", ["orbit", "earth"])
def test_compiled_and_reference_agree_on_a_smooth_boom(base, state):
    from closeness import SIM_PATHS_REL

    from structure.simulate.integrate import simulate
    from structure.simulate.loads import Sine

    boom = smooth_boom(base=base, g=9.81)
    load = Sine(node=4, amp=30.0, freq=20.0)
    kw = dict(state=state, dt=2e-4, output_interval=2e-3)
    c = simulate(boom, load, 0.08, method="compiled", **kw)
    r = simulate(boom, load, 0.08, method="reference", **kw)
    assert c.success and r.success and (c.method, r.method) == ("compiled", "reference")
    assert _max_rel(c, r) <= SIM_PATHS_REL
    for name in ("work_external", "work_gravity", "kinetic", "stored", "dissipated", "unsplit"):
        a, b = getattr(c.energy, name), getattr(r.energy, name)
        assert np.max(np.abs(a - b)) <= SIM_PATHS_REL * c.energy.scale(), name


def test_compiled_and_reference_differ_on_a_non_smooth_boom_by_less_than_the_scheme_error():
    from closeness import NONSMOOTH_PATHS_FACTOR

    from structure.simulate.integrate import simulate
    from structure.simulate.loads import Sine

    boom = nonsmooth_boom(base="free")
    load = Sine(node=4, amp=40.0, freq=15.0)
    h = 2.5e-4
    kw = dict(output_interval=1e-3, x0=[0.0, 0.004, 0.006, 0.003, 0.008])
    c = simulate(boom, load, 0.1, dt=h, method="compiled", **kw)
    r = simulate(boom, load, 0.1, dt=h, method="reference", **kw)
    half = simulate(boom, load, 0.1, dt=h / 2, method="compiled", **kw)
    # Richardson estimate of the error at h for a first-order scheme: |y_h - y_{h/2}|
    scheme_error = _max_rel(c, half)
    assert scheme_error > 0
    assert _max_rel(c, r) <= NONSMOOTH_PATHS_FACTOR * scheme_error


def test_core_compiles_without_warnings(tmp_path):
    """export/ builds the same file into FMUs with its own flags: keep it warning-free C99."""
    import subprocess

    from structure.native import core_sources

    cc = compiled.find_compiler()
    for name, data in core_sources().items():
        (tmp_path / name).write_bytes(data)
    out = subprocess.run([cc, "-std=c99", "-Wall", "-Wextra", "-pedantic", "-Werror", "-O2",
                          "-c", str(tmp_path / "boom_core.c"), "-I", str(tmp_path), "-o",
                          str(tmp_path / "core.o")], capture_output=True, text=True)
    assert out.returncode == 0, out.stderr


def test_quadratic_stiffness_term_agrees_between_c_and_numpy():
    """The asymmetric spring k2 d^2 (added for discovery) is in the C core too."""
    from joints.laws.surface import Surface
    from joints.laws.terms import Linear, QuadraticStiffness
    from structure.boom import Boom, Link
    from structure.simulate.integrate import simulate
    from structure.simulate.loads import Sine

    law = Surface((Linear(k=9000.0, c=4.0), QuadraticStiffness(k2=2.0e5)))
    boom = Boom(masses=(2.0, 1.0), links=(Link(law), Link(Surface((Linear(k=5e4, c=2.0),)))))
    load = Sine(node=2, amp=5.0, freq=8.0)  # |d| stays far below k / k2 = 45 mm
    a = simulate(boom, load, 0.5, dt=2e-4, method="compiled")
    b = simulate(boom, load, 0.5, dt=2e-4, method="reference")
    assert a.success and b.success
    scale = np.max(np.abs(b.x))
    np.testing.assert_allclose(a.x, b.x, rtol=0, atol=1e-8 * scale)


@pytest.mark.parametrize("out_every", [1, 7, 50])
@pytest.mark.parametrize("chunk", [1, 3, 10, 49, 1000])
def test_chunked_run_is_bit_identical_to_one_call(out_every, chunk, rng):
    # the run is cut into calls so that Ctrl-C is seen; state and energy carried in place
    boom = nonsmooth_boom()
    model = compiled.CModel(pack(boom))
    n_steps = 350
    fd = rng.normal(0.0, 20.0, (n_steps + 1, 2))
    s0 = np.zeros(model.n_state)
    one = compiled.run(model, 1e-4, n_steps, [0, 2], fd, out_every, s0, chunk_steps=n_steps)
    cut = compiled.run(model, 1e-4, n_steps, [0, 2], fd, out_every, s0, chunk_steps=chunk)
    assert one.status == cut.status == compiled.FS_OK and cut.n_done == n_steps
    assert np.array_equal(one.state, cut.state)
    assert np.array_equal(one.link_force, cut.link_force)
    assert np.array_equal(one.energy, cut.energy)


@pytest.mark.parametrize("chunk", [1, 7, 33])
def test_chunked_run_reports_failures_where_one_call_does(chunk):
    boom = nonsmooth_boom(table_extrapolation="error")
    model = compiled.CModel(pack(boom))
    fd = np.full((201, 1), 5.0e3)
    one = compiled.run(model, 1e-4, 200, [2], fd, 10, np.zeros(model.n_state), chunk_steps=200)
    cut = compiled.run(model, 1e-4, 200, [2], fd, 10, np.zeros(model.n_state), chunk_steps=chunk)
    assert (cut.status, cut.n_done, cut.fail_link) == (one.status, one.n_done, one.fail_link)
    assert np.array_equal(one.state, cut.state)
    model = compiled.CModel(pack(smooth_boom()))
    fd = np.zeros((101, 1))
    fd[50, 0] = np.nan
    one = compiled.run(model, 1e-4, 100, [1], fd, 1, np.zeros(model.n_state), chunk_steps=100)
    cut = compiled.run(model, 1e-4, 100, [1], fd, 1, np.zeros(model.n_state), chunk_steps=chunk)
    assert (cut.status, cut.n_done) == (one.status, one.n_done)
    assert np.array_equal(one.state, cut.state)


def _every_law_boom(base: str, g: float, table: bool, repeat: int = 1):
    from joints.laws.surface import Surface
    from joints.laws.terms import Linear, QuadraticStiffness, Stribeck
    from structure.boom import Link

    b = nonsmooth_boom(base=base, g=g)
    extra = Link(Surface((Stribeck(fc=2.0, fs=3.0, vs=0.05, v_slip=0.01),
                          Linear(k=1.0e4, c=1.0), QuadraticStiffness(k2=1.0e6))))
    links = b.links if table else (*b.links[:2], b.links[3], b.links[0])
    return dataclasses.replace(b, masses=(*b.masses, 0.7) * repeat,
                               links=(*links, extra) * repeat)


@pytest.mark.parametrize("base,g,table,repeat", [
    ("fixed", 0.0, True, 1), ("free", 9.81, True, 1), ("fixed", 9.81, False, 1),
    # 10 and 15 nodes: the driver's split node loops (FS_SPLIT_NODES), not the fused one
    ("free", 9.81, True, 2), ("fixed", 0.0, False, 3)])
@pytest.mark.parametrize("out_every", [1, 7])
def test_driver_is_bit_identical_to_the_checked_step(base, g, table, repeat, out_every, rng):
    # the driver's fused steps (batches of one law, checks at the outputs) against the
    # checked step fs_step_energy (the core the FMU steps), every law without memory; with
    # a table link the sums start from zero, without one the first terms start them
    boom = _every_law_boom(base, g, table, repeat)
    model = compiled.CModel(pack(boom))
    n_steps, nd = 140, model.packed.n_dof
    fd = rng.normal(0.0, 30.0, (n_steps + 1, 3))
    driven = [-1, 1, 4] if base == "free" else [0, 1, 4]
    s0 = np.concatenate([rng.uniform(-1e-3, 1e-3, nd), rng.uniform(-0.1, 0.1, nd)])
    out = compiled.run(model, 2e-4, n_steps, driven, fd, out_every, s0)
    assert out.status == compiled.FS_OK
    dp = compiled._dptr
    s, e = s0.copy(), np.zeros(model.n_energy)
    work = np.zeros(5 * model.n_state + 2 * model.n_energy)
    bf = int(base == "free")
    for k in range(n_steps):
        f0, f1 = np.zeros(nd), np.zeros(nd)
        for c, node in enumerate(driven):
            f0[bf + node], f1[bf + node] = fd[k, c], fd[k + 1, c]
        assert model.lib.fs_step_energy(model.ref, 2e-4, dp(f0), dp(f1), dp(s), dp(e),
                                        dp(work)) == 0
        if (k + 1) % out_every == 0:
            i = (k + 1) // out_every
            assert np.array_equal(out.state[i], s), k
            assert np.array_equal(out.energy[i], e), k
            assert np.array_equal(out.link_force[i], compiled.link_forces(model, s)), k
