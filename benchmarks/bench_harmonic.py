"""Benchmark of harmonic balance (a script, not a test): ``python benchmarks/bench_harmonic.py``.

On a 10-node boom built from the study ``cases/boom`` (its layout twice over: the rig's true
cubic, friction and friction-plus-bumper joints with the tube segments between them, on the
free spacecraft, orbit state), driven on the tip, over a band around the first flexible
mode, it times in one run (each time the least over ``--repeats`` runs, CPU time of this
process and wall clock; the BLAS threads pinned to one before numpy is imported):

* harmonic balance with 5 harmonics (``--harmonics``), continuation to about 200 points, the
  stability of every point (Floquet multipliers by the rule of
  ``structure.harmonic.continuation``: computed at every 8th point and wherever the verdict
  could change) (the target: under 10 s on one core), and the same curve without stability;
* a stepped-sine time-integration sweep (the compiled RK4 core, each frequency settled from
  the previous one's end until the period repeats to 1e-5) over the same frequencies;
* a converged reference at every 10th point of the curve (the stable ones, three or more
  points from a turning point): harmonic balance of 31 harmonics on 2048 samples at those
  frequencies, its own convergence stated (its change from 21 harmonics on 1024 samples);
* the same curve with more harmonics (``--convergence``, ``H`` or ``H:Nt``), each timed
  and its answer at the sampled frequencies compared with the reference.

It prints the stepped sine's error against the reference at the sampled points where the
response is single-valued (between the turning points' frequencies a stepped sine follows
whichever branch it came along, not necessarily the curve's), and a table of the harmonic
balance per number of harmonics: time, the ratio stepped sine / harmonic balance (the
stepped sine's time per frequency times the curve's points), and the largest error relative
to the peak at all sampled points and at the points the stepped sine is checked at; then
the fastest of them within 1e-3 of the reference and its ratio (the targets: at least
20 x, both errors within 1e-3).  ``--quick`` runs a shorter stepped sine (every 5th
frequency).
"""

from __future__ import annotations

import os

for _v in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_v, "1")

import argparse  # noqa: E402
import math  # noqa: E402
import time  # noqa: E402
from typing import Any  # noqa: E402

import numpy as np  # noqa: E402

from cases.boom import BASE_MASS, JOINTS, LAYOUT, NODE_MASSES, RIG_MASS, TUBE_C, TUBE_K  # noqa: E402
from joints.errors import NumericalError  # noqa: E402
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


def _timed(fn: Any, repeats: int) -> tuple[Any, float, float]:
    """(result, least wall time [s], least CPU time of this process [s]) over ``repeats`` runs."""
    best_w = best_c = math.inf
    out = None
    for _ in range(max(1, repeats)):
        t0, c0 = time.perf_counter(), time.process_time()
        out = fn()
        best_w = min(best_w, time.perf_counter() - t0)
        best_c = min(best_c, time.process_time() - c0)
    return out, best_w, best_c


def _at_frequencies(boom: Boom, node: int, force: float, H: int, n_time: int | None,
                    starts: list[list[np.ndarray]], freqs: list[float]
                    ) -> tuple[np.ndarray, list[np.ndarray | None]]:
    """Harmonic balance of H harmonics at fixed frequencies: the driven node's amplitude
    (NaN where Newton converged from none of the starts) and the coefficients.

    ``starts[k]``: coefficients to start Newton from at ``freqs[k]``, tried in order (padded
    with zeros or truncated to H harmonics).
    """
    pb = solve.problem(boom, "orbit", node, H, n_time)
    amps, sols = [], []
    for cands, f in zip(starts, freqs, strict=True):
        a, sol = math.nan, None
        for q0 in cands:
            Q = np.zeros((pb.n_dof, pb.basis.n_coeff))
            k = min(Q.shape[1], q0.shape[1])
            Q[:, :k] = q0[:, :k]
            try:
                r = solve.newton(pb, Q, 2 * math.pi * f, force)
            except NumericalError:
                continue
            a, sol = float(amplitude_of(pb.basis, r.Q[node])), r.Q   # dof 0 is the free base
            break
        amps.append(a)
        sols.append(sol)
    return np.array(amps), sols


def _segment(br: cont.Branch, i: int) -> int:
    """How many turning points lie before point i of a curve."""
    return sum(1 for tp in br.turning if int(tp["index"]) < i)


