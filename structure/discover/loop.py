"""Find what a model is missing, name it, add it, and show the gap shrink.

The discrepancy workflow after a test, for a single joint on the rig (a one-node boom on a
fixed base) or for a joint inside a boom:

1. **compare** (:mod:`structure.discover.compare`): simulate the model with the measured force from
   the measured start; the gap is the normalised RMS error of displacement and velocity,
   ``sqrt((g_x^2 + g_v^2) / 2)`` with ``g_x = rms(x_sim - x_meas) / rms(x_meas)`` (about
   its mean), overall and per time window;
2. **locate** (:mod:`structure.discover.insitu`, :mod:`joints.identify.residual`): every link's measured force
   in situ (the external and inertial forces of the nodes outboard of it) against its
   relative motion, minus the link's law: a residual force-state map per link;
3. **name** (:mod:`joints.effects.library`): every candidate effect fitted on every link with the
   link's terms refitted, ranked by held-out score with a complexity penalty; and the link's
   memory (:mod:`structure.discover.memory`): the kind its residual loop shows across time
   windows at different amplitudes and frequencies -- rate-independent hysteresis or
   rate-dependent relaxation -- and that kind's memory law (``jenkins``; ``maxwell``) fitted
   beside a linear correction and scored on the same held-out time blocks against the best
   memoryless candidate;
4. **add**: a memory law that beats every memoryless candidate is tried first (a memoryless
   stand-in, a Coulomb step for a stick-slip loop, would otherwise take the loop's share
   first); otherwise the best candidate that earns its place is added to its link's surface
   and all that link's terms are refitted (:func:`joints.identify.fit.fit_surface`, with
   standard errors; the test mass too on the rig when it was estimated).  The model is
   re-simulated and the step is kept only if the gap shrinks by at least ``min_gap_gain``;
5. **iterate** while a candidate still earns its place; stop and say so when nothing
   explains the residual better than noise, when the winner is a memory effect whose kind
   the record does not determine or whose law does not beat the memoryless model, or when
   no candidate shrinks the gap.

Examples
--------
>>> import numpy as np
>>> from joints.laws.surface import Surface
>>> from joints.laws.terms import Coulomb, Linear
>>> from structure.discover.compare import rig_boom, virtual_test
>>> from structure.simulate.loads import Sampled
>>> t = np.arange(0.0, 8.0005, 1e-3)
>>> load = Sampled(t, 30.0 * np.sin(2 * np.pi * 15 * t) * np.sin(np.pi * t / 4) ** 2, (1,))
>>> truth = rig_boom(Surface((Linear(k=9554.0, c=3.0), Coulomb(fc=4.0, v_slip=0.01))), 2.0)
>>> rec = virtual_test(truth, load, 8.0, 1000.0, noise_rel=0.005, seed=1)
>>> d = discover(rig_boom(Surface((Linear(k=9554.0, c=3.0),)), 2.0), rec)
>>> [s.effect for s in d.accepted], round(d.accepted[0].params["fc"], 1)
(['coulomb'], 4.0)
>>> d.accepted[0].gap_after.overall < 0.5 * d.accepted[0].gap_before.overall
True
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from joints.effects.library import (
    DEFAULT_FOLDS,
    DEFAULT_MIN_GAIN,
    Candidate,
    Ranking,
    rank_effects,
    refit_surface,
)
from joints.errors import InputError, NumericalError
from joints.identify.memory import MemoryChoice
from joints.identify.residual import ResidualMap, residual_map
from joints.io.jointfile import Joint, TestMass
from joints.io.record import BoomRecord, Record
from joints.laws.surface import Surface
from joints.laws.table import Table
from structure.boom import Boom, Link
from structure.discover.compare import (
    DEFAULT_SUBSTEPS,
    DEFAULT_WINDOWS,
    Comparison,
    Gap,
    as_boom_record,
    compare,
)
from structure.discover.insitu import insitu
from structure.discover.memory import KIND_WORDS, MemoryKind, memory_kind

Array = NDArray[np.float64]

#: default smallest relative cut of the gap for a step to be kept: a term that changes the
#: simulated response by less than a tenth of its error is not what the model is missing
DEFAULT_MIN_GAP_GAIN = 0.1
#: default most effects added
DEFAULT_MAX_STEPS = 4
#: candidates tried (re-simulated) per step before giving up on that step
MAX_TRIES = 3


@dataclass(frozen=True, eq=False)
class LinkEvidence:
    """What one link's residual says at one step.

    Parameters
    ----------
    link : int   1-based link index
    residual : ResidualMap   measured in-situ force minus the link's law
    ranking : Ranking or None   candidates ranked on this link (None: not observable)
    note : str   why a link was not ranked or cannot take a term
    memory : MemoryEvidence or None   the kind of memory the link's residual holds and its
        memory law scored against the memoryless candidates (None: not assessed)
    """

    link: int
    residual: ResidualMap | None
    ranking: Ranking | None
    note: str = ""
    memory: MemoryEvidence | None = None

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready form."""
        return {"link": self.link, "note": self.note,
                "residual": None if self.residual is None else self.residual.to_dict(),
                "ranking": None if self.ranking is None else self.ranking.to_dict(),
                "memory": None if self.memory is None else self.memory.to_dict()}


