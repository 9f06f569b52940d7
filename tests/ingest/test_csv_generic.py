"""Generic CSV/TSV: headers, time columns, delimiters, units, selection and bad cells."""

from __future__ import annotations

import codecs

import numpy as np
import pytest

from service.ingest import (
    GapTooLongError,
    NonFiniteError,
    NonMonotonicTimeError,
    NonNumericError,
    RateRequiredError,
    ReadOptions,
    RepeatedTimeError,
    StreamNotFoundError,
    TimeRangeError,
    TooLongError,
    TooShortError,
    detect_format,
    inspect_recording,
    read_trajectories,
    read_trajectory,
)
from tests.ingest.recordings import csv_text, sine_positions


def _table(rng: np.random.Generator, n: int = 100, rate: float = 100.0) -> np.ndarray:
    t = np.arange(n) / rate
    return np.column_stack([t, sine_positions(n, rng)])


def test_header_with_time_column_reads_positions_and_rate(rng) -> None:
    """t,x,y,z in seconds gives the rate, the channels and the positions unchanged."""
    rows = _table(rng)
    data = csv_text(["t", "x", "y", "z"], rows).encode()
    traj = read_trajectory(data)
    assert detect_format(data) == "csv"
    assert traj.channels == ("x", "y", "z")
    assert traj.sample_rate == 100.0
    assert traj.n_samples == 100
    np.testing.assert_allclose(traj.positions, rows[:, 1:], atol=1e-8)
    assert not traj.missing.any()


@pytest.mark.parametrize(
    ("sep", "eol", "bom", "decimal_comma"),
    [
        (",", "\n", b"", False),
        (";", "\r\n", b"", False),
        ("\t", "\r\n", codecs.BOM_UTF8, False),
        (";", "\n", codecs.BOM_UTF8, True),
    ],
)
def test_delimiters_line_endings_and_bom_give_the_same_trajectory(
    rng, sep: str, eol: str, bom: bytes, decimal_comma: bool
) -> None:
    """Comma, semicolon (also with decimal commas), tab; CRLF; a BOM: all read alike."""
    rows = _table(rng)
    text = csv_text(["time", "x", "y", "z"], rows, sep=sep, eol=eol)
    if decimal_comma:
        text = text.replace(".", ",")
    traj = read_trajectory(bom + text.encode())
    np.testing.assert_allclose(traj.positions, rows[:, 1:], atol=1e-8)
    assert traj.channels == ("x", "y", "z")


def test_utf16_with_bom_is_decoded(rng) -> None:
    """A UTF-16 export (with BOM) reads like UTF-8."""
    text = csv_text(["t", "x"], _table(rng)[:, :2])
    assert read_trajectory(text.encode("utf-16")).n_samples == 100


def test_time_column_in_milliseconds_is_converted(rng) -> None:
    """'time (ms)' is read as milliseconds."""
    rows = _table(rng)
    rows[:, 0] *= 1000
    traj = read_trajectory(csv_text(["time (ms)", "x", "y", "z"], rows).encode())
    assert traj.sample_rate == 100.0
    assert (traj.timestamps_ns[1] - traj.timestamps_ns[0]) == 10_000_000


def test_length_unit_in_column_names_is_converted_to_metres(rng) -> None:
    """x (mm) columns come out in metres with source_units mm."""
    rows = _table(rng)
    rows[:, 1:] *= 1000
    traj = read_trajectory(csv_text(["t", "x (mm)", "y (mm)", "z (mm)"], rows).encode())
    assert traj.units == "m" and traj.source_units == "mm"
    assert traj.channels == ("x", "y", "z")
    np.testing.assert_allclose(traj.positions, rows[:, 1:] / 1000, atol=1e-9)


def test_headerless_without_time_column_needs_a_rate(rng) -> None:
    """Integer frame counter and no rate: the error says a rate is needed."""
    rows = np.column_stack([np.arange(1, 51), sine_positions(50, rng)])
    data = csv_text(None, rows).encode()
    with pytest.raises(RateRequiredError, match="rate"):
        read_trajectory(data)
    traj = read_trajectory(data, ReadOptions(rate=50.0))
    assert traj.sample_rate == 50.0 and traj.n_dof == 3


