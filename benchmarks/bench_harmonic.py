"""Benchmark of harmonic balance (a script, not a test): ``python benchmarks/bench_harmonic.py``.

On a 10-node boom built from the study ``cases/boom`` (its layout twice over: the rig's true
cubic, friction and friction-plus-bumper joints with the tube segments between them, on the
free spacecraft, orbit state), driven on the tip, over a band around the first flexible
mode, it times in one run:

* harmonic balance with 5 harmonics, continuation to about 200 points, the stability of
  every point (Floquet multipliers by the rule of ``structure.harmonic.continuation``:
  computed at every 8th point and wherever the verdict could change) (the target: under 10 s
  on one core);
* a stepped-sine time-integration sweep (the compiled RK4 core, each frequency settled from
  the previous one's end until the period repeats) over the same frequencies;
* a converged reference at a subset of the frequencies: harmonic balance with 15 harmonics
  on 1024 samples, the curve's points corrected onto the same frequencies;

and prints both methods' largest error against the reference, relative to the peak, at the
stable points of the curve away from its turning points (an unstable point has no steady
state to compare; a fixed-frequency Newton next to a fold is ill-posed) -- for the stepped
sine only outside the band where the response is multi-valued (there it follows whichever
branch it came along, not necessarily the curve's) -- and the ratio of
their times (the target: at least 20 x), in wall-clock and in CPU time of this process
(the one to read on a shared machine).  One core: the BLAS threads are pinned to one
before numpy is imported.  ``--quick`` runs a shorter sweep.
"""

from __future__ import annotations

import os

for _v in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_v, "1")

import argparse  # noqa: E402
import math  # noqa: E402
import time  # noqa: E402

import numpy as np  # noqa: E402

from cases.boom import BASE_MASS, JOINTS, LAYOUT, NODE_MASSES, RIG_MASS, TUBE_C, TUBE_K  # noqa: E402
from joints.laws.surface import Surface  # noqa: E402
from joints.laws.terms import Linear  # noqa: E402
from joints.rig import Rig  # noqa: E402
from structure.boom import Boom, Link  # noqa: E402
from structure.harmonic import continuation as cont  # noqa: E402
from structure.harmonic import solve, validate  # noqa: E402
from structure.harmonic.aft import amplitude_of  # noqa: E402


