"""Every real CSV/TSV/TRC export in shared/data/csv reads (or is refused) as its README says."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from service.ingest import (
    AmbiguousStreamError,
    GapTooLongError,
    RateRequiredError,
    ReadOptions,
    StreamNotFoundError,
    detect_format,
    inspect_recording,
    read_trajectories,
    read_trajectory,
)

FORMATS = {
    "optitrack_motive_v1.21_rigidbody_markers.csv": "optitrack",
    "optitrack_motive_v1.23_rigidbodies.csv": "optitrack",
    "optitrack_motive_v1.23_unlabeled_markers_gaps.csv": "optitrack",
    "vicon_nexus_trajectories.csv": "vicon",
    "qualisys_qtm_3d.tsv": "qualisys",
    "trc_opensim_subject01_walk1.trc": "trc",
    "trc_opensim_rajagopal_walk.trc": "trc",
    "trc_comma_separated_pyomeca.trc": "trc",
    "generic_headerless_markers_vicon.csv": "csv",
    "generic_headerless_pose_240hz.csv": "csv",
}


def _read(csv_dir: Path, name: str) -> bytes:
    return (csv_dir / name).read_bytes()


def test_every_shared_file_is_covered(csv_dir: Path) -> None:
    """The table above names every data file in the folder."""
    present = {p.name for p in csv_dir.iterdir() if p.suffix in {".csv", ".tsv", ".trc"}}
    assert present == set(FORMATS)


@pytest.mark.parametrize(("name", "fmt"), sorted(FORMATS.items()))
def test_format_is_detected_from_content(csv_dir: Path, name: str, fmt: str) -> None:
    """The format comes from the bytes, and inspecting lists at least one stream."""
    data = _read(csv_dir, name)
    assert detect_format(data) == fmt
    info = inspect_recording(data)
    assert info.format == fmt and info.streams


def test_optitrack_v121_lists_rigid_body_and_markers(csv_dir: Path) -> None:
    """13 streams (1 body, 3 body markers, 9 markers); the body reads at 120 Hz in metres."""
    data = _read(csv_dir, "optitrack_motive_v1.21_rigidbody_markers.csv")
    names = [s.name for s in inspect_recording(data).streams]
    assert len(names) == 13 and "Rigid Body 1" in names and "Rigid Body 1:Marker1" in names
    with pytest.raises(AmbiguousStreamError) as info:
        read_trajectory(data)
    assert "Rigid Body 1" in info.value.candidates
    traj = read_trajectory(data, ReadOptions(body="Rigid Body 1"))
    assert traj.sample_rate == 120.0 and traj.n_samples == 250 and traj.units == "m"
    assert traj.channels == ("Rigid Body 1.X", "Rigid Body 1.Y", "Rigid Body 1.Z")
    first = (csv_dir / "optitrack_motive_v1.21_rigidbody_markers.csv").read_text().splitlines()[7]
    cells = first.split(",")
    np.testing.assert_allclose(traj.positions[0], [float(c) for c in cells[6:9]])


def test_optitrack_v123_frame_jumps_are_gaps_and_split_into_blocks(csv_dir: Path) -> None:
    """Frame numbers jump 4 times: refused with 4 gaps, or split into 5 pieces."""
    data = _read(csv_dir, "optitrack_motive_v1.23_rigidbodies.csv")
    assert [s.name for s in inspect_recording(data).streams] == ["device02", "device03", "device05"]
    with pytest.raises(GapTooLongError) as info:
        read_trajectory(data, ReadOptions(body="device02", max_gap=1.0))
    assert len(info.value.gaps) == 4
    assert info.value.gaps[0][1] - info.value.gaps[0][0] > 30  # 3562 frames at 100 Hz
    pieces = read_trajectories(data, ReadOptions(body="device02", split=True, max_gap=1.0))
    assert len(pieces) == 5
    assert sum(p.n_samples for p in pieces) >= 900
    assert pieces[0].timestamps_ns[0] == 722_100_000_000


def test_optitrack_mostly_empty_markers_are_refused_for_gaps(csv_dir: Path) -> None:
    """A marker that is mostly occluded raises GapTooLongError, not a made-up path."""
    data = _read(csv_dir, "optitrack_motive_v1.23_unlabeled_markers_gaps.csv")
    with pytest.raises(GapTooLongError):
        read_trajectory(data, ReadOptions(body="Unlabeled 2382"))


def test_vicon_marker_reads_in_metres_with_short_gaps_filled(csv_dir: Path) -> None:
    """Vicon mm positions become metres; the first sample equals the file's cell / 1000."""
    data = _read(csv_dir, "vicon_nexus_trajectories.csv")
    info = inspect_recording(data)
    assert len(info.streams) == 51 and info.streams[0].units == "mm"
    traj = read_trajectory(data, ReadOptions(body="Daphnee:ASISr", max_gap=0.5))
    assert traj.units == "m" and traj.source_units == "mm" and traj.sample_rate == 100.0
    row = (csv_dir / "vicon_nexus_trajectories.csv").read_text().splitlines()[5].split(",")
    col = 2 + 3 * 8  # Daphnee:ASISr is the 9th marker
    if row[col]:
        np.testing.assert_allclose(traj.positions[0], np.array(row[col : col + 3], float) / 1000)
    assert read_trajectory(data, ReadOptions(body="ASISr", max_gap=0.5)).source == "Daphnee:ASISr"


