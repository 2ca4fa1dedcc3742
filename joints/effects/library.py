"""The library of candidate effects a joint model may be missing: signature, fit, held-out score.

A residual force-state map (:mod:`joints.identify.residual`) shows *where* a model fails; the shape of
the residual names *what* is missing.  Each :class:`Effect` of :data:`LIBRARY` carries the
signature a person looks for in the map (the paper's Figs. 3, 4, 9, 10, 12) and is fitted to
the data by least squares:

=====================  ===========================================  ===========================
effect (term type)     signature in the residual map                fitted law [N]
=====================  ===========================================  ===========================
``coulomb``            a step across v = 0 (Fig. 4, 10)             fc clip(v / v_slip, -1, 1)
``cubic``              a cubic in x, flat in v (Fig. 3, 11)         k3 x^3
``deadband``           flat inside a gap, then steep (Fig. 12)      k (x -+ gap) + c v, |x| > gap
``quadratic_damping``  a slope in v that grows with abs(v)          c2 v abs(v)
``quadratic_stiffness``  a parabola in x: an asymmetric spring      k2 x^2
``constant``           a uniform offset (preload, sensor zero)      f0
``linear``             a plane (a spring or damper left out)        k x + c v
``maxwell``            no single surface: a loop in the force-      k z, dz/dt = v - z / tau
                       displacement projection, a stiffness rising  (air-spring compressibility,
                       with frequency (memory; Table 2)             Maxwell element)
=====================  ===========================================  ===========================

Scoring (:func:`rank_effects`).  The model's existing terms are *refitted together with* each
candidate, so that a candidate is credited only with what the existing terms cannot absorb.
The record is cut into ``folds`` contiguous time blocks (neighbouring samples are
correlated, so random splits would leak); each block is predicted from a fit to the others.
With ``S0`` the held-out sum of squares of the refitted model and ``S1`` with the candidate,

    gain  = 1 - S1 / S0                                  (held-out residual variance explained)
    score = n_eff ln(S1 / S0) + p ln(n_eff)              (held-out BIC change; < 0 is better)

where ``p`` counts the candidate's parameters (linear and nonlinear) and ``n_eff = n / tau``
the effectively independent samples (``tau`` the integrated autocorrelation time of the
held-out residual the best-fitting candidate leaves, the closest thing to noise; one
``n_eff`` for all candidates, so that their scores compare).  A candidate *earns its place*
when ``score < 0`` and ``gain >= min_gain``; when none does, nothing explains the residual
better than noise.

Examples
--------
>>> import numpy as np
>>> from joints.laws.surface import Surface
>>> from joints.laws.terms import Coulomb, Linear
>>> t = np.linspace(0.0, 4.0, 8001)
>>> x = 0.01 * np.sin(2 * np.pi * 3 * t) * np.sin(np.pi * t / 4)
>>> v = np.gradient(x, t)
>>> truth = Surface((Linear(k=8000.0, c=4.0), Coulomb(fc=3.0)))
>>> noise = np.random.default_rng(1).normal(0.0, 0.2, t.size)
>>> ranking = rank_effects(x, v, truth.force(x, v) + noise, Surface((Linear(k=8000.0),)), t=t)
>>> ranking.winner.effect.type, round(ranking.winner.params["fc"], 1)
('coulomb', 3.0)
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.optimize import minimize_scalar

from joints.errors import InputError
from joints.identify.heldout import BlockGram, block_spans, column_scale
from joints.laws.surface import Surface
from joints.laws.table import Table
from joints.laws.terms import TERM_TYPES, Term

Array = NDArray[np.float64]

#: default number of contiguous time blocks for the held-out score
DEFAULT_FOLDS = 5
#: default smallest share of the held-out residual variance a candidate must explain: below
#: 2 % an effect changes the simulated response by less than the scatter of a repeated test
DEFAULT_MIN_GAIN = 0.02


@dataclass(frozen=True)
class Effect:
    """One candidate effect of the library.

    Parameters
    ----------
    type : str        the term type as in the joint file (``"coulomb"``), or ``"maxwell"``
    name : str        what a person calls it
    signature : str   what it looks like in a residual force-state map
    addable : bool    True when a joint file's surface can hold it (memoryless);
                      memory effects need an augmented state and can only be named
    """

    type: str
    name: str
    signature: str
    addable: bool = True
    default: bool = True

    @property
    def params(self) -> tuple[str, ...]:
        """Names of the parameters fitted for this effect."""
        if self.type == "maxwell":
            return MaxwellElement.PARAMS
        return TERM_TYPES[self.type].PARAMS


#: the candidate effects: every registered law with an effect entry (``joints.laws``), and
#: the memory effects that can be named but not yet added
LIBRARY: tuple[Effect, ...] = (
    *(Effect(cls.type, cls.EFFECT.name, cls.EFFECT.signature, default=cls.EFFECT.default)
      for cls in TERM_TYPES.values() if cls.EFFECT is not None and not cls.N_STATES),
    Effect("maxwell", "memory effect (air-spring compressibility, Maxwell element)",
           "no single surface: a loop in the force-displacement projection and a stiffness "
           "that rises with the drive frequency", addable=False),
)


def effect(type_: str) -> Effect:
    """The library effect of a term type (``"coulomb"``, ``"maxwell"``, ...)."""
    for e in LIBRARY:
        if e.type == type_:
            return e
    raise InputError(f"unknown effect {type_!r} (known: {', '.join(e.type for e in LIBRARY)})")


@dataclass(frozen=True)
class MaxwellElement:
    """A spring ``k`` in series with a damper ``c`` (the air dashpot's compressibility).

    ``f = k z``,  ``dz/dt = v - z / tau``,  ``tau = c / k``.  Its equivalent stiffness rises
    with the drive frequency ``w``: ``k_eff = k (w tau)^2 / (1 + (w tau)^2)``.  It has an
    internal state, so it is not a force-state surface; :func:`rank_effects` can name it but
    it cannot be added to a joint file.

    Parameters
    ----------
    k : float  [N/m]     series spring
    c : float  [N s/m]   damper
    """

    PARAMS = ("k", "c")
    k: float
    c: float

    @property
    def tau(self) -> float:
        """Relaxation time ``c / k`` [s]."""
        return self.c / self.k if self.k != 0 else math.inf

    @property
    def params(self) -> dict[str, float]:
        """Parameter values by name."""
        return {"k": self.k, "c": self.c}

    def force(self, t: ArrayLike, x: ArrayLike) -> Array:
        """Force [N] along a displacement history ``x(t)`` [m] starting relaxed (z(t0) = 0)."""
        return self.k * _maxwell_state(np.asarray(t, float), np.asarray(x, float), self.tau)


def _maxwell_state(t: Array, x: Array, tau: float) -> Array:
    """Spring elongation ``z = x - y`` of a Maxwell element relaxed at ``t[0]``.

    The damper's end follows ``dy/dt = (x - y) / tau`` (a first-order low-pass of x, so
    ``dz/dt = v - z / tau``), stepped exactly for x linear between samples:
    ``y[n+1] = e y[n] + (1 - b) x[n+1] + (b - e) x[n]``, ``e = exp(-dt/tau)``,
    ``b = tau (1 - e) / dt``.  Built from x, not v: a state integrated from a measured
    velocity would be a *cleaner* displacement than the measured one and could explain the
    spring's share of the displacement noise as a memory effect; from x it carries the same
    noise as the spring's own column.
    """
    if not math.isfinite(tau) or tau <= 0:
        return np.zeros_like(x)
    from scipy.signal import lfilter

    dt = float(np.median(np.diff(t)))
    e = math.exp(-dt / tau)
    b = tau * (1.0 - e) / dt
    # start relaxed, y[0] = x[0]: filter the deviation from x[0]
    x0 = x - x[0]
    y = lfilter([1.0 - b, b - e], [1.0, -e], x0)
    # lfilter takes x0[-1] = 0 = x0[0]: consistent with the relaxed start, no correction
    return x0 - y


# -- the states as regressors --------------------------------------------------------------

#: a frequency carries motion when its power stands this far above the noise floor
SIGNAL_OVER_FLOOR = 10.0
#: the low-pass cut-off is this multiple of the highest such frequency
CUTOFF_MARGIN = 2.0


def smooth_states(t: ArrayLike, x: ArrayLike, v: ArrayLike) -> tuple[Array, Array, float | None]:
    """Zero-phase low-pass of the measured states above the band where they carry motion.

    The states are the regressors of every fit.  Their measurement noise biases a fit
    (errors in variables) and, worse for naming, lets a candidate built on *filtered*
    states -- the Maxwell element's state is a filtered velocity -- explain the share
    ``k * noise(x)`` of the residual as if it were a memory effect.  Above the band where
    the motion stands over its noise floor the states carry only noise, so they are
    low-passed there: the floor is the median Welch power over the top quarter of the band,
    ``f_sig`` the highest frequency with power above ``SIGNAL_OVER_FLOOR`` times the floor
    (of x or v), and the cut-off ``CUTOFF_MARGIN * f_sig`` (4th-order Butterworth run
    forward and backward: no phase shift).  Nothing is done when the cut-off would be above
    half the Nyquist frequency (no clear floor) or the record is not uniformly sampled.

    Parameters
    ----------
    t : array (n,)  [s]
    x : array (n,)  [m]
    v : array (n,)  [m/s]

    Returns
    -------
    (x, v, cutoff)   the smoothed states and the cut-off [Hz] (None: unchanged)
    """
    from scipy.signal import butter, sosfiltfilt, welch

    ta, xa, va = (np.asarray(a, dtype=float) for a in (t, x, v))
    dt = np.diff(ta)
    if ta.size < 256 or np.max(np.abs(dt - dt.mean())) > 1e-6 * dt.mean():
        return xa, va, None
    fs = 1.0 / float(dt.mean())
    f_sig = 0.0
    for s in (xa, va):
        f, P = welch(s - s.mean(), fs=fs, nperseg=min(4096, s.size // 4))
        floor = float(np.median(P[f > 0.75 * f[-1]]))
        above = np.flatnonzero(P > SIGNAL_OVER_FLOOR * floor)
        if floor <= 0 or above.size == 0:
            return xa, va, None
        f_sig = max(f_sig, float(f[above[-1]]))
    cutoff = CUTOFF_MARGIN * f_sig
    if cutoff >= 0.25 * fs:
        return xa, va, None
    sos = butter(4, cutoff, fs=fs, output="sos")
    return sosfiltfilt(sos, xa), sosfiltfilt(sos, va), cutoff


# -- data and design matrix -------------------------------------------------------------


def _arr1(a: ArrayLike, name: str, n: int | None = None) -> Array:
    out = np.asarray(a, dtype=float)
    if out.ndim != 1:
        raise InputError(f"{name} must be 1-D (time first), got shape {out.shape}")
    if n is not None and out.size != n:
        raise InputError(f"{name} has {out.size} samples, x has {n}")
    if not np.all(np.isfinite(out)):
        raise InputError(f"{name} contains NaN or inf (first at sample "
                         f"{int(np.flatnonzero(~np.isfinite(out))[0])})")
    return out


@dataclass(frozen=True, eq=False)
class _Problem:
    """The data a candidate is fitted to: ``y ~ X0 p0 + X_candidate p``."""

    x: Array
    v: Array
    t: Array
    y: Array                   # force left to explain by the refitted columns [N]
    X0: Array                  # (n, p0) columns of the existing linear parameters
    names0: tuple[str, ...]    # their names: "term{i}.{param}" or an extra column's name
    folds: int
    spans: tuple[slice, ...]   # the contiguous held-out blocks (time is increasing)
    gram0: BlockGram           # block sums of the existing columns (scaled to unit rms)
    X0s: Array                 # the existing columns scaled as in gram0


def _problem(x: ArrayLike, v: ArrayLike, force: ArrayLike, model: Surface | Table | None,
             t: ArrayLike | None, columns: Mapping[str, ArrayLike] | None,
             folds: int) -> _Problem:
    xa = _arr1(x, "x")
    n = xa.size
    va = _arr1(v, "v", n)
    ya = _arr1(force, "force", n)
    ta = np.arange(n, dtype=float) if t is None else _arr1(t, "t", n)
    if n < 4 * folds:
        raise InputError(f"need at least {4 * folds} samples for {folds} held-out blocks, got {n}")
    if isinstance(folds, bool) or not isinstance(folds, (int, np.integer)) or folds < 2:
        raise InputError(f"folds must be an integer >= 2, got {folds!r}")
    if np.any(np.diff(ta) <= 0):
        raise InputError("t must be strictly increasing")
    cols: list[Array] = []
    names: list[str] = []
    if isinstance(model, Table):
        ya = ya - model.force(xa, va)   # a table is kept as it is: only a surface is refitted
    elif isinstance(model, Surface):
        for i, term in enumerate(model.terms):
            B = term.basis(xa, va)
            fixed = term.force(xa, va) - B @ np.array([getattr(term, p) for p in term.LINEAR])
            ya = ya - fixed   # a nonlinear parameter (gap, v_slip) is kept at its value
            for j, p in enumerate(term.LINEAR):
                cols.append(B[:, j])
                names.append(f"term{i}.{p}")
    elif model is not None:
        raise InputError(f"model must be a Surface, a Table or None, got {type(model).__name__}")
    for name, col in (columns or {}).items():
        cols.append(_arr1(col, f"column {name!r}", n))
        names.append(str(name))
    X0 = np.column_stack(cols) if cols else np.zeros((n, 0))
    spans = block_spans(ta, folds)
    s0 = column_scale(X0)
    gram0 = BlockGram.of(X0, ya, spans, s0)
    return _Problem(xa, va, ta, ya, X0, tuple(names), int(folds), spans, gram0, X0 / s0)


def _candidate_columns(eff: Effect, nl: float | None, p: _Problem) -> Array:
    """Columns of the candidate's linear parameters for nonlinear parameter value ``nl``."""
    if eff.type == "maxwell":
        assert nl is not None  # the relaxation time is maxwell's searched parameter
        return _maxwell_state(p.t, p.x, float(nl))[:, None]
    return _term_with_nl(TERM_TYPES[eff.type], nl).basis(p.x, p.v)


