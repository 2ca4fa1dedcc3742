"""Monte Carlo propagation: the analysis run on seeded draws of the joint parameters.

For anything nonlinear in the parameters (time responses, forced response curves, a
mode that changes character) the draws (:mod:`structure.uncertainty.draws`, correlated
within each joint) are each set into the boom and analysed; means, standard deviations
and quantiles are taken over the draws that succeeded, and the failures are kept with
their messages.  Draws are made once, up front, from the seed, so the result does not
depend on how the evaluations are spread over workers (``mapper``: any
``map(function, items) -> list``, such as :func:`structure.sweep.run.dask_map`).

Examples
--------
>>> from joints.laws.surface import Surface
>>> from joints.laws.terms import Linear
>>> from structure.boom import Boom, Link
>>> from structure.uncertainty.outputs import modal_outputs
>>> law = Surface((Linear(k=1000.0, c=0.0, std={"k": 10.0}),))
>>> mc = monte_carlo(modal_outputs, Boom((1.0,), (Link(law),)), 400, seed=3)
>>> round(float(mc.std["mode[1].frequency"] / mc.nominal["mode[1].frequency"]), 3)
0.005
"""

from __future__ import annotations

import functools
import math
import warnings
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from joints.errors import ForcestateError, InputError
from structure.boom import Boom
from structure.uncertainty.delta import QUANTILES, Analysis
from structure.uncertainty.draws import draw
from structure.uncertainty.params import BoomParameters, boom_parameters, with_parameters
from structure.uncertainty.result import Array, Propagation

Mapper = Callable[[Callable[[Any], Any], Sequence[Any]], list[Any]]
#: draws per task handed to the mapper (a modal analysis takes milliseconds; a task a few
#: tens of them keeps the scheduler's overhead per task small beside the work)
CHUNK = 25


def evaluate(analysis: Analysis, boom: Boom, params: BoomParameters,
             thetas: Array) -> list[dict[str, Any] | str]:
    """The analysis at each row of ``thetas``: its outputs, or the failure's message."""
    out: list[dict[str, Any] | str] = []
    for th in np.atleast_2d(thetas):
        try:
            res = analysis(with_parameters(boom, params, th))
            out.append({k: np.asarray(v, float) for k, v in res.items()})
        except (ForcestateError, ValueError, ArithmeticError, np.linalg.LinAlgError) as exc:
            out.append(f"{type(exc).__name__}: {exc}".splitlines()[0])
    return out


def _serial(fn: Callable[[Any], Any], items: Sequence[Any]) -> list[Any]:
    return [fn(x) for x in items]


def monte_carlo(analysis: Analysis, boom: Boom, n: int, seed: int, *,
                params: BoomParameters | None = None, mapper: Mapper | None = None,
                quantiles: tuple[float, ...] = QUANTILES, keep: bool = False) -> Propagation:
    """Propagate the joint covariance by ``n`` seeded draws (module notes).

    Parameters
    ----------
    analysis : callable(Boom) -> dict of str -> float or array   picklable (a module-level
        function or a ``functools.partial`` of one) when the mapper runs it elsewhere
    boom : Boom   at the identified values
    n : int   number of draws
    seed : int   seed of the ``numpy.random.Generator`` of the draws
    params : BoomParameters, optional   default :func:`~structure.uncertainty.params.boom_parameters`
    mapper : callable, optional   ``map(function, items) -> list`` (default in this process)
    quantiles : tuple of float
    keep : bool   keep the per-draw outputs in ``Propagation.samples``

    Returns
    -------
    Propagation   ``method="monte_carlo"``
    """
    p = boom_parameters(boom) if params is None else params
    thetas = draw(p.values, p.cov, n, seed)
    nominal = evaluate(analysis, boom, p, p.values[None, :])[0]
    if isinstance(nominal, str):
        raise InputError(f"monte carlo: the analysis fails at the identified values: {nominal}")
    chunks = [thetas[i:i + CHUNK] for i in range(0, n, CHUNK)]
    fn = functools.partial(evaluate, analysis, boom, p)
    results = [r for part in (mapper or _serial)(fn, chunks) for r in part]
    good = [r for r in results if not isinstance(r, str)]
    failures = tuple(r for r in results if isinstance(r, str))
    if not good:
        raise InputError(f"monte carlo: every draw failed; the first: {failures[0]}")
    mean: dict[str, Array] = {}
    std: dict[str, Array] = {}
    qs: dict[float, dict[str, Array]] = {q: {} for q in quantiles}
    samples: dict[str, Array] = {}
    for name in nominal:
        vals = np.array([r.get(name, np.full(np.shape(nominal[name]), math.nan)) for r in good],
                        float)
        samples[name] = vals
        with warnings.catch_warnings():  # an output that is NaN in every draw stays NaN
            warnings.simplefilter("ignore", RuntimeWarning)
            mean[name] = np.nanmean(vals, axis=0)
            std[name] = (np.nanstd(vals, axis=0, ddof=1) if len(good) > 1
                         else np.zeros_like(mean[name]))
            for q in quantiles:
                qs[q][name] = np.nanquantile(vals, q, axis=0)
    return Propagation("monte_carlo", nominal, mean, std, qs, p.names, n_samples=n,
                       failures=failures, seed=seed, samples=samples if keep else None)
