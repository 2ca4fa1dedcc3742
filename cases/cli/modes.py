"""``forcestate modes``: natural frequencies, damping ratios and shapes of a boom in 1 g or orbit."""

from __future__ import annotations

import argparse
import json
import math
from typing import Any

from cases.cli.args import number

EPILOG = """\
examples:
  forcestate modes boom.toml --state orbit
  forcestate modes boom.toml --state earth --amplitude 1e-3 --json

--state earth linearizes about the 1 g equilibrium (the boom file's [gravity]; a free base is
held by the test fixture in statics and free in the modes), orbit about the unloaded state.
Without --amplitude the links are linearized by their tangent (local slopes); with it by
their secant at that amplitude [m] of each link's relative motion, at each mode's own
frequency.  JSON: {"state", "modes": [{"frequency" Hz, "damping_ratio", "shape", ..}]} in
ascending frequency, shapes over "dofs" (x[0] is a free base)."""


def instability(res: Any) -> list[str]:
    """Plain warnings for unstable modes (an eigenvalue with a positive real part) and the
    links with negative stiffness behind them; empty for a stable system."""
    bad = [r for r, m in enumerate(res.modes, start=1)
           if complex(m.eigenvalue).real > 1e-9 * max(abs(complex(m.eigenvalue)), 1.0)]
    if not bad:
        return []
    lin = res.linearizations[0]
    neg = [f"link {j} (k = {k:.4g} N/m)" for j, k in enumerate(lin.k, start=1) if k < 0]
    out = []
    for r in bad:
        s = complex(res.modes[r - 1].eigenvalue)
        out.append(f"mode {r} is UNSTABLE: it grows as exp({s.real:.4g} t) (doubling every "
                   f"{math.log(2) / s.real:.3g} s) instead of oscillating; the boom has no "
                   f"equilibrium to vibrate about here")
    if neg:
        out.append(f"negative stiffness on {', '.join(neg)}: the joint pushes away from its "
                   f"rest state; check that joint's identification (signs of the force and "
                   f"displacement channels, its R^2), or linearize with --amplitude")
    return out


def format_modes(res: Any) -> str:
    """The modes as a plain-text table."""
    how = ("tangent" if res.amplitude is None
           else f"secant, link amplitude {res.amplitude:g} m at each mode's frequency")
    eq = res.equilibrium
    lines = [f"modes in state {res.state!r} (g_eff = {eq.g_eff:g} m/s^2), linearization: {how}",
             f"{'mode':>4} {'kind':>10} {'frequency':>11} {'damping':>10} {'damped f':>10}  shape",
             f"{'':>4} {'':>10} {'[Hz]':>11} {'ratio':>10} {'[Hz]':>10}  ({', '.join(res.dofs)})"]
    unstable = {int(w.split()[1]) for w in instability(res) if w.startswith("mode ")}
    for r, (m, ok) in enumerate(zip(res.modes, res.converged, strict=True), start=1):
        if r in unstable:
            shape = " ".join(f"{s:+.4f}" for s in m.shape)
            lines.append(f"{r:>4} {'UNSTABLE':>10} {'-':>11} {'-':>10} {'-':>10}  {shape}")
            continue
        z = f"{m.damping_ratio:.5g}" if math.isfinite(m.damping_ratio) else "inf"
        shape = " ".join(f"{s:+.4f}" for s in m.shape)
        lines.append(f"{r:>4} {m.kind:>10} {m.frequency:>11.6g} {z:>10} {m.damped_frequency:>10.6g}  "
                     f"{shape}" + ("" if ok else "  (secant not converged)"))
    if any(res.linearizations[0].kinks):
        bad = [str(j + 1) for j, k in enumerate(res.linearizations[0].kinks) if k]
        lines.append(f"note: tangent at a kink of the law for link(s) {', '.join(bad)} (friction "
                     f"step or contact edge): its slope is undefined there; try --amplitude")
    lines += [f"warning: {w}" for w in instability(res)]
    return "\n".join(lines)


def _run(args: argparse.Namespace) -> int:
    from structure.boomfile import read_boom
    from structure.modes import boom_modes

    amp = number("--amplitude", args.amplitude, positive=True)
    boom, note = read_boom(args.boom)
    res = boom_modes(boom, args.state, amp, rule=args.rule)
    if args.json:
        d = res.to_dict()
        d["warnings"] = instability(res)
        print(json.dumps(d, indent=2, allow_nan=False))
    else:
        print(format_modes(res))
    if note and not args.json:
        import sys as _sys

        print(note, file=_sys.stderr)
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    """Add the ``modes`` verb."""
    p = sub.add_parser("modes", help="modes of a boom about its 1 g or orbit state",
                       description="Natural frequencies, damping ratios and mode shapes of a boom "
                                   "linearized about its 1 g (earth) or orbit state.",
                       epilog=EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("boom", help="boom file (TOML)")
    p.add_argument("--state", choices=("earth", "orbit"), default="orbit",
                   help="reference state (default orbit)")
    p.add_argument("--amplitude", metavar="A",
                   help="secant linearization at this link amplitude [m] (default: tangent)")
    p.add_argument("--rule", choices=("centre", "loaded"), default="centre",
                   help="state used within a friction stick band (default centre)")
    p.add_argument("--json", action="store_true", help="print the modes as one JSON object")
    p.set_defaults(func=_run)