def _term_with_nl(cls: type[Term], nl: float | None) -> Term:
    name = cls.search_param()
    if name is None or nl is None:
        return cls()
    return cls(**{name: float(nl)})  # type: ignore[arg-type]  # PARAMS are the subclass fields


def _nl_name(eff: Effect) -> str | None:
    if eff.type == "maxwell":
        return "tau"
    return TERM_TYPES[eff.type].search_param()


def _nl_grid(eff: Effect, p: _Problem) -> Array | None:
    """Candidate values of the nonlinear parameter, spread over the data's own scale."""
    name = _nl_name(eff)
    if name is None:
        return None
    if name == "tau":
        dt = float(np.median(np.diff(p.t)))
        return np.geomspace(3.0 * dt, max((p.t[-1] - p.t[0]) / 20.0, 6.0 * dt), 30)
    grid = TERM_TYPES[eff.type].search_grid(p.x, p.v, p.t)
    if grid is None:
        raise InputError(f"effect {eff.type}: no search range for parameter {name!r}")
    return grid


# -- held-out least squares by blocks ------------------------------------------------------


@dataclass(frozen=True, eq=False)
class _CV:
    sse: float              # held-out sum of squares
    resid: Array            # held-out residual of every sample
    coef: Array             # fit on all data (scaled back)