def test_headerless_fractional_first_column_is_time(rng) -> None:
    """An increasing fractional first column is read as seconds."""
    rows = _table(rng, rate=240.0)
    traj = read_trajectory(csv_text(None, rows).encode())
    assert traj.sample_rate == 240.0
    assert traj.channels == ("c1", "c2", "c3")


def test_header_without_time_column_uses_the_given_rate(rng) -> None:
    """No time column plus rate=: samples are 1/rate apart."""
    data = csv_text(["x", "y", "z"], sine_positions(40, rng)).encode()
    with pytest.raises(RateRequiredError):
        read_trajectory(data)
    traj = read_trajectory(data, ReadOptions(rate=25.0))
    assert traj.n_samples == 40 and traj.dt == pytest.approx(0.04)


def test_columns_option_selects_channels_and_unknown_column_lists_candidates(rng) -> None:
    """columns= picks channels; a wrong name raises with the available columns."""
    data = csv_text(["t", "x", "y", "z"], _table(rng)).encode()
    traj = read_trajectory(data, ReadOptions(columns=("z", "x")))
    assert traj.channels == ("z", "x")
    with pytest.raises(StreamNotFoundError) as info:
        read_trajectory(data, ReadOptions(columns=("w",)))
    assert info.value.candidates == ("x", "y", "z")


def test_body_option_selects_columns_by_prefix(rng) -> None:
    """body='hand' selects hand_x, hand_y, hand_z out of a wider table."""
    rows = np.column_stack([_table(rng), sine_positions(100, rng)])
    header = ["t", "hand_x", "hand_y", "hand_z", "elbow_x", "elbow_y", "elbow_z"]
    traj = read_trajectory(csv_text(header, rows).encode(), ReadOptions(body="hand"))
    assert traj.channels == ("hand_x", "hand_y", "hand_z")


def test_whole_numeric_table_is_one_stream(rng) -> None:
    """Inspecting a generic CSV shows one stream with every channel."""
    info = inspect_recording(csv_text(["t", "a", "b"], _table(rng)[:, :3]).encode())
    assert info.format == "csv"
    assert [(s.name, s.dof, s.n_samples) for s in info.streams] == [("csv", 2, 100)]


def test_non_numeric_cell_names_line_and_column(rng) -> None:
    """A word among numbers is refused with its line and column."""
    text = csv_text(["t", "x", "y"], _table(rng)[:, :3]).splitlines()
    text[5] = text[5].split(",")[0] + ",abc,1.0"
    with pytest.raises(NonNumericError, match=r"line 6, column 2 \('x'\)"):
        read_trajectory("\n".join(text).encode())


@pytest.mark.parametrize("token", ["nan", "inf", "-Infinity"])
def test_non_finite_cells_are_refused(rng, token: str) -> None:
    """NaN and infinity spelled out in a cell are errors, not gaps."""
    text = csv_text(["t", "x"], _table(rng)[:, :2]).splitlines()
    text[3] = text[3].split(",")[0] + "," + token
    with pytest.raises(NonFiniteError, match="line 4"):
        read_trajectory("\n".join(text).encode())


def test_time_going_backwards_is_refused_with_its_line(rng) -> None:
    """A table must be in time order."""
    rows = _table(rng)
    rows[[10, 11]] = rows[[11, 10]]
    with pytest.raises(NonMonotonicTimeError, match="line 13"):
        read_trajectory(csv_text(["t", "x", "y", "z"], rows).encode())


def test_constant_time_column_is_refused(rng) -> None:
    """All rows at the same time: RepeatedTimeError."""
    rows = _table(rng)
    rows[:, 0] = 1.0
    with pytest.raises(RepeatedTimeError):
        read_trajectory(csv_text(["t", "x", "y", "z"], rows).encode())


def test_repeated_time_keeps_the_last_row_and_warns(rng) -> None:
    """Duplicate stamps: the later row wins and a warning says so."""
    rows = _table(rng)
    rows = np.insert(rows, 20, rows[20] + [0, 9, 9, 9], axis=0)
    traj = read_trajectory(csv_text(["t", "x", "y", "z"], rows).encode())
    assert traj.n_samples == 100
    assert traj.positions[20, 0] == pytest.approx(rows[21, 1])
    assert any("repeated" in w for w in traj.warnings)


