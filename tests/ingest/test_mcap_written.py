"""MCAP files written by the mcap writers: ROS 2 CDR, Protobuf, JSON; compression, damage."""

from __future__ import annotations

import io

import numpy as np
import pytest
from mcap_protobuf.writer import Writer as ProtobufWriter

from service.ingest import (
    AmbiguousStreamError,
    ReadOptions,
    StreamNotFoundError,
    TruncatedFileError,
    inspect_recording,
    read_trajectory,
)
from tests.ingest.foxglove_proto import build_classes
from tests.ingest.recordings import json_mcap, ros2_pose_mcap, ros2_tf_mcap, sine_positions

T0 = 1_700_000_000_000_000_000
STEP = 10_000_000  # 100 Hz


def _times(n: int) -> np.ndarray:
    return T0 + np.arange(n, dtype=np.int64) * STEP


@pytest.mark.parametrize("compression", ["none", "zstd", "lz4"])
def test_ros2_pose_stamped_round_trips_with_each_compression(rng, compression: str) -> None:
    """PoseStamped positions and header stamps come back exactly."""
    pos = sine_positions(80, rng)
    data = ros2_pose_mcap(_times(80), pos, compression=compression, chunk_size=2048)
    traj = read_trajectory(data)
    np.testing.assert_allclose(traj.positions, pos)
    np.testing.assert_array_equal(traj.timestamps_ns, _times(80))
    assert traj.source == "/pose" and traj.units == "m" and traj.sample_rate == 100.0


def test_header_stamp_wins_over_log_time(rng) -> None:
    """Log times 3 s later than the stamps: the trajectory uses the stamps."""
    data = ros2_pose_mcap(_times(30), sine_positions(30, rng), log_offset_ns=3_000_000_000)
    assert read_trajectory(data).timestamps_ns[0] == T0


def test_tf_child_frames_are_separate_streams(rng) -> None:
    """Two child frames in each TFMessage: ambiguous until body= chooses one."""
    hand, elbow = sine_positions(50, rng), sine_positions(50, rng)
    data = ros2_tf_mcap(_times(50), {"hand": hand, "elbow": elbow})
    info = inspect_recording(data)
    assert sorted(s.name for s in info.streams) == ["/tf:elbow", "/tf:hand"]
    with pytest.raises(AmbiguousStreamError) as err:
        read_trajectory(data)
    assert set(err.value.candidates) == {"/tf:hand", "/tf:elbow"}
    np.testing.assert_allclose(read_trajectory(data, ReadOptions(body="elbow")).positions, elbow)
    with pytest.raises(StreamNotFoundError):
        read_trajectory(data, ReadOptions(topic="/tf", body="knee"))


def test_json_without_summary_reads_and_uses_log_time(rng) -> None:
    """A file with no summary section; messages without a stamp use their log time."""
    pos = sine_positions(40, rng)
    messages = [
        (int(t), {"x": p[0], "y": p[1], "z": p[2]}) for t, p in zip(_times(40), pos, strict=True)
    ]
    traj = read_trajectory(json_mcap(messages, summary=False))
    np.testing.assert_allclose(traj.positions, pos)
    assert traj.timestamps_ns[0] == T0 and traj.units == ""


