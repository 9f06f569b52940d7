"""engine.prepare_library: a library's tables built ahead, found by the next segmentation."""

from __future__ import annotations

import numpy as np
import pytest

import engine
from engine.matching import bank_stack, entries
from fixtures import drawing
from fixtures.sequences import make_sequence


@pytest.fixture(scope="module")
def library():
    demos, dt = drawing.library_demonstrations(0)
    names = ("line", "semicircle-up", "squiggle-h")
    return [engine.train_primitive(demos[k], dt, name=k) for k in names], dt


def _clear() -> None:
    entries._entries.clear()
    bank_stack._factors.clear()
    bank_stack._stacks.clear()


def _memo_sizes() -> tuple[int, int, int]:
    return len(entries._entries), len(bank_stack._factors), len(bank_stack._stacks)


@pytest.mark.parametrize("search", ["global", "greedy"])
def test_a_prepared_library_is_segmented_without_building_tables(library, search) -> None:
    """After prepare_library on the recording's grid, segment adds nothing to the memos."""
    lib, dt = library
    tests = drawing.test_instances(1)
    seq = make_sequence(
        {k: tests[k] for k in ("line", "semicircle-up", "squiggle-h")},
        dt,
        np.random.default_rng(3),
    )
    options = engine.SegmentOptions(search=search, learn=False)
    _clear()
    assert engine.prepare_library(lib, dt, options) == len(lib)
    prepared = _memo_sizes()
    assert prepared[0] == len(lib) and prepared[2] == 1
    result = engine.segment(seq.positions, dt, lib, options)
    assert result.segments and _memo_sizes() == prepared


def test_another_grid_is_not_what_was_prepared(library) -> None:
    """Tables prepared for 100 Hz do not serve a 50 Hz recording: new entries are built."""
    lib, dt = library
    _clear()
    engine.prepare_library(lib, dt)
    before = _memo_sizes()
    engine.prepare_library(lib, 2 * dt)
    assert _memo_sizes()[0] == before[0] + len(lib)


def test_dtw_and_an_empty_library_prepare_nothing(library) -> None:
    """The DTW baseline has no tables; an empty library has none to build."""
    lib, dt = library
    assert engine.prepare_library(lib, dt, engine.SegmentOptions(method="dtw")) == 0
    assert engine.prepare_library([], dt) == 0


def test_bad_sample_period_and_mixed_dof_are_refused(library) -> None:
    """A non-positive dt and primitives of different DOF raise engine errors."""
    lib, dt = library
    with pytest.raises(engine.InvalidTrajectoryError):
        engine.prepare_library(lib, 0.0)
    other = engine.train_primitive(
        [np.linspace(0, 1, 60)[:, None] * [1.0, 2.0, 3.0]] * 3, dt, name="3d"
    )
    with pytest.raises(engine.LibraryMismatchError):
        engine.prepare_library([*lib, other], dt)
