"""Choosing the terms of a surface from the data (``--terms auto``): forward selection scored
on held-out time blocks.

Candidates (:data:`CANDIDATES`) are added one at a time to a base model (``linear``).  Each
model is scored by cross-validation over contiguous time blocks -- fit on all blocks but one,
predict the one left out -- because neighbouring samples of a record are correlated and a
random split would let a model fit the noise it is then tested on.  The folds are computed
from the blocks' Gram matrices (:mod:`joints.identify.heldout`, the scorer the effect library
uses too), never by refitting on the samples.  A model's nonlinear parameters (a Coulomb
microslip, a deadband gap, a Stribeck velocity) are fitted once to all the samples scored
(:func:`joints.identify.fit.fit_surface`, the added term searched from the data's scale, the
others started from their values in the accepted model) and held through the folds, where
the linear parameters are refitted.  The score of a model with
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
from joints.identify.fit import COND_LIMIT, fit_surface, resolve_terms
from joints.identify.heldout import BlockGram, solve
from joints.laws.base import TERM_TYPES, Term, term_labels

Array = NDArray[np.float64]

#: term types tried on top of the base model: every registered memoryless law as often as its
#: ``AUTO`` allows (Coulomb twice: a rig rubs in more than one place), first occurrences first.
#: Laws with memory cannot be fitted to a map: ``MEMORY_CANDIDATES`` are fitted along the
#: measured path and scored on held-out blocks (``joints.identify.memory.compare_memory``, the
#: laws of ``candidate_laws`` for the kind the memory diagnostic names) when the map is not
#: single-valued.
CANDIDATES: tuple[str, ...] = tuple(
    cls.type for rnd in range(max(c.AUTO for c in TERM_TYPES.values()))
    for cls in TERM_TYPES.values() if cls.AUTO > rnd and not cls.N_STATES)
MEMORY_CANDIDATES: tuple[str, ...] = tuple(
    cls.type for cls in TERM_TYPES.values() if cls.AUTO and cls.N_STATES)
#: held-out cut of the rms an added term must make
MIN_IMPROVEMENT = 0.01
#: the candidates' nonlinear polish stops at this gain in the residual sum of squares (a
#: change of 5e-5 in the rms, 200 times below MIN_IMPROVEMENT)
SELECT_POLISH_GAIN = 1e-4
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


@dataclass(frozen=True, eq=False)
class _Data:
    """The (strided) samples a selection scores models on, and their held-out blocks."""

    x: Array
    v: Array
    f: Array
    a: Array | None
    spans: tuple[slice, ...]


def _columns(terms: Sequence[Term], d: _Data) -> tuple[Array, list[str], list[int | None]]:
    """The linear columns of ``terms`` (and the mass), their labels, and the term of each."""
    cols: list[Array] = []
    owner: list[int | None] = []
    for i, t in enumerate(terms):
        B = t.basis(d.x, d.v)
        cols.append(B)
        owner += [i] * B.shape[1]
    if d.a is not None:
        cols.append(d.a[:, None])
        owner.append(None)
    labels = [f"{lb}.{p}" for lb, t in zip(term_labels(terms), terms, strict=True)
              for p in t.LINEAR] + (["mass"] if d.a is not None else [])
    return np.concatenate(cols, axis=1), labels, owner


def _fit_nonlinear(terms: list[Term], i: int, d: _Data) -> list[Term] | str:
    """The model's nonlinear parameters fitted once to every sample scored.

    The term just added (``terms[i]``) is searched from the data's scale as
    :func:`joints.identify.fit.fit_surface` searches a type; the others start from their
    values in the accepted model, and all are polished together.  Their values are then held
    through the folds, where only the linear parameters are refitted (from block sums).
    Returns the terms, or why the fit failed.
    """
    if not any(t.nonlinear_params for t in terms):
        return terms
    spec: list[Term | type[Term]] = [type(t) if j == i else t for j, t in enumerate(terms)]
    try:
        # the polish stops where it gains less than SELECT_POLISH_GAIN of the residual:
        # the held-out scores that choose a model move by less than that, far below the
        # improvement an addition must earn; the chosen model is fitted again in full
        fit = fit_surface(d.x, d.v, d.f, spec, a=d.a, uncertainty=False,
                          polish_gain=SELECT_POLISH_GAIN)
    except (NumericalError, InputError) as exc:
        return str(exc)
    return [t.replace(**{p: getattr(ft, p) for p in t.nonlinear_params})
            for t, ft in zip(terms, fit.surface.terms, strict=True)]


def _score(terms: Sequence[Term], d: _Data, step: int, new: int | None = None) -> Candidate:
    """Held-out score of a model whose nonlinear parameters are set, from block sums.

    Each block is predicted by the linear parameters fitted to the others
    (:class:`joints.identify.heldout.BlockGram`); as in :func:`joints.identify.fit.fit_surface`,
    a parameter that must be >= 0 and comes out negative in a fold is held at 0 there, and a
    fold whose fit does not describe its mechanism (``Term.problem``) fails the model, and so
    does a fold that holds every parameter of the term just added (``new``) at 0: there the
    model is the one without it.
    """
    types = tuple(t.type for t in terms)
    A, labels, owner = _columns(terms, d)
    gram = BlockGram.of(A, d.f, d.spans)
    Gt = gram.G.sum(0)
    zero = [labels[j] for j in np.flatnonzero(np.diag(Gt) <= 0)]
    if zero:
        return Candidate(types, math.inf, math.inf, 0, step,
                         f"column(s) {zero} are zero over the data")
    dg = np.sqrt(np.diag(Gt))
    ev = np.linalg.eigvalsh(Gt / np.outer(dg, dg))
    cond = math.sqrt(ev[-1] / ev[0]) if ev[0] > 0 else math.inf
    if not cond < COND_LIMIT:
        return Candidate(types, math.inf, math.inf, 0, step,
                         f"the columns are nearly collinear (condition number {cond:.3g})")
    nonneg = np.array([o is not None and p in terms[o].NONNEGATIVE
                       for o, p in zip(owner, (lb.partition(".")[2] for lb in labels),
                                       strict=True)])
    K, P = len(d.spans), A.shape[1]
    coefs = np.zeros((K, P))
    active_last = np.ones(P, bool)
    for b in range(K):
        active = np.ones(P, bool)
        while True:
            sub = gram.subset(active)
            Gb, gb = sub.G.sum(0) - sub.G[b], sub.g.sum(0) - sub.g[b]
            c = np.zeros(P)
            c[active] = solve(Gb, gb)
            neg = np.flatnonzero(nonneg & active & (c < 0))
            if neg.size == 0:
                break
            active[neg[0]] = False
            if not active.any():
                return Candidate(types, math.inf, math.inf, 0, step,
                                 f"fold {b + 1}: every parameter was held at 0")
        if new is not None and not any(active[j] for j, o in enumerate(owner) if o == new):
            return Candidate(types, math.inf, math.inf, 0, step,
                             f"fold {b + 1}: every parameter of the added {terms[new].type} "
                             "came out negative and was held at 0 (the data show no such "
                             "effect)")
        coefs[b] = c
        active_last = active
        values = c / gram.scale
        for i, t in enumerate(terms):
            lin = {p: float(values[j]) for j, (o, p) in enumerate(
                zip(owner, (lb.partition(".")[2] for lb in labels), strict=True)) if o == i}
            try:
                bad = t.replace(**lin).problem()
            except InputError as exc:
                bad = str(exc)
            if bad:
                return Candidate(types, math.inf, math.inf, 0, step, f"fold {b + 1}: {bad}")
    sq = gram.sse(coefs)
    if gram.cancels(sq):   # a fit to rounding: the sums cancel, so take the samples
        r = gram.residual(A, d.f, coefs)
        sq = float(r @ r)
    n = d.x.size
    # parameters fitted: the linear ones left free, the nonlinear ones of terms that kept any
    kept = {owner[j] for j in np.flatnonzero(active_last)}
    n_params = int(active_last.sum()) + sum(len(t.nonlinear_params) for i, t in
                                            enumerate(terms) if i in kept)
    rms = math.sqrt(sq / n)
    bic = n * math.log(max(sq, 1e-300) / n) + n_params * math.log(n)
    return Candidate(types, rms, bic, n_params, step)


def _start(base: Sequence[str], d: _Data) -> list[Term]:
    """The base model's terms; nonlinear parameters fitted to every sample scored."""
    terms, _ = resolve_terms(list(base))
    if any(t.nonlinear_params for t in terms):
        fit = fit_surface(d.x, d.v, d.f, list(base), a=d.a, uncertainty=False)
        terms = list(fit.surface.terms)
    return terms


