"""Whatever the bytes, readers raise IngestError or return a valid Trajectory."""

from __future__ import annotations

import contextlib

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from service.ingest import (
    IngestError,
    ReadOptions,
    Trajectory,
    detect_format,
    inspect_recording,
    read_trajectories,
)
from service.ingest.reader import TABLE_READERS
from tests.ingest.recordings import ros2_pose_mcap, sine_positions
from tests.ingest.strategies import MCAP_MAGIC, lab_prefixes, options, table_text

FAST = settings(max_examples=120, deadline=None, suppress_health_check=[HealthCheck.too_slow])


def _check(data: bytes, opts: ReadOptions | None = None) -> None:
    """Run every entry point; only IngestError may escape, and results must be valid."""
    opts = opts or ReadOptions()
    with contextlib.suppress(IngestError):
        detect_format(data)
    with contextlib.suppress(IngestError):
        inspect_recording(data, opts)
    try:
        pieces = read_trajectories(data, opts)
    except IngestError:
        return
    for traj in pieces:
        _assert_valid(traj)


def _assert_valid(traj: Trajectory) -> None:
    n = traj.n_samples
    assert traj.timestamps_ns.shape == (n,) and traj.missing.shape == (n,)
    assert traj.positions.shape == (n, len(traj.channels))
    assert np.all(np.isfinite(traj.positions))
    assert np.all(np.diff(traj.timestamps_ns) > 0)
    assert traj.sample_rate > 0


@FAST
@given(st.binary(max_size=2000))
def test_arbitrary_bytes_raise_only_ingest_errors(data: bytes) -> None:
    """Random bytes never crash a reader."""
    _check(data)


@FAST
@given(st.binary(max_size=600))
def test_bytes_after_the_mcap_magic_raise_only_ingest_errors(tail: bytes) -> None:
    """Garbage that starts like an MCAP file never crashes the MCAP reader."""
    _check(MCAP_MAGIC + tail)


@FAST
@given(st.text(max_size=1500))
def test_arbitrary_text_raises_only_ingest_errors(text: str) -> None:
    """Random Unicode text never crashes a reader."""
    _check(text.encode("utf-8"))


@FAST
@given(table_text, options)
def test_table_like_text_with_any_options_raises_only_ingest_errors(
    text: str, opts: ReadOptions
) -> None:
    """Numbers, blanks and words in rows, with any read options."""
    _check(text.encode(), opts)


@FAST
@given(lab_prefixes, table_text)
def test_lab_headers_with_garbage_bodies_raise_only_ingest_errors(prefix: str, body: str) -> None:
    """Each lab layout's header followed by arbitrary rows."""
    _check((prefix + body).encode())


@pytest.mark.parametrize("fmt", sorted(TABLE_READERS))
@settings(max_examples=60, deadline=None)
@given(text=st.text(min_size=1, max_size=800))
def test_each_table_reader_raises_only_ingest_errors(fmt: str, text: str) -> None:
    """Every table reader, called directly on any lines, raises only IngestError."""
    lines = text.splitlines() or [text]
    with contextlib.suppress(IngestError):
        TABLE_READERS[fmt](lines, ReadOptions())


_VALID = ros2_pose_mcap(
    1_000_000_000 + np.arange(60, dtype=np.int64) * 10_000_000,
    sine_positions(60, np.random.default_rng(7)),
    chunk_size=512,
)


@FAST
@given(st.lists(st.tuples(st.integers(0, len(_VALID) - 1), st.integers(0, 255)), max_size=8),
       st.integers(8, len(_VALID)))  # fmt: skip
def test_damaged_mcap_raises_only_ingest_errors(flips: list[tuple[int, int]], cut: int) -> None:
    """A real MCAP with bytes overwritten and its end cut never crashes the reader."""
    data = bytearray(_VALID[:cut])
    for pos, value in flips:
        if pos < len(data):
            data[pos] = value
    _check(bytes(data))