def _cv(X: Array, y: Array, p: _Problem) -> _CV:
    """Held-out residual of ``y ~ X b``, each block predicted from a fit to the others
    (:class:`joints.identify.heldout.BlockGram`)."""
    gram = BlockGram.of(X, y, p.spans)
    resid = gram.residual(X, y)
    return _CV(float(resid @ resid), resid, gram.coef())


def _cv_sse(C: Array, p: _Problem) -> float:
    """Held-out sum of squares of ``y ~ [X0, C] b`` from block Gram matrices (fast search):
    the existing columns' blocks are formed once per problem, only the candidate's cross
    terms here."""
    return p.gram0.extended(p.X0s, C, p.y).sse()


def _tau_int(r: Array) -> float:
    """Integrated autocorrelation time of a series (>= 1): ``1 + 2 sum rho_k`` to the first
    negative ``rho_k`` (Sokal's initial positive sequence, simplified)."""
    r = r - r.mean()
    n = r.size
    if n < 4 or not np.any(r):
        return 1.0
    nfft = 1 << int(math.ceil(math.log2(2 * n)))
    R = np.fft.rfft(r, nfft)
    acf = np.fft.irfft(R * np.conj(R), nfft)[: min(n, 20000)]
    rho = acf / acf[0]
    neg = np.flatnonzero(rho[1:] <= 0)
    stop = int(neg[0]) + 1 if neg.size else rho.size
    return max(1.0, 1.0 + 2.0 * float(np.sum(rho[1:stop])))