@dataclass(frozen=True, eq=False)
class MemoryEvidence:
    """A link's memory: its kind, and its memory law scored against the memoryless candidates.

    Parameters
    ----------
    kind : MemoryKind   how the residual's loop changes across the record
        (:func:`structure.discover.memory.memory_kind`)
    rival : str   the memoryless model the memory law is scored against: the best memoryless
        candidate that earns its place, or the link's model refitted as it is
    rival_rms : float  [N]   its held-out residual rms (the ranking's contiguous time blocks)
    choice : MemoryChoice or None   the kind's memory laws scored on the same blocks
        (:func:`joints.identify.memory.compare_memory`; None when the kind is not determined)
    surface : Surface or None   the link's surface with the memory law added, when it earns
        its place (its held-out rms beats the rival's by the ranking's ``min_gain`` of the
        variance)
    law : str or None   the memory law added (``surface`` not None)
    explanation : str   the verdict in words and numbers
    mass : float or None  [kg]   the rig's test mass fitted with the memory law, when estimated
    """

    kind: MemoryKind
    rival: str
    rival_rms: float
    choice: MemoryChoice | None
    surface: Surface | None
    law: str | None
    explanation: str
    mass: float | None = None

    @property
    def earns_place(self) -> bool:
        """The memory law beats every memoryless candidate on held-out blocks."""
        return self.surface is not None

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready form."""
        def num(v: float) -> float | None:   # a law that could not be fitted scores inf
            return float(v) if math.isfinite(v) else None

        return {"kind": self.kind.kind, "law": self.law, "earns_place": self.earns_place,
                "rival": self.rival, "rival_heldout_rms": num(self.rival_rms),
                "heldout_rms": None if self.choice is None
                else {k: num(v) for k, v in self.choice.scores.items()},
                "windows": self.kind.to_dict(), "explanation": self.explanation}


@dataclass(frozen=True, eq=False)
class Step:
    """One iteration of the workflow.

    Parameters
    ----------
    effect : str or None   term type added (as in the joint file), None when nothing was
    link : int or None     1-based link it was added to
    params : dict          the added term's refitted parameters
    gap_before, gap_after : Gap   before the step and after it (``gap_after`` None when
        nothing was tried)
    accepted : bool        the model kept the term
    reason : str           why it was kept or not
    evidence : tuple of LinkEvidence   every link's residual and ranking at this step
    chosen : Candidate or None
    comparison_before, comparison_after : Comparison
    boom_after : Boom      the model after the step (the same as before when not accepted)
    mass_after : float or None  [kg]   the rig's refitted test mass, when estimated
    memory : MemoryEvidence or None   the memory evidence of the link, when the step adds
        (or names) a memory law
    """

    effect: str | None
    link: int | None
    params: dict[str, float]
    gap_before: Gap
    gap_after: Gap | None
    accepted: bool
    reason: str
    evidence: tuple[LinkEvidence, ...]
    chosen: Candidate | None
    comparison_before: Comparison
    comparison_after: Comparison | None
    boom_after: Boom
    mass_after: float | None = None
    memory: MemoryEvidence | None = None

    def to_dict(self, rig: bool = False) -> dict[str, Any]:
        """The report.json entry: effect, link (boom only), params, gaps, and the evidence."""
        d: dict[str, Any] = {"effect": self.effect}
        if not rig:
            d["link"] = self.link
        d["params"] = self.params
        d["gap_before"] = self.gap_before.overall
        d["gap_after"] = None if self.gap_after is None else self.gap_after.overall
        d["accepted"] = self.accepted
        d["reason"] = self.reason
        if self.chosen is not None:
            d["name"] = self.chosen.effect.name
            d["evidence"] = self.chosen.evidence
            d["gain"] = self.chosen.gain
            d["score"] = self.chosen.score
        if self.memory is not None and self.memory.law is not None and self.effect == \
                self.memory.law:
            d["name"] = f"{self.memory.law} ({KIND_WORDS[self.memory.kind.kind]})"
            d["kind"] = self.memory.kind.kind
            d["evidence"] = self.memory.explanation
        if self.mass_after is not None:
            d["mass"] = self.mass_after
        d["gap_before_detail"] = self.gap_before.to_dict()
        d["gap_after_detail"] = None if self.gap_after is None else self.gap_after.to_dict()
        d["links"] = [e.to_dict() for e in self.evidence]
        return d


@dataclass(frozen=True, eq=False)
class Discovery:
    """The result of the workflow.

    Parameters
    ----------
    boom_before : Boom   the model as given
    boom : Boom          the model with every accepted effect
    steps : tuple of Step   accepted steps, then the step that stopped the loop (if any)
    message : str        the verdict
    initial : Comparison   the model as given against the measurement
    rig : bool           a single joint on the rig (one node, fixed base)
    mass_before, mass : float or None  [kg]   the rig's test mass as given and as refitted
    mass_estimated : bool   the rig's mass was estimated with the joint
    """

    boom_before: Boom
    boom: Boom
    steps: tuple[Step, ...]
    message: str
    initial: Comparison
    rig: bool = False
    mass_before: float | None = None
    mass: float | None = None
    mass_estimated: bool = False
    extra: dict[str, Any] = field(default_factory=dict)

    @property
    def accepted(self) -> tuple[Step, ...]:
        """The steps that added an effect."""
        return tuple(s for s in self.steps if s.accepted)

    @property
    def first(self) -> Comparison:
        """The model as given, against the measurement."""
        return self.initial

    @property
    def last(self) -> Comparison:
        """The final model against the measurement."""
        acc = self.accepted
        return acc[-1].comparison_after if acc else self.first  # type: ignore[return-value]

    def to_dict(self) -> dict[str, Any]:
        """The content of ``report.json``: ``{"steps": [...], ...}`` (accepted steps)."""
        return {"format": "forcestate/discover", "version": 1, "message": self.message,
                "model": "rig" if self.rig else "boom",
                "gap_initial": self.first.gap.overall, "gap_final": self.last.gap.overall,
                "steps": [s.to_dict(self.rig) for s in self.accepted],
                "stopped": None if not self.steps or self.steps[-1].accepted
                else self.steps[-1].to_dict(self.rig),
                "mass": self.mass, "mass_estimated": self.mass_estimated, **self.extra}


# -- the workflow ------------------------------------------------------------------------------


def _link_force_target(ins: Any, rec: BoomRecord, boom: Boom, j: int,
                       estimate_mass: bool) -> tuple[Array, dict[str, Array] | None]:
    """The force a link must explain, and the mass column when the rig's mass is estimated."""
    if estimate_mass:
        # rig: F = m (a - g) + f(x, v), the mass one more linear unknown
        return rec.require("force")[:, 0], {"mass": rec.require("a")[:, 0] - boom.g_eff}
    return ins.force[:, j], None


