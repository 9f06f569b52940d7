"""The memo of match priors: the same prior as computed afresh, never a stale one."""

from __future__ import annotations

import gc

import numpy as np

import engine
from engine.matching import prior_memo, priors
from fixtures import drawing


def _primitive() -> engine.Primitive:
    demos, dt = drawing.library_demonstrations(0)
    name = next(iter(demos))
    return engine.train_primitive(demos[name], dt, name=name)


def _same(a: priors.MatchPrior, b: priors.MatchPrior) -> bool:
    return (
        a.log_duration == b.log_duration
        and a.duration_spread == b.duration_spread
        and np.array_equal(a.offset_mean, b.offset_mean)
        and np.array_equal(a.offset_spread, b.offset_spread)
        and np.array_equal(a.scaled, b.scaled)
    )


def test_the_cached_prior_is_the_computed_one_and_kept():
    prim = _primitive()
    first = prior_memo.cached_prior(prim)
    assert _same(first, priors.match_prior(prim))
    assert prior_memo.cached_prior(prim) is first


def test_a_changed_constant_is_not_served_the_old_prior(monkeypatch):
    prim = _primitive()
    before = prior_memo.cached_prior(prim)
    monkeypatch.setattr(priors, "DURATION_SPREAD", 5.0)
    after = prior_memo.cached_prior(prim)
    assert after.duration_spread == 5.0 != before.duration_spread
    assert _same(after, priors.match_prior(prim))


def test_a_primitive_no_longer_used_is_forgotten():
    prim = _primitive()
    prior_memo.cached_prior(prim)
    gc.collect()  # primitives earlier tests left in reference cycles go first
    n = len(prior_memo._memo)
    del prim
    gc.collect()
    assert len(prior_memo._memo) == n - 1