# -- results -------------------------------------------------------------------------------


@dataclass(frozen=True)
class Candidate:
    """One fitted and scored candidate effect.

    Parameters
    ----------
    effect : Effect
    params : dict   fitted parameters of the effect [SI units of the term]
    term : Term or None   the fitted term (None for a memory effect or an invalid fit)
    rms_before : float  [N]   held-out residual rms of the refitted model without it
    rms_after : float  [N]    held-out residual rms with it
    gain : float     share of the held-out residual variance it explains, ``1 - S1/S0``
    score : float    held-out BIC change ``n_eff ln(S1/S0) + p ln(n_eff)`` (< 0: better)
    n_params : int   parameters the effect adds
    n_eff : float    effectively independent held-out samples
    earns_place : bool   ``score < 0`` and ``gain >= min_gain`` and a physical fit
    evidence : str   why, in words and numbers
    refit : dict     existing coefficients refitted together with it (``"term{i}.{param}"``,
                     extra columns such as ``"mass"``)
    valid : bool     False when the fit is not physical (e.g. a negative friction level)
    """

    effect: Effect
    params: dict[str, float]
    term: Term | None
    rms_before: float
    rms_after: float
    gain: float
    score: float
    n_params: int
    n_eff: float
    earns_place: bool
    evidence: str
    refit: dict[str, float] = field(default_factory=dict)
    valid: bool = True

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready form."""
        return {"effect": self.effect.type, "name": self.effect.name, "params": self.params,
                "rms_before": self.rms_before, "rms_after": self.rms_after, "gain": self.gain,
                "score": self.score, "n_params": self.n_params, "n_eff": self.n_eff,
                "earns_place": self.earns_place, "valid": self.valid, "addable": self.effect.addable,
                "evidence": self.evidence, "signature": self.effect.signature}


@dataclass(frozen=True)
class Ranking:
    """Candidates ranked by held-out score, best first.

    Parameters
    ----------
    candidates : tuple of Candidate   best (lowest score) first; invalid fits last
    rms_model : float  [N]   in-sample residual rms of the model as given
    rms_baseline : float  [N]   held-out residual rms of the refitted model (no new effect)
    baseline_refit : dict   the existing coefficients refitted on all data
    n : int   samples
    message : str   the verdict in one sentence
    """

    candidates: tuple[Candidate, ...]
    rms_model: float
    rms_baseline: float
    baseline_refit: dict[str, float]
    n: int
    message: str

    @property
    def winner(self) -> Candidate | None:
        """The best candidate if it earns its place, else None (nothing beats noise)."""
        if self.candidates and self.candidates[0].earns_place:
            return self.candidates[0]
        return None

    def table(self) -> str:
        """The ranking as a plain-text table a person reads."""
        lines = [f"{'rank':>4}  {'effect':20s} {'gain':>8s} {'score':>12s}  earns  evidence"]
        for i, c in enumerate(self.candidates, 1):
            lines.append(f"{i:4d}  {c.effect.type:20s} {100 * c.gain:7.2f}% {c.score:12.4g}  "
                         f"{'yes' if c.earns_place else 'no ':5s} {c.evidence}")
        return "\n".join(lines)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready form."""
        return {"message": self.message, "rms_model": self.rms_model,
                "rms_baseline": self.rms_baseline, "n": self.n,
                "winner": None if self.winner is None else self.winner.effect.type,
                "candidates": [c.to_dict() for c in self.candidates]}