def _split_memory(law: Any, t: Array, d: Array, w: Array) -> tuple[Any, Surface | None, Array]:
    """A surface's memoryless part, its memory part (None: none) and the memory part's force
    along the measured path [N] (zeros without one): the residual maps and the effect
    rankings work on the memoryless part, with the memory laws' force taken off the target."""
    if not isinstance(law, Surface) or not any(t_.N_STATES for t_ in law.terms):
        return law, None, np.zeros(d.shape)
    from joints.identify.memory import memory_force

    mem = Surface(tuple(t_ for t_ in law.terms if t_.N_STATES))
    rest = tuple(t_ for t_ in law.terms if not t_.N_STATES)
    return (Surface(rest, valid=law.valid) if rest else None), mem, memory_force(mem, t, d, w)


def _evidence(boom: Boom, rec: BoomRecord, estimate_mass: bool, effects: Sequence[str] | None,
              folds: int, min_gain: float, grid: int,
              memory: bool = True) -> tuple[LinkEvidence, ...]:
    ins = insitu(boom, rec)
    out = []
    for j, link in enumerate(boom.links):
        if not ins.observable[j]:
            out.append(LinkEvidence(j + 1, None, None, "not observable: the free base's motion "
                                                       "is not in the record"))
            continue
        d, w = ins.d[:, j], ins.w[:, j]
        law, _, f_mem = _split_memory(link.law, ins.t, d, w)
        rmap = residual_map(d, w, ins.force[:, j] - f_mem, law, grid=grid, link=j + 1,
                            label=f"link {j + 1}")
        y, cols = _link_force_target(ins, rec, boom, j, estimate_mass)
        y = y - f_mem
        cand = effects
        note = ""
        if isinstance(link.law, Table):
            note = "a lookup table: its residual is ranked, but no term can be added to it"
        ranking = rank_effects(d, w, y, law, t=rec.t, columns=cols, effects=cand,
                               folds=folds, min_gain=min_gain)
        mem = None
        if isinstance(link.law, Surface) and memory:
            # the memory law is fitted with the rig's test mass held: beside a memory law on
            # a drive of one frequency, m a is nearly collinear with k x and the
            # equation-error mass came out 2-5 % off on Jenkins rig records (with the mass
            # held, k and fs within 3 %); the memoryless candidates refit it
            mem = _memory_evidence(link.law, law, ins.t, d, w, ins.force[:, j] - f_mem, None,
                                   ranking, folds, min_gain)
        out.append(LinkEvidence(j + 1, rmap, ranking, note, mem))
    return tuple(out)


