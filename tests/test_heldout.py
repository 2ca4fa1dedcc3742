"""Held-out scores from block sums (joints.identify.heldout) and fast transform lengths."""

import math

import numpy as np
import pytest

from joints.identify.fit import fit_surface
from joints.identify.heldout import BlockGram, block_spans
from joints.identify.select import _Data, _score
from joints.laws.terms import Cubic, Linear
from joints.measure import channels as ch
from tests.closeness import (
    CHAN_LOWPASS_PAD_EDGE_REL,
    CHAN_LOWPASS_PAD_INSIDE_REL,
    HELDOUT_REFIT_REL,
)


def _refit_sse(X, y, spans):
    """Held-out sum of squares by refitting on the samples of the other blocks."""
    sse = 0.0
    for sl in spans:
        train = np.ones(y.size, bool)
        train[sl] = False
        c = np.linalg.lstsq(X[train], y[train], rcond=None)[0]
        r = y[sl] - X[sl] @ c
        sse += float(r @ r)
    return sse


def test_block_sums_give_the_refit_held_out_error():
    rng = np.random.default_rng(3)
    t = np.arange(12000) * 1e-3
    X = np.column_stack([np.sin(3 * t), np.cos(7 * t) * t, np.ones_like(t)])
    y = X @ [2.0, -0.5, 0.1] + 0.3 * np.sin(40 * t) + 0.05 * rng.normal(size=t.size)
    spans = block_spans(t, 5)
    gram = BlockGram.of(X, y, spans)
    want = _refit_sse(X, y, spans)
    assert gram.sse() == pytest.approx(want, rel=HELDOUT_REFIT_REL)
    r = gram.residual(X, y)
    assert float(r @ r) == pytest.approx(want, rel=HELDOUT_REFIT_REL)
    # appended columns: only the cross terms are formed, the score is the same
    part = BlockGram.of(X[:, :2], y, spans)
    ext = part.extended(X[:, :2] / part.scale, X[:, 2:], y)
    assert ext.sse() == pytest.approx(want, rel=HELDOUT_REFIT_REL)


def test_an_exact_model_is_scored_from_the_samples():
    t = np.arange(4000) * 1e-3
    X = np.column_stack([np.sin(3 * t), t])
    y = X @ [1.0, 2.0]
    gram = BlockGram.of(X, y, block_spans(t, 4))
    assert gram.cancels(gram.sse())
    r = gram.residual(X, y)
    assert float(np.abs(r).max()) < 1e-12 * float(np.abs(y).max())


def test_selection_score_is_the_fold_refit_of_fit_surface():
    """A model without nonlinear parameters: the block-sum score equals four fold refits."""
    t = np.linspace(0.0, 8.0, 16000)
    x = 3e-3 * np.sin(np.pi * t / 8) * np.sin(2 * np.pi * 5 * t)
    v = np.gradient(x, t)
    f = 9000 * x + 2.0 * v + 3e8 * x**3 + np.random.default_rng(1).normal(0, 0.1, t.size)
    bounds = np.linspace(0, t.size, 5).astype(int)
    spans = tuple(slice(int(a), int(b)) for a, b in zip(bounds[:-1], bounds[1:], strict=True))
    cand = _score([Linear(), Cubic()], _Data(x, v, f, None, spans), 1)
    sse = 0.0
    for sl in spans:
        train = np.ones(t.size, bool)
        train[sl] = False
        fit = fit_surface(x[train], v[train], f[train], ["linear", "cubic"])
        r = f[sl] - fit.predict(x[sl], v[sl])
        sse += float(r @ r)
    assert cand.rms == pytest.approx(math.sqrt(sse / t.size), rel=HELDOUT_REFIT_REL)
    assert cand.n_params == 3


@pytest.mark.parametrize("n", [199982, 333331])   # 2 * 99991 and a prime: slow transforms
@pytest.mark.parametrize("f_cut", [1.25, 20.0])
def test_lowpass_at_a_slow_length_matches_the_exact_transform(n, f_cut):
    dt = 2e-4
    t = np.arange(n) * dt
    y = (np.sin(2 * np.pi * 5 * t) * np.sin(np.pi * t / 4) + 0.02 * t
         + 0.01 * np.random.default_rng(0).normal(size=n))
    rest, line = ch._poly_detrend(y, dt, 1)
    exact = line + ch._even_spectrum_apply(
        rest, dt, lambda f: 1.0 - ch._raised_cosine(f, f_cut, 2 * f_cut), pad=False)
    m = int(2 / (f_cut * dt))
    amp = float(np.abs(y).max())
    for single in (False, True):
        err = np.abs(ch.lowpass(y, dt, f_cut, single=single) - exact) / amp
        assert err.max() < CHAN_LOWPASS_PAD_EDGE_REL
        assert err[m:-m].max() < CHAN_LOWPASS_PAD_INSIDE_REL
