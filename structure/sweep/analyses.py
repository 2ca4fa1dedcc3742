"""The analyses a sweep point runs, their options, and their outputs by name.

=============  ==========================================================================
analysis       options (``[sweep.analysis]``; ``state`` also from ``[sweep]``)
=============  ==========================================================================
modes          ``state`` ("earth" | "orbit"), ``n_modes``, ``amplitude`` [m] (secant),
               ``rule``; outputs ``mode[r].frequency`` [Hz], ``mode[r].damping_ratio``
earth-orbit    ``n_modes``, ``amplitude``, ``rule``; outputs ``earth.mode[r].frequency``,
               ``orbit.mode[r].damping_ratio``, ``link[j].earth.k`` [N/m], ``.c``, ``.x0``
simulate       ``state``, ``t_end`` [s] (required), ``excitation`` (a spec string such as
               ``"sine:node=5,amp=2,freq=8"`` or a table ``{kind = "sine", node = 5, amp = 2,
               freq = 8}``, whose keys sweep as ``analysis.excitation.amp``), ``dt`` [s],
               ``output_interval`` [s], ``method``; outputs ``x[i].peak``, ``x[i].rms`` [m],
               ``link[j].force.peak`` [N] (:func:`structure.uncertainty.outputs.response_outputs`)
frf            harmonic balance (:mod:`structure.sweep.frf`)
=============  ==========================================================================
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

from joints.errors import InputError
from structure.boom import Boom
from structure.uncertainty.outputs import earth_orbit_outputs, modal_outputs, response_outputs

OPTIONS: dict[str, frozenset[str]] = {
    "modes": frozenset({"state", "n_modes", "amplitude", "rule"}),
    "earth-orbit": frozenset({"n_modes", "amplitude", "rule"}),
    "simulate": frozenset({"state", "t_end", "excitation", "dt", "output_interval", "method"}),
    "frf": frozenset({"state", "node", "force", "band", "points", "harmonics"}),
}
ANALYSES = tuple(OPTIONS)


def _positive(opts: Mapping[str, Any], key: str, where: str, integer: bool = False) -> Any:
    v = opts.get(key)
    if v is None:
        return None
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or v <= 0:
        raise InputError(f"{where}: {key} must be a number > 0, got {v!r}")
    if integer:
        if int(v) != v:
            raise InputError(f"{where}: {key} must be an integer, got {v!r}")
        return int(v)
    return float(v)


def excitation_spec(exc: Any, where: str) -> str:
    """The load spec string of :func:`structure.simulate.loads.parse` for a string or a table."""
    if isinstance(exc, str):
        return exc
    if isinstance(exc, Mapping):
        if "kind" not in exc:
            raise InputError(f"{where}: excitation table needs 'kind' (sine, sweep, impulse, random)")
        rest = ",".join(f"{k}={v!r}" if isinstance(v, float) else f"{k}={v}"
                        for k, v in exc.items() if k != "kind")
        return f"{exc['kind']}:{rest}"
    raise InputError(f"{where}: excitation must be a spec string or a table, got {exc!r}")


def check_options(analysis: str, opts: Mapping[str, Any], boom: Boom, where: str) -> None:
    """Validate the options of one point before any work; raises :class:`InputError`."""
    if analysis not in OPTIONS:
        raise InputError(f"{where}: analysis must be one of {', '.join(ANALYSES)}, got {analysis!r}")
    unknown = sorted(set(opts) - OPTIONS[analysis])
    if unknown:
        raise InputError(f"{where}: unknown option(s) {unknown} of analysis {analysis!r} "
                         f"(known: {', '.join(sorted(OPTIONS[analysis]))})")
    if "state" in opts and opts["state"] not in ("earth", "orbit"):
        raise InputError(f"{where}: state must be 'earth' or 'orbit', got {opts['state']!r}")
    if "rule" in opts and opts["rule"] not in ("centre", "loaded"):
        raise InputError(f"{where}: rule must be 'centre' or 'loaded', got {opts['rule']!r}")
    _positive(opts, "n_modes", where, integer=True)
    _positive(opts, "amplitude", where)
    if analysis == "simulate":
        from structure.simulate.loads import parse

        if opts.get("t_end") is None:
            raise InputError(f"{where}: analysis 'simulate' needs t_end [s] in [sweep.analysis]")
        t_end = _positive(opts, "t_end", where)
        _positive(opts, "dt", where)
        _positive(opts, "output_interval", where)
        if "method" in opts and opts["method"] not in ("compiled", "reference"):
            raise InputError(f"{where}: method must be 'compiled' or 'reference', got {opts['method']!r}")
        if "excitation" in opts:
            load = parse(excitation_spec(opts["excitation"], where), t_end)
            bad = [n for n in load.nodes if not 0 <= n <= boom.n_nodes]
            if bad:
                raise InputError(f"{where}: excitation node {bad[0]} is not within "
                                 f"{0 if boom.base == 'free' else 1}..{boom.n_nodes}")
    if analysis == "frf":
        from structure.sweep.frf import check

        check(opts, where)


def evaluate(boom: Boom, analysis: str, opts: Mapping[str, Any]) -> dict[str, float]:
    """Run one point's analysis; ``{output name: value}``."""
    n_modes = opts.get("n_modes")
    amp = opts.get("amplitude")
    rule = opts.get("rule", "centre")
    if analysis == "modes":
        return modal_outputs(boom, opts.get("state", "orbit"), n_modes, amp, rule)
    if analysis == "earth-orbit":
        return earth_orbit_outputs(boom, n_modes, amp, rule)
    if analysis == "simulate":
        from structure.simulate.integrate import simulate
        from structure.simulate.loads import parse

        t_end = float(opts["t_end"])
        load = (parse(excitation_spec(opts["excitation"], "sweep"), t_end)
                if "excitation" in opts else None)
        resp = simulate(boom, load, t_end, state=opts.get("state", "orbit"),
                        dt=opts.get("dt"), output_interval=opts.get("output_interval"),
                        method=opts.get("method", "compiled"), energy=False)
        return response_outputs(resp)
    if analysis == "frf":
        from structure.sweep.frf import frf_outputs

        return frf_outputs(boom, opts)
    raise InputError(f"analysis must be one of {', '.join(ANALYSES)}, got {analysis!r}")