def _memory_evidence(full: Surface, law: Surface | None, t: Array, d: Array, w: Array,
                     y: Array, acc: Array | None, ranking: Ranking, folds: int,
                     min_gain: float) -> MemoryEvidence:
    """The link's memory kind and its memory law against the best memoryless candidate.

    The residual (``y``, the force the link must explain with its memory laws' force along the
    path taken off, minus the memoryless part ``law`` of its model ``full``) names the kind by how its
    loop changes across the record (:func:`structure.discover.memory.memory_kind`); only the
    laws of that kind are fitted (``linear + law`` by equation error along the path, the test
    mass with them when ``acc`` [m/s^2] is given) and scored on the ranking's held-out time
    blocks, against the held-out rms of the best memoryless candidate that earns its place
    (or of the model refitted as it is).  A memoryless stand-in (a Coulomb step for a
    stick-slip loop) is thereby weighed against the memory law on the same footing before
    either is added.
    """
    from joints.identify.memory import compare_memory

    r = y - (law.force(d, w) if law is not None else 0.0)
    try:
        kind = memory_kind(t, d, w, r)
    except InputError as exc:
        kind = MemoryKind("none", {}, (), f"memory kind not assessed: {exc}")
    rivals = [c for c in ranking.candidates if c.earns_place and c.effect.addable and c.valid]
    if rivals:
        rival, rival_rms = rivals[0].effect.type, rivals[0].rms_after
    else:
        rival, rival_rms = "the model refitted as it is", ranking.rms_baseline
    if not kind.laws:
        return MemoryEvidence(kind, rival, rival_rms, None, None, None, kind.explanation)
    # the memory law must explain min_gain of the rival's held-out variance
    need = 1.0 - math.sqrt(1.0 - min_gain)
    try:
        choice = compare_memory(t, d, w, r, rival_rms, a=acc, mass=None if acc is not None
                                else 0.0, laws=kind.laws, n_folds=folds, min_improvement=need)
    except (InputError, NumericalError) as exc:
        return MemoryEvidence(kind, rival, rival_rms, None, None, None,
                              f"{kind.explanation}; its law could not be fitted ({exc})")
    scores = ", ".join(f"linear + {lw} {choice.scores[lw]:.4g} N" for lw in kind.laws)
    if choice.fit is None or choice.winner not in kind.laws:
        return MemoryEvidence(kind, rival, rival_rms, choice, None, None,
                              f"{kind.explanation}; held out, {scores} does not beat "
                              f"{rival} ({rival_rms:.4g} N)")
    surf = _add_memory_law(full, choice.fit.surface)
    return MemoryEvidence(kind, rival, rival_rms, choice, surf, choice.winner,
                          f"{kind.explanation}; held out, {scores} beats {rival} "
                          f"({rival_rms:.4g} N)", choice.fit.mass)