def _evidence(eff: Effect, params: Mapping[str, float], p: _Problem) -> str:
    g = params
    if eff.type == "maxwell":
        tau = g["c"] / g["k"] if g["k"] else math.inf
        return (f"memory: series spring {g['k']:.3g} N/m relaxing in tau = {tau:.3g} s "
                f"(stiffness rises with frequency near 1/(2 pi tau) = {1 / (2 * math.pi * tau):.3g} Hz)")
    try:
        term = TERM_TYPES[eff.type](**params)  # type: ignore[arg-type]  # PARAMS are the subclass fields
    except InputError:
        return ""
    return term.evidence(p.x, p.v)


def _build(eff: Effect, nl: float | None, lin: Array) -> tuple[dict[str, float], Term | None,
                                                                str]:
    """Parameters and term from the nonlinear value and the linear coefficients."""
    if eff.type == "maxwell":
        k = float(lin[0])
        assert nl is not None  # the relaxation time is maxwell's searched parameter
        params = {"k": k, "c": k * float(nl)}
        ok = k > 0
        return params, None, "" if ok else "fitted series stiffness is not positive"
    cls = TERM_TYPES[eff.type]
    params = {q: 0.0 for q in cls.PARAMS}
    for q, val in zip(cls.LINEAR, lin, strict=True):
        params[q] = float(val)
    nlname = _nl_name(eff)
    if nlname is not None:
        assert nl is not None  # an effect with a searched parameter was fitted with one
        params[nlname] = float(nl)
    try:
        term = cls(**params)  # type: ignore[arg-type]  # PARAMS are the subclass fields
    except InputError as exc:   # e.g. fc < 0: the data want the opposite of friction
        return params, None, str(exc)
    problem = term.problem()
    return params, (None if problem else term), problem