def boom10() -> Boom:
    """The study's boom, its five links twice over, with the rig's true joint laws."""
    links = []
    for name in LAYOUT * 2:
        if name == "tube":
            links.append(Link(Surface((Linear(k=TUBE_K, c=TUBE_C),)), kind="linear"))
        else:
            rig = Rig(mass=RIG_MASS).attach(*JOINTS[name]["elements"])
            links.append(Link(rig.surface))
    return Boom(NODE_MASSES * 2, tuple(links), base="free", base_mass=BASE_MASS)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--force", type=float, default=2.0)
    ap.add_argument("--harmonics", type=int, default=5)
    args = ap.parse_args()
    boom = boom10()
    node = boom.n_nodes
    pb = solve.problem(boom, "orbit", node, args.harmonics)
    from structure.harmonic.nlmodes import tangent_mode

    f1 = tangent_mode(pb, 1)[0]
    band = (0.6 * f1, 1.6 * f1)
    print(f"boom: {boom.n_nodes} nodes on a free base, first flexible mode {f1:.4g} Hz; "
          f"drive {args.force:g} N on node {node}, band {band[0]:.4g}..{band[1]:.4g} Hz")

    t0, c0 = time.perf_counter(), time.process_time()
    br = cont.frequency_response(pb, args.force, *band, points=200)
    t_hb, c_hb = time.perf_counter() - t0, time.process_time() - c0
    print(f"harmonic balance: H = {args.harmonics}, Nt = {pb.basis.n_time}, {br.n_points} points "
          f"({int(np.sum(br.stable))} stable, stability computed at "
          f"{int(np.sum(br.assessed))}), {t_hb:.3f} s wall, {c_hb:.3f} s CPU ({br.message})")
    t0, c0 = time.perf_counter(), time.process_time()
    bare = cont.frequency_response(pb, args.force, *band, points=200, stability_method=None)
    print(f"  the same curve without stability: {bare.n_points} points, "
          f"{time.perf_counter() - t0:.3f} s wall, {time.process_time() - c0:.3f} s CPU")

    freqs = br.frequency if not args.quick else br.frequency[::5]
    kw = {"tol": 1e-5, "max_periods": 4000, "samples": 64}
    t0, c0 = time.perf_counter(), time.process_time()
    sweep = validate.stepped_sine(boom, "orbit", node, args.force, freqs, **kw)
    t_ti, c_ti = time.perf_counter() - t0, time.process_time() - c0
    n_ti = len(freqs)
    periods = sum(p.periods for p in sweep)
    print(f"stepped sine (compiled RK4, dt {sweep[0].dt:.3g} s): {n_ti} frequencies, {periods} "
          f"periods, {t_ti:.3f} s wall, {c_ti:.3f} s CPU"
          + ("" if n_ti == br.n_points else f" (x {br.n_points / n_ti:.3g} to the "
                                            f"curve's {br.n_points} points)"))
    t_ti_full = t_ti * br.n_points / n_ti
    c_ti_full = c_ti * br.n_points / n_ti

    # converged reference at every 10th point (stable, 3 or more points from a turning point):
    # 15 harmonics, 1024 samples
    ref_pb = solve.problem(boom, "orbit", node, 15, 1024)
    turns = np.array([tp["index"] for tp in br.turning], int)
    idx = [i for i in range(0, br.n_points, 10)
           if br.stable[i] and (turns.size == 0 or np.min(np.abs(turns - i)) >= 3)]
    err_hb = err_ti = 0.0
    n_ti_cmp = 0
    # between the turning points' frequencies (and 2 % beyond) the curve is multi-valued:
    # a stepped sine there sits on whichever branch it came along
    tf = [tp["frequency"] for tp in br.turning]
    f_multi = (0.98 * min(tf), 1.02 * max(tf)) if tf else (math.inf, -math.inf)
    amp = br.amplitude()[:, node - 1]
    peak = float(np.max(amp))
    ti_amp = np.array([p.amplitude()[node - 1] for p in sweep])
    ti_f = np.asarray(freqs)
    for i in idx:
        f = float(br.frequency[i])
        w = 2 * math.pi * f
        Q = np.zeros((ref_pb.n_dof, ref_pb.basis.n_coeff))
        Q[:, :pb.basis.n_coeff] = br.Q[i]
        ref = solve.newton(ref_pb, Q, w, args.force)
        a_ref = float(amplitude_of(ref_pb.basis, ref.Q[node]))   # dof 0 is the free base
        err_hb = max(err_hb, abs(float(amp[i]) - a_ref) / peak)
        j = int(np.argmin(np.abs(ti_f - f)))
        # the sweep's branch is the reference's only where the response is single-valued
        if abs(ti_f[j] - f) < 1e-12 and not (f_multi[0] <= f <= f_multi[1]):
            err_ti = max(err_ti, abs(float(ti_amp[j]) - a_ref) / peak)
            n_ti_cmp += 1
    print(f"against the reference (H = 15, Nt = 1024) at {len(idx)} stable points (every 10th, "
          f"away from the turning points; stepped sine at the {n_ti_cmp} of them outside the "
          f"multi-valued band {f_multi[0]:.4g}..{f_multi[1]:.4g} Hz), of the peak "
          f"{peak:.4g} m: harmonic balance {err_hb:.2e}, stepped sine {err_ti:.2e}")
    print(f"ratio: stepped sine / harmonic balance = {t_ti_full / t_hb:.1f} x wall, "
          f"{c_ti_full / c_hb:.1f} x CPU (targets: HB < 10 s, ratio >= 20, both errors <= 1e-3)")


if __name__ == "__main__":
    main()