def _add_memory_law(law: Surface, fitted: Surface) -> Surface:
    """The link's surface with a fitted ``(Linear, law)`` pair: the linear correction merged
    into the link's linear term (when it has one), the memory law appended last."""
    from joints.laws.terms import Linear

    lin, mem = fitted.terms
    terms = list(law.terms)
    idx = [i for i, t_ in enumerate(terms) if isinstance(t_, Linear)]
    if len(idx) == 1 and isinstance(lin, Linear):
        old = terms[idx[0]]
        assert isinstance(old, Linear)
        terms[idx[0]] = Linear(k=old.k + lin.k, c=old.c + lin.c, std=dict(lin.std))
    else:
        terms.append(lin)
    return Surface(tuple(terms) + (mem,), valid=law.valid)


def _choices(evidence: Sequence[LinkEvidence]) -> list[tuple[int, Candidate]]:
    """Candidates that earn their place, over all links, best score first."""
    out = []
    for e in evidence:
        if e.ranking is None:
            continue
        out += [(e.link, c) for c in e.ranking.candidates if c.earns_place]
    out.sort(key=lambda lc: lc[1].score)
    return out


def _refit(boom: Boom, rec: BoomRecord, j: int, cand: Candidate,
           estimate_mass: bool) -> tuple[Surface, float | None, str]:
    """The link's surface with the candidate added and every term refitted."""
    from joints.identify.fit import fit_surface

    full = boom.links[j].law
    assert isinstance(full, Surface)
    assert cand.term is not None  # a candidate that earns its place and is addable has a term
    ins = insitu(boom, rec)
    # memory laws are kept as they are: the memoryless terms and the candidate are refitted
    # to the force left once the memory laws' force along the path is taken off
    law, mem, f_mem = _split_memory(full, ins.t, ins.d[:, j], ins.w[:, j])
    mem_terms = () if mem is None else mem.terms
    y, cols = _link_force_target(ins, rec, boom, j, estimate_mass)
    terms = list(law.terms if law is not None else ()) + [cand.term]
    try:
        fit = fit_surface(ins.d[:, j], ins.w[:, j], y - f_mem, terms,
                          a=None if cols is None else cols["mass"])
        note = "" if fit.success else f"refit: {fit.message}"
    except (InputError, NumericalError) as exc:
        fit = None
        note = f"refit failed ({exc}); the screening fit is used"
    if fit is None or not fit.success:
        quick = refit_surface(law, cand)
        mass = cand.refit.get("mass") if estimate_mass else None
        return _with_memory(quick, mem_terms, full), mass, note
    return (_with_memory(fit.surface, mem_terms, full),
            (fit.mass.value if fit.mass is not None else None), note)


def _with_memory(surface: Surface, mem_terms: tuple[Any, ...], full: Surface) -> Surface:
    """``surface`` with the memory terms put back before its last (the added) term, so the
    added term stays last (the step reports its parameters)."""
    if not mem_terms:
        return surface
    ts = tuple(surface.terms)
    return Surface(ts[:-1] + tuple(mem_terms) + ts[-1:], valid=full.valid)


def _with_link(boom: Boom, j: int, surface: Surface, mass: float | None) -> Boom:
    links = list(boom.links)
    links[j] = Link(surface, kind="joint", source="inline")
    masses = list(boom.masses)
    if mass is not None:
        masses[j] = mass
    return boom.replace(links=tuple(links), masses=tuple(masses))


