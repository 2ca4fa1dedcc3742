"""Choosing the terms of a surface from the data (``--terms auto``): forward selection scored
on held-out time blocks.

Candidates (:data:`CANDIDATES`) are added one at a time to a base model (``linear``).  Each
model is scored by cross-validation over contiguous time blocks -- fit on all blocks but one,
predict the one left out -- because neighbouring samples of a record are correlated and a
random split would let a model fit the noise it is then tested on.  The score of a model with
``p`` parameters and held-out residual sum of squares ``RSS`` over ``n`` samples is

    BIC = n ln(RSS / n) + p ln(n),

and an addition is accepted only when it lowers the BIC *and* cuts the held-out rms by at
least ``min_improvement`` (1 % by default): with 10^5 samples the BIC alone would accept a
term that explains a thousandth of the residual, a systematic error of the instruments rather
than a mechanism of the joint.

Examples
--------
>>> import numpy as np
>>> t = np.linspace(0.0, 8.0, 8001)
>>> x = 2e-3 * np.sin(np.pi * t / 8) * np.sin(2 * np.pi * 5 * t)
>>> v = np.gradient(x, t)
>>> f = 9000 * x + 4.0 * np.sign(v) + np.random.default_rng(0).normal(0, 0.2, t.size)
>>> sel = select_terms(x, v, f, candidates=("coulomb", "cubic"))
>>> sel.terms
('linear', 'coulomb')
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from joints.errors import InputError, NumericalError
from joints.identify.fit import fit_surface, resolve_terms
from joints.laws.base import TERM_TYPES

Array = NDArray[np.float64]

#: term types tried on top of the base model: every registered memoryless law as often as its
#: ``AUTO`` allows (Coulomb twice: a rig rubs in more than one place), first occurrences first.
#: Laws with memory cannot be fitted to a map: ``MEMORY_CANDIDATES`` are tried by the
#: simulation-error refinement when the memory diagnostic finds the map not single-valued.
CANDIDATES: tuple[str, ...] = tuple(
    cls.type for rnd in range(max(c.AUTO for c in TERM_TYPES.values()))
    for cls in TERM_TYPES.values() if cls.AUTO > rnd and not cls.N_STATES)
MEMORY_CANDIDATES: tuple[str, ...] = tuple(
    cls.type for cls in TERM_TYPES.values() if cls.AUTO and cls.N_STATES)
#: held-out cut of the rms an added term must make
MIN_IMPROVEMENT = 0.01
#: contiguous time blocks of the cross-validation
N_FOLDS = 4
#: selection runs on at most this many (evenly strided) samples: it compares models, the
#: final fit uses every sample
MAX_SAMPLES = 20_000


@dataclass(frozen=True)
class Candidate:
    """One model scored on held-out data.

    Parameters
    ----------
    terms : tuple of str   term types of the model
    rms : float  [N]       held-out root mean square residual (inf when the fit failed)
    bic : float            ``n ln(RSS/n) + p ln(n)`` on the held-out residual
    n_params : int         parameters fitted (linear and nonlinear; the mass counts)
    step : int             forward-selection step at which it was tried (0: the base)
    note : str             why it failed, when it did
    """

    terms: tuple[str, ...]
    rms: float
    bic: float
    n_params: int
    step: int
    note: str = ""

    @property
    def label(self) -> str:
        """``"linear + coulomb"``."""
        return " + ".join(self.terms)


@dataclass(frozen=True)
class Selection:
    """The chosen terms, every model tried with its score, and why the winner won.

    Parameters
    ----------
    terms : tuple of str          the winner's term types
    ranking : tuple of Candidate  every model tried, best (lowest BIC) first
    path : tuple of Candidate     the accepted models in order, base first
    explanation : str             the reasoning in words
    n : int                       samples scored
    n_folds : int
    min_improvement : float
    """

    terms: tuple[str, ...]
    ranking: tuple[Candidate, ...]
    path: tuple[Candidate, ...]
    explanation: str
    n: int
    n_folds: int
    min_improvement: float

    def to_dict(self) -> dict[str, object]:
        """JSON-ready form."""
        return {"terms": list(self.terms), "explanation": self.explanation, "n": self.n,
                "n_folds": self.n_folds, "min_improvement": self.min_improvement,
                "ranking": [{"terms": list(c.terms), "heldout_rms": _finite(c.rms),
                             "bic": _finite(c.bic), "n_params": c.n_params, "step": c.step,
                             "note": c.note} for c in self.ranking]}


def _move(terms: tuple[str, ...], cand: str) -> tuple[str, ...] | None:
    """The model a candidate makes of ``terms``: added, or in place of the law it refines
    (None when that law is not in the model)."""
    refines = TERM_TYPES[cand].REFINES
    if refines is None:
        return terms + (cand,)
    if refines not in terms:
        return None
    i = terms.index(refines)
    return terms[:i] + (cand,) + terms[i + 1:]


def _added(old: tuple[str, ...], new: tuple[str, ...]) -> str:
    """The candidate that made ``new`` of ``old``."""
    extra = list(new)
    for t in old:
        if t in extra:
            extra.remove(t)
    return extra[0]


def _verb(old: tuple[str, ...], new: tuple[str, ...]) -> str:
    added = _added(old, new)
    refines = TERM_TYPES[added].REFINES
    return f"{refines} -> {added}" if refines is not None and len(new) == len(old) else f"+ {added}"


def _finite(x: float) -> float | None:
    return float(x) if math.isfinite(x) else None


def _score(terms: tuple[str, ...], x: Array, v: Array, f: Array, a: Array | None,
           folds: Sequence[slice], step: int) -> Candidate:
    n = x.size
    sq = 0.0
    n_params = 0
    for k, test in enumerate(folds):
        train = np.ones(n, bool)
        train[test] = False
        try:
            fit = fit_surface(x[train], v[train], f[train], terms,
                              a=None if a is None else a[train])
        except (NumericalError, InputError) as exc:
            return Candidate(terms, math.inf, math.inf, 0, step, f"fold {k + 1}: {exc}")
        bad = [p for p in (t.problem() for t in fit.surface.terms) if p]
        if bad:
            return Candidate(terms, math.inf, math.inf, 0, step, f"fold {k + 1}: {bad[0]}")
        n_params = len(fit.names)
        pred = fit.predict(x[test], v[test], None if a is None else a[test])
        r = f[test] - pred
        sq += float(r @ r)
    rms = math.sqrt(sq / n)
    bic = n * math.log(max(sq, 1e-300) / n) + n_params * math.log(n)
    return Candidate(terms, rms, bic, n_params, step)


def select_terms(x: ArrayLike, v: ArrayLike, f: ArrayLike, *, a: ArrayLike | None = None,
                 candidates: Sequence[str] = CANDIDATES, base: Sequence[str] = ("linear",),
                 n_folds: int = N_FOLDS, min_improvement: float = MIN_IMPROVEMENT,
                 max_samples: int = MAX_SAMPLES) -> Selection:
    """Choose the terms of a surface by forward selection on held-out time blocks.

    Parameters
    ----------
    x, v : array (n,)  [m], [m/s]   state samples in time order
    f : array (n,)  [N]             net force (or the applied force, with ``a``)
    a : array (n,), optional  [m/s^2]  acceleration: the mass is fitted with every model
    candidates : sequence of str    term types to try adding (a type listed twice may be
                                    added twice)
    base : sequence of str          terms every model has (default: linear)
    n_folds : int                   contiguous time blocks (>= 2)
    min_improvement : float         relative cut of the held-out rms an addition must make
    max_samples : int               strided subsample used for the comparison

    Returns
    -------
    Selection
    """
    xa, va, fa = (np.asarray(z, float) for z in (x, v, f))
    aa = None if a is None else np.asarray(a, float)
    resolve_terms(list(base) + list(candidates))  # unknown names fail here, by name
    if isinstance(n_folds, bool) or not isinstance(n_folds, int) or n_folds < 2:
        raise InputError(f"select_terms: n_folds must be an integer >= 2, got {n_folds!r}")
    if not (0.0 <= min_improvement < 1.0):
        raise InputError(f"select_terms: min_improvement must be in [0, 1), got {min_improvement!r}")
    if xa.size < 20 * n_folds:
        raise InputError(f"select_terms: {xa.size} samples are too few to hold out "
                         f"{n_folds} blocks (need >= {20 * n_folds})")
    stride = max(1, xa.size // max_samples)
    xs, vs, fs = xa[::stride], va[::stride], fa[::stride]
    as_ = None if aa is None else aa[::stride]
    n = xs.size
    bounds = np.linspace(0, n, n_folds + 1).astype(int)
    folds = [slice(b0, b1) for b0, b1 in zip(bounds[:-1], bounds[1:], strict=True)]

    current = _score(tuple(base), xs, vs, fs, as_, folds, 0)
    if not math.isfinite(current.rms):
        raise NumericalError(f"select_terms: the base model {current.label} cannot be fitted "
                             f"({current.note})")
    tried = [current]
    path = [current]
    remaining = [c for c in candidates if c not in base]
    lines = [f"held-out rms over {n_folds} contiguous time blocks of {n} samples: "
             f"{current.label} {current.rms:.4g} N"]
    step = 0
    stop = "every candidate was added"
    # below this the residual is rounding, and "improvements" on it are rounding too
    floor = 1e-9 * float(np.std(fs))
    while remaining:
        if current.rms <= floor:
            stop = f"{current.label} already fits to rounding error"
            break
        step += 1
        scored = [_score(moved, xs, vs, fs, as_, folds, step)
                  for c in dict.fromkeys(remaining)  # a repeated type is one model per step
                  if (moved := _move(current.terms, c)) is not None]
        if not scored:
            stop = "no candidate applies to the model"
            break
        tried.extend(scored)
        best = min(scored, key=lambda c: c.bic)
        gain = 1.0 - best.rms / current.rms if math.isfinite(best.rms) else -math.inf
        if not math.isfinite(best.bic):
            stop = "no candidate could be fitted"
            break
        added = _added(current.terms, best.terms)
        if best.bic < current.bic and gain >= min_improvement:
            lines.append(f"{_verb(current.terms, best.terms)}: {best.rms:.4g} N ({-100 * gain:+.1f} %, "
                         f"BIC {best.bic - current.bic:+.4g})")
            current = best
            path.append(best)
            remaining.remove(added)
            continue
        why = []
        if gain < min_improvement:
            why.append(f"{-100 * gain:+.2f} % rms, needs {-100 * min_improvement:.1f} %")
        if best.bic >= current.bic:
            why.append(f"BIC {best.bic - current.bic:+.4g}, needs < 0")
        verb = _verb(current.terms, best.terms)
        kind = "addition" if verb.startswith("+") else "change"
        stop = f"the best next {kind}, {verb}, earned too little ({'; '.join(why)})"
        break
    ranking = tuple(sorted(tried, key=lambda c: (c.bic, c.n_params)))
    explanation = (f"chose {current.label}. " + "; ".join(lines) + f". Stopped: {stop}.")
    return Selection(current.terms, ranking, tuple(path), explanation, n, n_folds,
                     float(min_improvement))