def _move_terms(terms: list[Term], cand: str) -> tuple[list[Term], int] | None:
    """The model ``cand`` makes of ``terms`` and the index of its new term: added, or in
    place of the law it refines."""
    cls = TERM_TYPES[cand]
    refines = cls.REFINES
    if refines is None:
        return terms + [cls()], len(terms)
    types = [t.type for t in terms]
    if refines not in types:
        return None
    i = types.index(refines)
    return terms[:i] + [cls()] + terms[i + 1:], i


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
    folds = tuple(slice(int(b0), int(b1)) for b0, b1 in zip(bounds[:-1], bounds[1:], strict=True))
    d = _Data(xs, vs, fs, as_, folds)

    try:
        cur_terms = _start(base, d)
    except (NumericalError, InputError) as exc:
        raise NumericalError(f"select_terms: the base model {' + '.join(base)} cannot be "
                             f"fitted ({exc})") from None
    current = _score(cur_terms, d, 0)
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
        scored = []
        models = {}
        for c in dict.fromkeys(remaining):   # a repeated type is one model per step
            moved = _move_terms(cur_terms, c)
            if moved is None:
                continue
            terms = _fit_nonlinear(*moved, d)
            if isinstance(terms, str):
                scored.append(Candidate(tuple(t.type for t in moved[0]), math.inf, math.inf, 0,
                                        step, terms))
                continue
            cand = _score(terms, d, step, moved[1])
            models[id(cand)] = terms
            scored.append(cand)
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
            cur_terms = models[id(best)]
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