@dataclass(frozen=True, eq=False)
class _Fitted:
    eff: Effect
    nl: float | None
    res: _CV
    n_params: int


def _fit_candidate(eff: Effect, p: _Problem) -> _Fitted:
    """Fit a candidate with the existing columns; a nonlinear parameter by held-out search."""
    grid = _nl_grid(eff, p)

    def held_out(nl: float | None) -> _CV:
        Xc = _candidate_columns(eff, nl, p)
        return _cv(np.column_stack([p.X0, Xc]), p.y, p)

    def sse(nl: float) -> float:
        return _cv_sse(_candidate_columns(eff, nl, p), p)

    if grid is None:
        return _Fitted(eff, None, held_out(None), len(TERM_TYPES[eff.type].LINEAR))
    sses = [sse(val) for val in grid]
    i = int(np.argmin(sses))
    lo, hi = grid[max(i - 1, 0)], grid[min(i + 1, grid.size - 1)]
    best_nl = float(grid[i])
    if hi > lo:
        opt = minimize_scalar(sse, bounds=(lo, hi),
                              method="bounded", options={"xatol": 1e-3 * (hi - lo)})
        if opt.fun < sses[i]:
            best_nl = float(opt.x)
    res = held_out(best_nl)
    return _Fitted(eff, best_nl, res, res.coef.size - p.X0.shape[1] + 1)


