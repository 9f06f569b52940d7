"""Groups of DOF that keep their own phase in a match (``Primitive.dof_groups``)."""

from __future__ import annotations

import numpy as np
import pytest

import engine
from benchmarks import long_recording as lr
from engine.errors import InvalidPrimitiveError, InvalidTrajectoryError
from engine.matching.matcher import LibraryMatcher
from engine.matching.scoring import length_scale
from engine.primitives.primitive import Primitive

DT = lr.DT
ARMS = ((0, 1, 2), (3, 4, 5))


@pytest.fixture(scope="module")
def two_arm_demos() -> dict[str, list[np.ndarray]]:
    """Two kitchen movements at once, each arm with its own timing (6 DOF)."""
    return lr.two_arm_instances(lr.TRAIN_SEED, lr.N_TRAIN)


def _arm(prim: Primitive, cols: tuple[int, ...]) -> Primitive:
    """The 3-DOF primitive of one arm of ``prim``, without its demonstrations' record."""
    c = list(cols)
    return Primitive(
        name=prim.name,
        weights=prim.weights[:, c],
        delta_g=prim.delta_g[c],
        scaled=prim.scaled[c],
        duration=prim.duration,
        goal=prim.goal[c],
        start=prim.start[c],
        noise=prim.noise[c],
        template=prim.template[:, c],
        template_dt=prim.template_dt,
    )


def _fit(prim: Primitive, y: np.ndarray, scale: float, start: int, ends: np.ndarray):
    matcher = LibraryMatcher(
        y, DT, scale, min_duration=0.5, max_duration=2.5, priors=False, learned_noise=False
    )
    matcher.extend([prim])
    return matcher.match(start, ends)


def test_a_grouped_fit_is_the_dof_weighted_mean_of_each_group_fitted_alone(two_arm_demos):
    """The compiled kernel's grouped path against each arm's 3-DOF primitive fitted on
    its own columns (maximum-likelihood noise and no priors, so that nothing but the
    phase couples the DOF): the score is the mean of the arms', each DOF's theta is its
    arm's, and the reported ``tau`` is the first arm's (the groups are equal)."""
    name = sorted(two_arm_demos)[0]
    prim = engine.train_primitive(two_arm_demos[name][1:], DT, name=name).with_(dof_groups=ARMS)
    held_out = lr.two_arm_instances(lr.TEST_SEED, 1)[name][0]
    y = np.vstack([np.repeat(held_out[:1], 20, axis=0), held_out])
    scale = length_scale(y, DT)
    ends = np.arange(y.shape[0] - 40, y.shape[0], 5)
    both = _fit(prim, y, scale, 20, ends)
    arms = [_fit(_arm(prim, g), y[:, list(g)], scale, 20, ends) for g in ARMS]
    assert np.all(np.isfinite(both.score[0]))
    np.testing.assert_allclose(both.score[0], 0.5 * (arms[0].score[0] + arms[1].score[0]))
    np.testing.assert_allclose(both.tau[0], arms[0].tau[0])
    for g, arm in zip(ARMS, arms, strict=True):
        np.testing.assert_allclose(both.best_theta[:, list(g)], arm.best_theta, atol=1e-9)
    one_phase = _fit(prim.with_(dof_groups=None), y, scale, 20, ends)
    assert np.all(both.score[0] >= one_phase.score[0] - 1e-12)
    assert np.any(both.score[0] > one_phase.score[0] + 0.05)


def test_two_arms_with_their_own_timing_are_recognised_with_a_phase_each(two_arm_demos):
    """Two minutes of held-out two-arm movements: with one phase for all six DOF, held-out
    instances miss their primitive and some are learned as new; with a phase per arm,
    every label is right and nothing is learned."""
    seq = lr.recording(120.0)

    def run(groups):
        lib = [
            engine.train_primitive(list(v), DT, name=k, dof_groups=groups)
            for k, v in two_arm_demos.items()
        ]
        result = engine.segment(seq.positions, DT, lib)
        return lr.accuracy(result.segments, seq), sum(s.learned for s in result.segments)

    (acc, learned), (acc_one, learned_one) = run(ARMS), run(None)
    assert acc["segments_correct"] == len(seq.labels) and learned == 0
    assert acc_one["segments_correct"] < len(seq.labels) and learned_one > 0


def test_dof_groups_survive_the_document_round_trip(two_arm_demos):
    name = sorted(two_arm_demos)[0]
    prim = engine.train_primitive(two_arm_demos[name], DT, name=name, dof_groups=ARMS)
    doc = prim.to_dict()
    assert doc["dof_groups"] == [[0, 1, 2], [3, 4, 5]]
    back = Primitive.from_dict(doc)
    assert back.dof_groups == ARMS
    assert back.phase_group.tolist() == [0, 0, 0, 1, 1, 1]
    assert "dof_groups" not in prim.with_(dof_groups=None).to_dict()


@pytest.mark.parametrize(
    "groups",
    [((0, 1, 2, 3, 4, 5),), ((0, 1, 2), (3, 4)), ((0, 1, 2), (2, 3, 4, 5)), ((0, 1, 2), ())],
    ids=["one-group", "a-dof-missing", "a-dof-twice", "an-empty-group"],
)
def test_groups_that_do_not_split_the_dof_are_refused(two_arm_demos, groups):
    name = sorted(two_arm_demos)[0]
    prim = engine.train_primitive(two_arm_demos[name], DT, name=name)
    with pytest.raises(InvalidPrimitiveError, match="dof_groups"):
        prim.with_(dof_groups=groups)


def test_a_rhythmic_primitive_takes_no_groups():
    t = np.arange(0, 6.0, DT)
    circles = [
        np.column_stack([np.cos(2 * np.pi * t / p), np.sin(2 * np.pi * t / p)])
        for p in (1.0, 1.1, 0.9)
    ]
    with pytest.raises(InvalidTrajectoryError, match="dof_groups"):
        engine.train_primitive(
            circles, DT, name="circles", kind="rhythmic", dof_groups=((0,), (1,))
        )