@pytest.mark.parametrize("n_rows", [1, 5])
def test_too_few_rows_are_refused(rng, n_rows: int) -> None:
    """One row, or a handful, cannot be segmented."""
    with pytest.raises(TooShortError):
        read_trajectory(csv_text(["t", "x"], _table(rng, n=n_rows)[:, :2]).encode())


def test_resampling_past_the_sample_limit_is_refused(rng) -> None:
    """A rate that would make more than MAX_SAMPLES samples raises TooLongError."""
    data = csv_text(["t", "x"], _table(rng)[:, :2]).encode()
    with pytest.raises(TooLongError):
        read_trajectory(data, ReadOptions(rate=1e10))


def test_irregular_times_are_resampled_to_the_median_rate(rng) -> None:
    """Jittered times become a uniform grid at the median rate, values interpolated."""
    t = np.arange(200) * 0.01 + rng.uniform(-0.002, 0.002, size=200)
    x = 2.0 * t + 1.0  # linear, so interpolation is exact
    traj = read_trajectory(csv_text(["t", "x"], np.column_stack([t, x])).encode())
    assert np.allclose(
        np.diff(traj.timestamps_ns), traj.timestamps_ns[1] - traj.timestamps_ns[0], atol=1
    )
    grid_s = traj.timestamps_ns / 1e9
    np.testing.assert_allclose(traj.positions[:, 0], 2.0 * grid_s + 1.0, atol=1e-6)
    assert 95 < traj.sample_rate < 105


def test_rate_option_resamples(rng) -> None:
    """rate=50 halves a 100 Hz recording."""
    traj = read_trajectory(csv_text(["t", "x"], _table(rng)[:, :2]).encode(), ReadOptions(rate=50))
    assert traj.sample_rate == 50.0 and traj.n_samples == 50


def test_short_gap_is_filled_and_marked(rng) -> None:
    """Five missing rows at 100 Hz (0.06 s) are interpolated and flagged missing."""
    rows = np.delete(_table(rng), range(40, 45), axis=0)
    traj = read_trajectory(csv_text(["t", "x", "y", "z"], rows).encode())
    assert traj.n_samples == 100
    assert np.flatnonzero(traj.missing).tolist() == list(range(40, 45))
    assert any("filled 1 short gap" in w for w in traj.warnings)


def test_long_gap_is_refused_with_where_it_is_or_split(rng) -> None:
    """A 0.5 s hole raises GapTooLongError with its interval; split=True gives two pieces."""
    rows = np.delete(_table(rng, n=300), range(100, 150), axis=0)
    data = csv_text(["t", "x", "y", "z"], rows).encode()
    with pytest.raises(GapTooLongError) as info:
        read_trajectory(data)
    ((start, end),) = info.value.gaps
    assert start == pytest.approx(0.99) and end == pytest.approx(1.50)
    assert "0.990..1.500 s" in str(info.value)
    pieces = read_trajectories(data, ReadOptions(split=True))
    assert [p.n_samples for p in pieces] == [100, 150]
    assert read_trajectory(data, ReadOptions(max_gap=1.0)).n_samples == 300


def test_time_range_selects_seconds_from_the_first_sample(rng) -> None:
    """time_range=(0.5, 0.8) keeps 31 samples starting at 0.5 s."""
    rows = _table(rng)
    rows[:, 0] += 7.0
    traj = read_trajectory(
        csv_text(["t", "x", "y", "z"], rows).encode(), ReadOptions(time_range=(0.5, 0.8))
    )
    assert traj.n_samples == 31
    assert traj.timestamps_ns[0] == 7_500_000_000


def test_empty_time_range_is_refused(rng) -> None:
    """A range past the end of the recording raises TimeRangeError."""
    with pytest.raises(TimeRangeError):
        read_trajectory(
            csv_text(["t", "x"], _table(rng)[:, :2]).encode(), ReadOptions(time_range=(50, 60))
        )