def _score(f: _Fitted, p: _Problem, base: _CV, n_eff: float, min_gain: float) -> Candidate:
    """Score a fitted candidate with a common ``n_eff`` (so that scores compare)."""
    p0 = p.X0.shape[1]
    params, term, problem = _build(f.eff, f.nl, f.res.coef[p0:])
    ratio = f.res.sse / base.sse if base.sse > 0 else 1.0
    gain = 1.0 - ratio
    score = n_eff * math.log(max(ratio, 1e-300)) + f.n_params * math.log(n_eff)
    valid = not problem
    evidence = _evidence(f.eff, params, p) if valid else f"not physical: {problem}"
    rb = math.sqrt(base.sse / p.y.size)
    ra = math.sqrt(f.res.sse / p.y.size)
    evidence += f"; held-out residual rms {rb:.3g} -> {ra:.3g} N"
    earns = valid and score < 0 and gain >= min_gain
    refit = {name: float(c) for name, c in zip(p.names0, f.res.coef[:p0], strict=True)}
    return Candidate(f.eff, params, term, rb, ra, gain, score, f.n_params, n_eff, earns,
                     evidence, refit, valid)


def _score_all(fitted: Sequence[_Fitted], p: _Problem, base: _CV,
               min_gain: float) -> list[Candidate]:
    """Score every candidate against one ``n_eff``: that of the residual left by the best
    fitting one (what is left after the best explanation is the closest thing to noise)."""
    best = min((f.res for f in fitted), key=lambda r: r.sse, default=base)
    n_eff = p.y.size / _tau_int(best.resid)
    return [_score(f, p, base, n_eff, min_gain) for f in fitted]


def rank_effects(x: ArrayLike, v: ArrayLike, force: ArrayLike,
                 model: Surface | Table | None = None, *, t: ArrayLike | None = None,
                 columns: Mapping[str, ArrayLike] | None = None,
                 effects: Sequence[str | Effect] | None = None, folds: int = DEFAULT_FOLDS,
                 min_gain: float = DEFAULT_MIN_GAIN, smooth: bool = True) -> Ranking:
    """Fit every candidate effect with the model's terms refitted, and rank them held out.

    The model explains ``force ~ model(x, v) + sum_k p_k columns[k]``; each candidate adds its
    term.  Linear parameters (``k``, ``c``, ``k3``, ``fc``, ``c2``, ...) are solved by least
    squares, a nonlinear one (``gap``, ``v_slip``, Maxwell ``tau``) by a search on the
    held-out error (variable projection).  The score is defined in the module docstring.

    Parameters
    ----------
    x : array (n,)  [m]       state: displacement (or a link's relative displacement)
    v : array (n,)  [m/s]     state: velocity
    force : array (n,)  [N]   the force the model has to explain: the net force ``F - M a``
        when the mass is known, or the applied force ``F`` with ``columns={"mass": a}``
    model : Surface, Table or None   the current law; a surface's linear parameters are
        refitted, its nonlinear ones kept; a table is kept as it is
    t : array (n,), optional  [s]   sample times (blocks, memory effects); default indices
    columns : dict name -> array (n,), optional   extra regressors refitted with the model
        (``{"mass": a}`` [m/s^2] estimates the test mass with the joint)
    effects : sequence of str or Effect, optional   candidates (default: the library's
        default candidates, less the term types the model already has)
    folds : int   contiguous held-out blocks (default 5)
    min_gain : float   smallest share of held-out residual variance that counts (default 0.02)
    smooth : bool   low-pass the states above their motion band first (:func:`smooth_states`;
        needs ``t``)

    Returns
    -------
    Ranking
    """
    if not (0.0 <= float(min_gain) < 1.0):
        raise InputError(f"min_gain must be within [0, 1), got {min_gain!r}")
    if smooth and t is not None:
        x, v, _ = smooth_states(t, _arr1(x, "x"), _arr1(v, "v", np.size(x)))
    p = _problem(x, v, force, model, t, columns, folds)
    have = set(model.types()) if isinstance(model, Surface) else set()
    if effects is None:
        cands = [e for e in LIBRARY if e.type not in have and e.default]
    else:
        cands = [e if isinstance(e, Effect) else effect(e) for e in effects]
    base = _cv(p.X0, p.y, p)
    resid_model = p.y - p.X0 @ _model_coefs(model, p)
    rms_model = float(np.sqrt(np.mean(resid_model ** 2)))
    scored = _score_all([_fit_candidate(e, p) for e in cands], p, base, float(min_gain))
    scored.sort(key=lambda c: (not c.valid, c.score))
    rms_base = math.sqrt(base.sse / p.y.size)
    baseline_refit = {n: float(c) for n, c in zip(p.names0, base.coef, strict=True)}
    if scored and scored[0].earns_place:
        w = scored[0]
        runner = next((c for c in scored[1:] if c.valid), None)
        msg = (f"{w.effect.name} ({w.effect.type}) explains {w.gain:.1%} of the held-out "
               f"residual variance (score {w.score:.4g})")
        if runner is not None:
            msg += f"; next best {runner.effect.type} explains {runner.gain:.1%}"
    else:
        best = next((c for c in scored if c.valid), None)
        msg = "nothing explains the residual better than noise"
        if best is not None:
            msg += (f": the best candidate, {best.effect.type}, explains {best.gain:.2%} of the "
                    f"held-out residual variance (needs {min_gain:.0%} and a negative score, "
                    f"got {best.score:.4g})")
    return Ranking(tuple(scored), rms_model, rms_base, baseline_refit, int(p.y.size), msg)