def discover(boom: Boom, record: Record | BoomRecord, *, estimate_mass: bool = False,
             effects: Sequence[str] | None = None, max_steps: int = DEFAULT_MAX_STEPS,
             min_gap_gain: float = DEFAULT_MIN_GAP_GAIN, min_gain: float = DEFAULT_MIN_GAIN,
             folds: int = DEFAULT_FOLDS, n_windows: int = DEFAULT_WINDOWS,
             substeps: int = DEFAULT_SUBSTEPS, grid: int = 20,
             progress: Callable[[str], None] | None = None) -> Discovery:
    """Run the discrepancy workflow (module docstring) on a model and a measured record.

    Parameters
    ----------
    boom : Boom   the model; a rig is a one-node boom on a fixed base
        (:func:`structure.discover.compare.rig_boom`)
    record : BoomRecord, or a rig Record   ``force`` [N], ``x`` [m], ``v`` [m/s], ``a``
        [m/s^2] of every node, uniformly sampled
    estimate_mass : bool   rig only: refit the test mass with the joint (``F = m a + f``)
    effects : sequence of str, optional   candidate effects (default: the whole library)
    max_steps : int   most effects added
    min_gap_gain : float   smallest relative cut of the gap for a step to be kept
    min_gain : float   smallest share of held-out residual variance a candidate must explain
    folds : int   held-out time blocks
    n_windows : int   time windows of the gap
    substeps : int   RK4 steps per sample in the simulations
    grid : int   cells per axis of the residual maps
    progress : callable(str), optional   progress messages

    Returns
    -------
    Discovery
    """
    rec = as_boom_record(record)
    if estimate_mass and boom.n_nodes != 1:
        raise InputError("estimate_mass: only a rig (one node) estimates its mass with the joint")
    for name, val, lo in (("max_steps", max_steps, 0), ("folds", folds, 2),
                          ("n_windows", n_windows, 1), ("grid", grid, 2)):
        if isinstance(val, bool) or not isinstance(val, (int, np.integer)) or val < lo:
            raise InputError(f"{name} must be an integer >= {lo}, got {val!r}")
    if not (0.0 <= min_gap_gain < 1.0):
        raise InputError(f"min_gap_gain must be within [0, 1), got {min_gap_gain!r}")
    say = progress or (lambda _m: None)
    rig = boom.n_nodes == 1 and boom.base == "fixed"
    current = boom
    say("simulating the model with the measured force")
    cmp_cur = compare(current, rec, n_windows=n_windows, substeps=substeps)
    initial = cmp_cur
    steps: list[Step] = []
    message = f"stopped at max_steps = {max_steps}"
    for it in range(int(max_steps)):
        say(f"step {it + 1}: residual maps and candidate effects on {current.n_nodes} link(s)")
        evidence = _evidence(current, rec, estimate_mass, effects, folds, min_gain, grid)
        choices = _choices(evidence)
        if not choices and not any(e.memory is not None and e.memory.earns_place
                                   for e in evidence):
            ranked = [(e.link, e.ranking) for e in evidence if e.ranking is not None]
            why = ranked[0][1].message if len(ranked) == 1 else "; ".join(
                f"link {link}: {r.message}" for link, r in ranked)
            message = (why if len(ranked) == 1 else
                       f"nothing explains the residual better than noise on any link ({why})")
            steps.append(Step(None, None, {}, cmp_cur.gap, None, False, message, evidence,
                              None, cmp_cur, None, current))
            break
        kept: Step | None = None
        rejected: list[Step] = []
        tries = 0
        # a memory law that beats every memoryless candidate on the held-out blocks is tried
        # first: a memoryless stand-in added before it would take the loop's share
        queue: list[tuple[int, Candidate | None, MemoryEvidence | None]] = [
            (e.link, None, e.memory) for e in evidence
            if e.memory is not None and e.memory.earns_place]
        queue += [(link, cand, None) for link, cand in choices]
        for link, cand, mem in queue:
            if tries >= MAX_TRIES:
                break
            j = link - 1
            link_mem = evidence[j].memory
            if cand is not None and not cand.effect.addable:
                if link_mem is not None and link_mem.earns_place:
                    continue   # its memory law was tried first
                lead = "the best explanation is" if not rejected else "next came"
                why = (link_mem.explanation if link_mem is not None
                       else "the link's memory was not assessed")
                reason = (f"{lead} {cand.effect.name} on link {link} ({cand.evidence}): a "
                          f"memory effect, but no memory law is added ({why}), so it is "
                          "named, not added")
                rejected.append(Step(cand.effect.type, link, dict(cand.params), cmp_cur.gap,
                                     None, False, reason, evidence, cand, cmp_cur, None,
                                     current, memory=link_mem))
                break
            if not isinstance(current.links[j].law, Surface):
                if any(r.link == link for r in rejected):
                    continue   # the table's best candidate is already told
                assert cand is not None  # memory evidence is only taken on a surface
                rejected.append(Step(cand.effect.type, link, dict(cand.params), cmp_cur.gap,
                                     None, False, f"{cand.effect.name} on link {link} "
                                     f"({cand.evidence}), but the link is a lookup table: a "
                                     "term cannot be added to it (identify it as a surface)",
                                     evidence, cand, cmp_cur, None, current))
                continue
            tries += 1
            if mem is not None:
                assert mem.surface is not None and mem.law is not None
                surf, etype, note, mass = mem.surface, mem.law, "", mem.mass
                ename = f"{etype} ({KIND_WORDS[mem.kind.kind]})"
            else:
                assert cand is not None
                etype, ename = cand.effect.type, cand.effect.name
                surf, mass, note = _refit(current, rec, j, cand, estimate_mass)
            say(f"step {it + 1}: adding {etype} to link {link} and re-simulating")
            trial = _with_link(current, j, surf, mass)
            try:
                cmp_new = compare(trial, rec, n_windows=n_windows, substeps=substeps)
            except (InputError, NumericalError) as exc:
                rejected.append(Step(etype, link, dict(surf.terms[-1].params), cmp_cur.gap,
                                     None, False, f"simulation failed: {exc}", evidence, cand,
                                     cmp_cur, None, current, memory=mem))
                continue
            g0, g1 = cmp_cur.gap.overall, cmp_new.gap.overall
            ok = cmp_new.success and g1 <= (1.0 - min_gap_gain) * g0
            sim_note = "" if cmp_new.success else f" (simulation: {cmp_new.message})"
            reason = (f"{ename} on link {link}: gap {g0:.4g} -> {g1:.4g}{sim_note}, "
                      + ("kept" if ok else f"not kept (a step must cut the gap by at least "
                                           f"{min_gap_gain:.0%})")
                      + (f"; {note}" if note else "")
                      + (f"; {mem.explanation}" if mem is not None else ""))
            step = Step(etype, link, dict(surf.terms[-1].params), cmp_cur.gap,
                        cmp_new.gap, ok, reason, evidence, cand, cmp_cur, cmp_new,
                        trial if ok else current, mass, memory=mem)
            if ok:
                kept = step
                break
            rejected.append(step)
        if kept is not None:
            steps.append(kept)
            current, cmp_cur = kept.boom_after, kept.comparison_after  # type: ignore[assignment]
            continue
        message = "stopped: " + "; ".join(r.reason for r in rejected)
        # the stopping step carries the best candidate, and the whole story as its reason
        steps.append(dataclasses.replace(rejected[0], reason=message))
        break
    added = [s for s in steps if s.accepted]
    if added:
        gap_final = added[-1].gap_after
        assert gap_final is not None  # an accepted step was simulated
        message = (f"added {', '.join(f'{s.effect} (link {s.link})' for s in added)}: gap "
                   f"{initial.gap.overall:.4g} -> {gap_final.overall:.4g}; "
                   + message)
    m0 = boom.masses[0] if rig else None
    return Discovery(boom, current, tuple(steps), message, initial, rig, m0,
                     current.masses[0] if rig else None, bool(estimate_mass))