def test_json_foxglove_pose_in_frame_uses_its_timestamp(rng) -> None:
    """{timestamp: {sec, nsec}, pose: {position}} reads the stamp and the position."""
    pos = sine_positions(30, rng)
    messages = [
        (
            0,
            {
                "timestamp": {"sec": int(t // 10**9), "nsec": int(t % 10**9)},
                "frame_id": "world",
                "pose": {"position": dict(zip("xyz", p, strict=True)), "orientation": {"w": 1}},
            },
        )
        for t, p in zip(_times(30), pos, strict=True)
    ]
    traj = read_trajectory(json_mcap(messages, schema_name="foxglove.PoseInFrame"))
    np.testing.assert_allclose(traj.positions, pos)
    assert traj.timestamps_ns[-1] == _times(30)[-1]


def test_unsorted_messages_are_sorted(rng) -> None:
    """Messages written out of time order come back in order, with a warning."""
    pos = sine_positions(40, rng)
    order = rng.permutation(40)
    messages = [(int(_times(40)[i]), dict(zip("xyz", pos[i], strict=True))) for i in order]
    traj = read_trajectory(json_mcap(messages, summary=False))
    np.testing.assert_allclose(traj.positions, pos)
    assert any("sorted" in w for w in traj.warnings)


def test_duplicate_stamps_keep_the_last_message(rng) -> None:
    """Two messages at one time: the later one in the file wins, with a warning."""
    pos = sine_positions(40, rng)
    messages = [
        (int(t), dict(zip("xyz", p, strict=True))) for t, p in zip(_times(40), pos, strict=True)
    ]
    messages.insert(11, (int(_times(40)[10]), {"x": 0.0, "y": 0.0, "z": 0.0}))
    traj = read_trajectory(json_mcap(messages))
    np.testing.assert_allclose(traj.positions[10], [0.0, 0.0, 0.0])
    np.testing.assert_allclose(traj.positions[11], pos[11])
    assert any("repeated" in w for w in traj.warnings)


def test_truncated_recording_reads_what_is_there_and_warns(rng) -> None:
    """A crashed recorder: the chunks before the cut are read, and a warning says so."""
    pos = sine_positions(400, rng)
    data = ros2_pose_mcap(_times(400), pos, chunk_size=1024)
    cut = data[: int(len(data) * 0.6)]
    traj = read_trajectory(cut)
    assert 100 < traj.n_samples < 400
    np.testing.assert_allclose(traj.positions, pos[: traj.n_samples])
    assert any("truncated" in w for w in traj.warnings)
    assert any("truncated" in w for w in inspect_recording(cut).warnings)


def test_mcap_cut_inside_the_header_is_refused(rng) -> None:
    """Nothing usable before the cut: TruncatedFileError."""
    data = ros2_pose_mcap(_times(20), sine_positions(20, rng))
    with pytest.raises(TruncatedFileError):
        read_trajectory(data[:30])


@pytest.fixture(scope="module")
def foxglove() -> dict[str, type]:
    return build_classes()


def _protobuf_mcap(foxglove: dict[str, type], n: int, pos: np.ndarray) -> bytes:
    buf = io.BytesIO()
    writer = ProtobufWriter(buf)
    for i, t in enumerate(_times(n)):
        pose = foxglove["PoseInFrame"](frame_id="world")
        pose.timestamp.seconds, pose.timestamp.nanos = int(t // 10**9), int(t % 10**9)
        pose.pose.position.x, pose.pose.position.y, pose.pose.position.z = pos[i]
        writer.write_message("/pose", pose, log_time=int(t))
        transforms = foxglove["FrameTransforms"]()
        for child, scale in (("hand", 1.0), ("elbow", 2.0)):
            tf = transforms.transforms.add(parent_frame_id="world", child_frame_id=child)
            tf.timestamp.seconds, tf.timestamp.nanos = int(t // 10**9), int(t % 10**9)
            tf.translation.x, tf.translation.y, tf.translation.z = pos[i] * scale
        writer.write_message("/tf", transforms, log_time=int(t))
        poses = foxglove["PosesInFrame"](frame_id="world")
        poses.timestamp.seconds, poses.timestamp.nanos = int(t // 10**9), int(t % 10**9)
        for k in range(2):
            p = poses.poses.add()
            p.position.x = float(pos[i, 0] + k)
        writer.write_message("/poses", poses, log_time=int(t))
        single = foxglove["FrameTransform"](parent_frame_id="world", child_frame_id="tool")
        single.translation.z = float(pos[i, 2])
        writer.write_message("/tool", single, log_time=int(t))
    writer.finish()
    return buf.getvalue()


def test_protobuf_foxglove_messages_are_read(rng, foxglove: dict[str, type]) -> None:
    """PoseInFrame, FrameTransforms, PosesInFrame and FrameTransform streams all appear."""
    pos = sine_positions(40, rng)
    data = _protobuf_mcap(foxglove, 40, pos)
    names = sorted(s.name for s in inspect_recording(data).streams)
    assert names == ["/pose", "/poses:0", "/poses:1", "/tf:elbow", "/tf:hand", "/tool:tool"]
    np.testing.assert_allclose(read_trajectory(data, ReadOptions(topic="/pose")).positions, pos)
    elbow = read_trajectory(data, ReadOptions(topic="/tf", body="elbow"))
    np.testing.assert_allclose(elbow.positions, 2 * pos)
    second = read_trajectory(data, ReadOptions(topic="/poses:1"))
    np.testing.assert_allclose(second.positions[:, 0], pos[:, 0] + 1)
    tool = read_trajectory(data, ReadOptions(topic="/tool"))
    np.testing.assert_allclose(tool.positions[:, 2], pos[:, 2])
