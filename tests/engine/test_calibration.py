"""Held-out noise, near-copy groups and the novelty calibration of a primitive."""

from __future__ import annotations

import numpy as np

import engine
from engine.primitives.calibration import copy_groups
from fixtures import drawing

DT = 0.01


def test_near_copies_share_a_group_and_independent_demonstrations_do_not():
    """Four copies of each of two demonstrations make two groups."""
    demos, _ = drawing.library_demonstrations(0)
    a, b = demos["line"][0], demos["line"][5]
    rng = np.random.default_rng(0)
    copies = [x + rng.normal(0, 1e-5, x.shape) for x in (a, a, a, a, b, b, b, b)]
    groups = copy_groups(copies)
    assert groups[:4] == [groups[0]] * 4 and groups[4:] == [groups[4]] * 4
    assert groups[0] != groups[4]
    assert len(set(copy_groups(demos["line"]))) >= 8


def test_near_copies_raise_the_calibration():
    """Copies fit each other better than a new session: their held-out residual is larger."""
    demos, _ = drawing.library_demonstrations(0)
    rng = np.random.default_rng(1)
    copied = [
        x + rng.normal(0, 1e-5, x.shape) for x in demos["semicircle-up"][:3] for _ in range(4)
    ]
    independent = engine.train_primitive(demos["semicircle-up"], DT, name="u")
    copies = engine.train_primitive(copied, DT, name="c")
    assert copies.demonstrations.calibration > 1.5 * independent.demonstrations.calibration
    assert 1.0 <= independent.demonstrations.calibration < 2.0


def test_the_held_out_residual_survives_export():
    """The calibration is part of the parameters and comes back on import."""
    demos, _ = drawing.library_demonstrations(0)
    prim = engine.train_primitive(demos["line"], DT, name="line")
    again = engine.Primitive.from_dict(prim.to_dict())
    assert again.demonstrations.calibration == prim.demonstrations.calibration
    np.testing.assert_array_equal(again.demonstrations.held_out, prim.demonstrations.held_out)