def _model_coefs(model: Surface | Table | None, p: _Problem) -> Array:
    """The model's own linear coefficients in the order of ``p.X0`` (extra columns: zero)."""
    vals: list[float] = []
    if isinstance(model, Surface):
        for term in model.terms:
            vals += [getattr(term, q) for q in term.LINEAR]
    vals += [0.0] * (p.X0.shape[1] - len(vals))
    return np.array(vals, dtype=float)


def refit_surface(model: Surface | None, candidate: Candidate) -> Surface:
    """The model's terms with the coefficients refitted alongside ``candidate``, plus its term.

    Parameters
    ----------
    model : Surface or None   the surface :func:`rank_effects` was given
    candidate : Candidate     an addable, valid candidate of that ranking
    """
    if candidate.term is None:
        raise InputError(f"effect {candidate.effect.type} cannot be added to a surface "
                         f"({'memory effect' if not candidate.effect.addable else 'invalid fit'})")
    terms = []
    for i, term in enumerate(model.terms if model is not None else ()):
        changes = {q: candidate.refit[f"term{i}.{q}"] for q in term.LINEAR
                   if f"term{i}.{q}" in candidate.refit}
        try:
            terms.append(term.replace(**changes))
        except InputError:
            terms.append(term)   # a refit that turned unphysical keeps the old value
    terms.append(candidate.term)
    return Surface(tuple(terms), model.valid if model is not None else None)


def fit_effect(type_: str | Effect, x: ArrayLike, v: ArrayLike, residual: ArrayLike, *,
               t: ArrayLike | None = None) -> Candidate:
    """Fit one effect alone to a residual force ``r(x, v)`` (no other term refitted).

    Parameters
    ----------
    type_ : str or Effect   e.g. ``"cubic"``
    x, v : array (n,)  [m], [m/s]
    residual : array (n,)  [N]   measured net force minus the model's force
    t : array (n,), optional  [s]

    Returns
    -------
    Candidate   scored against a zero model (``rms_before`` is the residual's held-out rms)

    Examples
    --------
    >>> import numpy as np
    >>> x = np.linspace(-0.01, 0.01, 401)
    >>> c = fit_effect("cubic", x, np.zeros_like(x), 2e8 * x**3)
    >>> round(c.params["k3"] / 1e8, 6)
    2.0
    """
    eff = type_ if isinstance(type_, Effect) else effect(type_)
    p = _problem(x, v, residual, None, t, None, DEFAULT_FOLDS)
    base = _cv(p.X0, p.y, p)
    return _score_all([_fit_candidate(eff, p)], p, base, DEFAULT_MIN_GAIN)[0]
