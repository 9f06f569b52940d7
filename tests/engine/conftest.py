"""Shared, session-scoped fixtures of the engine tests: the drawing library and sequences.

Training the ten drawing primitives and segmenting a sequence take seconds, so both are
done once per session; tests must not mutate what these fixtures return.

Import engine names from their modules (``engine.primitives.training``,
``engine.segmentation.pipeline``), not from ``engine``: with ``tests/engine/__init__.py``
and no ``tests/__init__.py``, pytest's default import mode imports this directory as the
package ``engine``, which shadows the real package's ``__init__`` (its submodules still
resolve through the editable install). ``test_exported_members.py`` checks the real
package in a subprocess.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import pytest

from engine.primitives.primitive import Primitive
from engine.primitives.training import train_primitive
from engine.segmentation.pipeline import segment
from engine.segmentation.result import SegmentationResult
from fixtures import drawing
from fixtures.sequences import LabelledSequence, make_sequence

#: Seeds of the paper-style sequences the segmentation tests run on.
SEQUENCE_SEEDS = (0, 1, 2)


@pytest.fixture(scope="session")
def drawing_library() -> list[Primitive]:
    """The ten drawing primitives, each trained on ten demonstrations (seed 0)."""
    demos, dt = drawing.library_demonstrations(0)
    return [train_primitive(v, dt, name=k) for k, v in demos.items()]


@pytest.fixture(scope="session")
def drawing_demonstrations() -> dict[str, list[np.ndarray]]:
    """The training demonstrations of the drawing library (metres, 100 Hz)."""
    demos, _ = drawing.library_demonstrations(0)
    return demos


@pytest.fixture(scope="session")
def held_out_instances() -> dict[str, list[np.ndarray]]:
    """Held-out instances of every drawing primitive (``test_instances(1)``)."""
    return drawing.test_instances(1)


@pytest.fixture(scope="session")
def paper_sequence(held_out_instances) -> Callable[..., LabelledSequence]:
    """Factory of paper-style test sequences: ``paper_sequence(seed, n_segments=5)``."""
    cache: dict[tuple[int, int], LabelledSequence] = {}

    def make(seed: int, n_segments: int = 5) -> LabelledSequence:
        key = (seed, n_segments)
        if key not in cache:
            cache[key] = make_sequence(
                held_out_instances,
                drawing.DT,
                np.random.default_rng(seed),
                n_segments=n_segments,
                variant="paper",
            )
        return cache[key]

    return make


@pytest.fixture(scope="session")
def global_results(drawing_library, paper_sequence) -> dict[int, SegmentationResult]:
    """Global-search segmentations (default options) of the sequences of SEQUENCE_SEEDS."""
    return {
        seed: segment(paper_sequence(seed).positions, drawing.DT, drawing_library)
        for seed in SEQUENCE_SEEDS
    }