def test_qualisys_markers_read_at_100_hz_in_metres(csv_dir: Path) -> None:
    """QTM TSV: 15 markers, 2000 frames, mm converted to m."""
    data = _read(csv_dir, "qualisys_qtm_3d.tsv")
    assert len(inspect_recording(data).streams) == 15
    traj = read_trajectory(data, ReadOptions(body="New 0000"))
    assert traj.n_samples == 2000 and traj.sample_rate == 100.0 and traj.units == "m"
    assert not traj.missing.any()
    row = (csv_dir / "qualisys_qtm_3d.tsv").read_text().splitlines()[12].split("\t")
    np.testing.assert_allclose(traj.positions[0], np.array(row[2:5], float) / 1000)


@pytest.mark.parametrize(
    ("name", "rate", "frames", "marker"),
    [
        ("trc_opensim_subject01_walk1.trc", 60.0, 151, "R.ASIS"),
        ("trc_opensim_rajagopal_walk.trc", 100.0, 238, "R.Shoulder"),
        ("trc_comma_separated_pyomeca.trc", 100.0, 93, "ASISl"),
    ],
)
def test_trc_markers_read_with_header_rate_and_units(
    csv_dir: Path, name: str, rate: float, frames: int, marker: str
) -> None:
    """Tab, padded and comma TRC files give 41/41/51 markers at the header rate, in metres."""
    data = _read(csv_dir, name)
    info = inspect_recording(data)
    assert len(info.streams) in (41, 51)
    traj = read_trajectory(data, ReadOptions(body=marker, max_gap=0.5))
    assert traj.sample_rate == rate and traj.n_samples == frames and traj.units == "m"


def test_truncated_trc_warns_that_the_header_claims_more_frames(csv_dir: Path) -> None:
    """NumFrames says 652 but 93 rows are there: read them and warn."""
    data = _read(csv_dir, "trc_comma_separated_pyomeca.trc")
    traj = read_trajectory(data, ReadOptions(body="ASISl"))
    assert any("652" in w and "93" in w for w in traj.warnings)


def test_unknown_marker_lists_the_candidates(csv_dir: Path) -> None:
    """A body that is not in the file: StreamNotFoundError listing the markers."""
    data = _read(csv_dir, "trc_opensim_subject01_walk1.trc")
    with pytest.raises(StreamNotFoundError) as info:
        read_trajectory(data, ReadOptions(body="Nose"))
    assert "R.ASIS" in info.value.candidates


def test_headerless_marker_csv_needs_a_rate_then_reads_columns(csv_dir: Path) -> None:
    """Frame counter, no header: a rate is needed; columns pick one marker (mm, no unit)."""
    data = _read(csv_dir, "generic_headerless_markers_vicon.csv")
    with pytest.raises(RateRequiredError):
        read_trajectory(data)
    info = inspect_recording(data)
    assert info.streams[0].sample_rate == 0.0 and any("rate" in w for w in info.warnings)
    traj = read_trajectory(data, ReadOptions(rate=100.0, columns=("c2", "c3", "c4")))
    assert traj.n_samples == 580 and traj.channels == ("c2", "c3", "c4")
    np.testing.assert_allclose(traj.positions[0], [44.1628, -276.862, 675.697])


def test_headerless_pose_csv_reads_at_240_hz(csv_dir: Path) -> None:
    """First column is time in seconds: 240 Hz, 7 channels (position + quaternion)."""
    data = _read(csv_dir, "generic_headerless_pose_240hz.csv")
    traj = read_trajectory(data)
    assert traj.sample_rate == 240.0 and traj.n_dof == 7
    assert traj.n_samples == pytest.approx(7745, abs=1)
    position = read_trajectory(data, ReadOptions(columns=("1", "2", "3")))
    np.testing.assert_allclose(
        position.positions[0], [-0.2671980559825897, 1.386193037033081, 2.0534555912017822]
    )
