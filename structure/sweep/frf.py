"""Adapter of the ``frf`` sweep analysis to harmonic balance (:mod:`structure.harmonic`).

Harmonic balance lives in its own package, which an installation may not have; it is
imported only when an ``frf`` point is checked or runs, and its absence is one clear error.
Options (``[sweep.analysis]``): ``state`` ("orbit" | "earth"), ``node`` (driven node, default
the tip), ``force`` [N] (amplitude of ``F sin(w t)``, required), ``band`` = [f1, f2] [Hz]
(required), ``points`` (continuation points), ``harmonics`` (H, default 5).  The forced
response curve is traced by ``structure.harmonic.continuation.frequency_response`` on the
problem of ``structure.harmonic.solve.problem``; per node the outputs are
``x[i].peak_amplitude`` [m] (the largest half peak-to-peak displacement over the curve) and
``x[i].peak_frequency`` [Hz] (where it is reached).
"""

from __future__ import annotations

import importlib
import math
from collections.abc import Mapping
from typing import Any

import numpy as np

from joints.errors import InputError, NumericalError
from structure.boom import Boom


def _modules() -> tuple[Any, Any]:
    """``structure.harmonic.solve`` and ``.continuation``, or a clear :class:`InputError`."""
    try:
        solve = importlib.import_module("structure.harmonic.solve")
        cont = importlib.import_module("structure.harmonic.continuation")
    except ImportError:
        raise InputError("analysis 'frf' needs harmonic balance (the structure.harmonic "
                         "package), which this installation does not have") from None
    if not (callable(getattr(solve, "problem", None))
            and callable(getattr(cont, "frequency_response", None))):
        raise InputError("analysis 'frf': structure.harmonic has no solve.problem and "
                         "continuation.frequency_response")
    return solve, cont


def check(opts: Mapping[str, Any], where: str) -> None:
    """Harmonic balance is installed and the options are complete."""
    _modules()
    f = opts.get("force")
    if isinstance(f, bool) or not isinstance(f, (int, float)) or not math.isfinite(f) or f == 0:
        raise InputError(f"{where}: analysis 'frf' needs force [N], a finite non-zero number, "
                         f"got {f!r}")
    band = opts.get("band")
    if not (isinstance(band, list) and len(band) == 2
            and all(isinstance(b, (int, float)) and not isinstance(b, bool) for b in band)
            and 0 < band[0] < band[1]):
        raise InputError(f"{where}: analysis 'frf' needs band = [f1, f2] [Hz] with "
                         f"0 < f1 < f2, got {band!r}")


def frf_outputs(boom: Boom, opts: Mapping[str, Any]) -> dict[str, float]:
    """Peak amplitude and its frequency per node of the forced response curve."""
    solve, cont = _modules()
    pb = solve.problem(boom, opts.get("state", "orbit"), opts.get("node"),
                       int(opts.get("harmonics", 5)))
    kw = {"points": int(opts["points"])} if "points" in opts else {}
    # the outputs are the curve's peak (at a turning point, where stability changes): the
    # stability of the points is not needed
    br = cont.frequency_response(pb, float(opts["force"]), float(opts["band"][0]),
                                 float(opts["band"][1]), stability_method=None, **kw)
    if not br.success:
        raise NumericalError(f"frf: {br.message}")
    f = np.asarray(br.frequency, float)
    amp = np.asarray(br.amplitude(), float)
    out: dict[str, float] = {}
    for i in range(amp.shape[1]):
        k = int(np.argmax(amp[:, i]))
        out[f"x[{i + 1}].peak_amplitude"] = float(amp[k, i])
        out[f"x[{i + 1}].peak_frequency"] = float(f[k])
    return out
