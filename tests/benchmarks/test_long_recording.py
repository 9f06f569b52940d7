"""``benchmarks.long_recording``: the 6-DOF data and a short in-process run.

The full run (2 minutes of recording, ``--service``) is run by hand (README, "Speed");
here a 10 s recording goes through ``main`` once, and nothing is timed.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from benchmarks import long_recording as lr
from benchmarks.real_service import csv_text
from fixtures import kitchen


@pytest.fixture(scope="module")
def report(tmp_path_factory: pytest.TempPathFactory) -> dict:
    """``--seconds 10 --repeats 1`` as written to ``--json``."""
    out = tmp_path_factory.mktemp("long") / "long.json"
    assert lr.main(["--seconds", "10", "--repeats", "1", "--json", str(out)]) == 0
    return json.loads(out.read_text())


def test_a_six_dof_primitive_is_two_kitchen_movements_one_per_arm() -> None:
    """A+D: the left arm is A itself, the right arm D resampled to A's length, shifted."""
    six = lr.two_arm_instances(0, 2)
    three = kitchen.instances(0, 2, dt=lr.DT)
    assert sorted(six) == ["A+D", "B+E", "C+F", "D+G", "E+A", "F+B", "G+C"]
    for y, a, d in zip(six["A+D"], three["A"], three["D"], strict=True):
        assert y.shape == (a.shape[0], 6)
        np.testing.assert_array_equal(y[:, :3], a)
        np.testing.assert_allclose(y[0, 3:], d[0] + lr.ARM_OFFSET)
        np.testing.assert_allclose(y[-1, 3:], d[-1] + lr.ARM_OFFSET)


def test_the_recording_is_cut_to_exactly_its_length_with_the_truth_up_to_there() -> None:
    """7 s: 700 samples, every cut inside, one label more than cuts, arms apart."""
    seq = lr.recording(7.0)
    assert seq.positions.shape == (700, 6)
    assert all(0 < c < 700 for c in seq.cuts) and len(seq.labels) == len(seq.cuts) + 1
    assert seq.boundaries[-1] == 700
    # the sequence starts at rest, both arms at their start (smoothing moves it < 1 mm)
    np.testing.assert_allclose(
        seq.positions[0, 3:] - seq.positions[0, :3], lr.ARM_OFFSET, atol=1e-3
    )


def test_the_six_column_csv_reads_back_at_100_hz() -> None:
    """The recording's CSV, as uploaded, is read by the service as 6 DOF at 100 Hz."""
    from service.ingest import read_trajectory

    seq = lr.recording(3.0)
    text = csv_text(np.arange(300) * lr.DT, seq.positions, lr.COLUMNS)
    read = read_trajectory(text.encode())
    assert read.sample_rate == pytest.approx(100.0)
    np.testing.assert_allclose(read.positions, seq.positions, atol=1e-9)


def test_csv_text_refuses_positions_that_do_not_fit_the_header() -> None:
    """Six position columns under the default x,y,z header raise ValueError."""
    with pytest.raises(ValueError, match="columns"):
        csv_text(np.arange(5) * 0.01, np.zeros((5, 6)))


def test_a_short_run_segments_the_whole_recording_and_scores_it(report: dict) -> None:
    """1000 samples of 6 DOF, a segment per 2 s at least, the score's fields all there."""
    data, run = report["data"], report["in_process"]
    assert (data["samples"], data["n_dof"], data["rate_hz"]) == (1000, 6, 100.0)
    assert data["primitives"] == 7 and data["true_segments"] == len(data["cuts"]) + 1
    assert report["options"]["learn"] is True and "service" not in report
    assert len(run["seconds"]) == 1
    assert run["segments"] >= data["seconds"] / 2
    assert run["primitives_learned"] >= 0
    accuracy = run["accuracy"]
    assert accuracy["cuts"] == data["true_segments"] == accuracy["segments"]
    # the held-out movements of this seed are all in the library: at most one miss each
    assert accuracy["cuts"] - 1 <= accuracy["cuts_correct"] <= accuracy["cuts"]
    assert accuracy["segments"] - 1 <= accuracy["segments_correct"] <= accuracy["segments"]
    assert isinstance(accuracy["sequence_correct"], bool)


def test_the_table_has_the_in_process_row_with_its_score(report: dict) -> None:
    """One row per path run: here in_process only, with its cuts and labels right."""
    lines = lr.format_table(report).splitlines()
    a = report["in_process"]["accuracy"]
    row = next(line for line in lines if line.startswith("in_process")).replace(" ", "")
    assert f"{a['cuts_correct']}/{a['cuts']}{a['segments_correct']}/{a['segments']}" in row
    assert not any(line.startswith("service") for line in lines)


def test_nonsense_arguments_are_refused(tmp_path: Path) -> None:
    """--repeats 0 or a recording shorter than 2 s is a usage error."""
    for argv in (["--repeats", "0"], ["--seconds", "1"]):
        with pytest.raises(SystemExit):
            lr.main([*argv, "--json", str(tmp_path / "x.json")])
