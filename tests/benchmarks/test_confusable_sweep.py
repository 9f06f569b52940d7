"""``benchmarks.confusable_sweep``: experiments change one thing and put it back."""

from __future__ import annotations

import numpy as np
import pytest

import engine.matching.scoring as scoring
from benchmarks.confusable_sweep import EXPERIMENTS, _equal_noise, patched
from engine.primitives.training import train_primitive
from fixtures import drawing


def test_a_patched_constant_is_restored_even_after_an_error():
    """Inside the block the constant has the experiment's value; afterwards its own again."""
    before = scoring.GOAL_PRIOR
    assert before != 0.5
    with pytest.raises(RuntimeError), patched((scoring, "GOAL_PRIOR", 0.5)):
        assert scoring.GOAL_PRIOR == 0.5
        raise RuntimeError("the run failed")
    after = scoring.GOAL_PRIOR
    assert after == before


def test_every_experiment_patches_an_existing_constant():
    """A renamed engine constant fails here rather than patching a new, unread attribute."""
    for name, (patch, _) in EXPERIMENTS.items():
        if patch is not None:
            module, attribute, _ = patch
            assert hasattr(module, attribute), name


def test_equal_noise_gives_every_primitive_the_geometric_mean():
    """Noise (1, 4) and (4, 1) per DOF both become (2, 2)."""
    demos, dt = drawing.library_demonstrations(0)
    line = train_primitive(demos["line"], dt, name="line")
    library = [line.with_(noise=np.array([1.0, 4.0])), line.with_(noise=np.array([4.0, 1.0]))]
    out = _equal_noise(library)
    assert all(np.allclose(p.noise, [2.0, 2.0]) for p in out)