def discover_joint(joint: Joint, record: Record, mass: float | None = None,
                   **kwargs: Any) -> tuple[Discovery, Joint]:
    """The workflow for a single joint on the rig: a joint file's law and a rig record.

    Parameters
    ----------
    joint : Joint   its surface (or table) is the model
    record : Record   the rig record (``force``, ``x``, ``v``, ``a``)
    mass : float, optional  [kg]   the test mass; when None the joint's ``test_mass`` is used
        and refitted with the joint (it was estimated with it)
    **kwargs : passed to :func:`discover`

    Returns
    -------
    (Discovery, Joint)   the result, and the joint with every accepted effect (its
        ``test_mass`` refitted when it was estimated)
    """
    from structure.discover.compare import rig_boom

    estimate = mass is None
    if estimate:
        if joint.test_mass is None:
            raise InputError("the rig's test mass is unknown: give the mass (--mass M) or a joint "
                             "file with a 'test_mass'")
        mass = joint.test_mass.value
    if not (isinstance(mass, (int, float)) and math.isfinite(mass) and mass > 0):
        raise InputError(f"mass must be a number > 0 kg, got {mass!r}")
    law = joint.law("surface")
    d = discover(rig_boom(law, float(mass)), record, estimate_mass=estimate, **kwargs)
    new_law = d.boom.links[0].law
    meta = dict(joint.meta)
    meta["discover"] = {"added": [s.effect for s in d.accepted], "message": d.message}
    tm = joint.test_mass
    if estimate and d.accepted:
        tm = TestMass(float(d.boom.masses[0]), 0.0)
    new = Joint(surface=new_law if isinstance(new_law, Surface) else joint.surface,
                table=joint.table, test_mass=tm, meta=meta)
    return d, new