def _nearest_on_branch(br: cont.Branch, seg: int, f: float) -> np.ndarray | None:
    """The coefficients of the curve's point nearest to frequency f between the same turning
    points (the same branch), or None."""
    cand = [i for i in range(br.n_points) if _segment(br, i) == seg]
    if not cand:
        return None
    i = min(cand, key=lambda i: abs(float(br.frequency[i]) - f))
    return np.asarray(br.Q[i])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--force", type=float, default=2.0)
    ap.add_argument("--harmonics", type=int, default=5)
    ap.add_argument("--convergence", default="9,15,21:256,21",
                    help="more harmonics H (or H:Nt), each timed and checked ('' for none)")
    ap.add_argument("--ref-harmonics", type=int, default=31)
    ap.add_argument("--ref-samples", type=int, default=2048)
    ap.add_argument("--repeats", type=int, default=2, help="timings are minima over this many runs")
    args = ap.parse_args()
    boom = boom10()
    node = boom.n_nodes
    pb = solve.problem(boom, "orbit", node, args.harmonics)
    from structure.harmonic.nlmodes import tangent_mode

    f1 = tangent_mode(pb, 1)[0]
    band = (0.6 * f1, 1.6 * f1)
    print(f"boom: {boom.n_nodes} nodes on a free base, first flexible mode {f1:.4g} Hz; "
          f"drive {args.force:g} N on node {node}, band {band[0]:.4g}..{band[1]:.4g} Hz; "
          f"load average {' '.join(f'{x:.2f}' for x in os.getloadavg())}; timings are minima "
          f"over {args.repeats} runs")

    def curve(p: solve.Problem, stab: str | None = "auto") -> cont.Branch:
        return cont.frequency_response(p, args.force, *band, points=200, stability_method=stab)

    br, t_hb, c_hb = _timed(lambda: curve(pb), args.repeats)
    print(f"harmonic balance: H = {args.harmonics}, Nt = {pb.basis.n_time}, {br.n_points} points "
          f"({int(np.sum(br.stable))} stable, stability computed at "
          f"{int(np.sum(br.assessed))}), {t_hb:.3f} s wall, {c_hb:.3f} s CPU ({br.message})")
    bare, t_b, c_b = _timed(lambda: curve(pb, None), args.repeats)
    print(f"  the same curve without stability: {bare.n_points} points, {t_b:.3f} s wall, "
          f"{c_b:.3f} s CPU")

    freqs = br.frequency if not args.quick else br.frequency[::5]
    kw = {"tol": 1e-5, "max_periods": 4000, "samples": 64}
    sweep, t_ti, c_ti = _timed(
        lambda: validate.stepped_sine(boom, "orbit", node, args.force, freqs, **kw), args.repeats)
    n_ti = len(freqs)
    periods = sum(p.periods for p in sweep)
    print(f"stepped sine (compiled RK4, dt {sweep[0].dt:.3g} s): {n_ti} frequencies, {periods} "
          f"periods, {t_ti:.3f} s wall, {c_ti:.3f} s CPU"
          + ("" if n_ti == br.n_points else f" (x {br.n_points / n_ti:.3g} to the "
                                            f"curve's {br.n_points} points)"))
    # the stepped sine's cost per frequency
    t_ti_f, c_ti_f = t_ti / n_ti, c_ti / n_ti

    # converged reference at every 10th point (stable, 3 or more points from a turning point)
    turns = np.array([tp["index"] for tp in br.turning], int)
    idx = [i for i in range(0, br.n_points, 10)
           if br.stable[i] and (turns.size == 0 or np.min(np.abs(turns - i)) >= 3)]
    fs = [float(br.frequency[i]) for i in idx]
    segs = [_segment(br, i) for i in idx]
    Q0 = [br.Q[i] for i in idx]
    # the reference's own convergence: 10 harmonics fewer on half the samples
    ref_lo, sol_lo = _at_frequencies(boom, node, args.force, args.ref_harmonics - 10,
                                     args.ref_samples // 2, [[q] for q in Q0], fs)
    ref, _ = _at_frequencies(boom, node, args.force, args.ref_harmonics, args.ref_samples,
                             [[q for q in (s_, q0) if q is not None]
                              for s_, q0 in zip(sol_lo, Q0, strict=True)], fs)
    good = ~np.isnan(ref)
    # between the turning points' frequencies (and 2 % beyond) the curve is multi-valued:
    # a stepped sine there sits on whichever branch it came along
    tf = [tp["frequency"] for tp in br.turning]
    f_multi = (0.98 * min(tf), 1.02 * max(tf)) if tf else (math.inf, -math.inf)
    single = np.array([not (f_multi[0] <= f <= f_multi[1]) for f in fs])
    peak = float(np.max(br.amplitude()[:, node - 1]))
    ti_amp = np.array([p.amplitude()[node - 1] for p in sweep])
    ti_f = np.asarray(freqs)
    err_ti = 0.0
    n_ti_cmp = 0
    for k, f in enumerate(fs):
        j = int(np.argmin(np.abs(ti_f - f)))
        if abs(ti_f[j] - f) < 1e-12 and single[k] and good[k]:
            err_ti = max(err_ti, abs(float(ti_amp[j]) - ref[k]) / peak)
            n_ti_cmp += 1
    print(f"reference: H = {args.ref_harmonics}, Nt = {args.ref_samples}, at {len(idx)} stable "
          f"points (every 10th, away from the turning points; {int(np.sum(~good))} where its "
          f"Newton did not converge left out); its change from H = {args.ref_harmonics - 10}, "
          f"Nt = {args.ref_samples // 2}: "
          f"{float(np.nanmax(np.abs(ref - ref_lo))) / peak:.1e} of the peak {peak:.4g} m")
    print(f"stepped sine: {err_ti:.2e} of the peak at the {n_ti_cmp} points outside the "
          f"multi-valued band {f_multi[0]:.4g}..{f_multi[1]:.4g} Hz")

    def errors(a: np.ndarray) -> tuple[float, float]:
        e = np.abs(a[good] - ref[good]) / peak
        e = np.where(np.isnan(e), np.inf, e)      # a point that found no solution
        one = single[good]
        return float(np.max(e)), float(np.max(e[one])) if one.any() else 0.0

    amp = br.amplitude()[:, node - 1]
    rows = [(args.harmonics, pb.basis.n_time, br.n_points, t_hb, c_hb,
             *errors(np.array([float(amp[i]) for i in idx])))]
    for spec in [h.strip() for h in args.convergence.split(",") if h.strip()]:
        H, _, nts = spec.partition(":")
        H, nth = int(H), (int(nts) if nts else None)
        pbh = solve.problem(boom, "orbit", node, H, nth)
        brh, t_h, c_h = _timed(lambda p=pbh: curve(p), args.repeats)
        # the H-harmonic answer at the sampled frequencies: Newton from the H curve's nearest
        # point on the same branch (or from the first curve's point)
        starts = [[q for q in (_nearest_on_branch(brh, sg, f), q0) if q is not None]
                  for sg, f, q0 in zip(segs, fs, Q0, strict=True)]
        a, _ = _at_frequencies(boom, node, args.force, H, nth, starts, fs)
        rows.append((H, pbh.basis.n_time, brh.n_points, t_h, c_h, *errors(a)))
    print("harmonics  Nt  points  HB wall [s]  HB CPU [s]  ratio wall  ratio CPU  "
          "error (all points)  error (points the stepped sine is checked at)")
    for H, nt, n, tw, tc, e_all, e_one in rows:
        print(f"{H:9d} {nt:4d} {n:6d} {tw:12.3f} {tc:11.3f} {n * t_ti_f / tw:11.1f} "
              f"{n * c_ti_f / tc:10.1f} {e_all:19.2e} {e_one:14.2e}")
    ok = [r for r in rows if r[5] <= 1e-3]
    if ok:
        H, nt, n, tw, tc, e_all, _ = min(ok, key=lambda r: r[4])
        print(f"the fastest within 1e-3 of the reference at every sampled point: H = {H}, "
              f"Nt = {nt} ({e_all:.2e}), stepped sine / harmonic balance = "
              f"{n * c_ti_f / tc:.1f} x CPU, {n * t_ti_f / tw:.1f} x wall")
    else:
        print("no number of harmonics tried is within 1e-3 of the reference at every sampled "
              "point")
    print(f"load average {' '.join(f'{x:.2f}' for x in os.getloadavg())} (targets: HB < 10 s, "
          "ratio >= 20, both errors <= 1e-3)")


if __name__ == "__main__":
    main()
