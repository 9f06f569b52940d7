"""Every real MCAP file in shared/data/mcap reads (or is refused) as its README says."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from service.ingest import (
    AmbiguousStreamError,
    EmptyRecordingError,
    GapTooLongError,
    NoPoseDataError,
    ReadOptions,
    StreamNotFoundError,
    TooShortError,
    UndecodableMessageError,
    detect_format,
    inspect_recording,
    read_trajectory,
)
from service.ingest.mcap_reader import read_mcap

REFUSED = {
    "foxglove_sdk_empty.mcap": EmptyRecordingError,
    "rosbag2_wrong_rmw_test_0.mcap": UndecodableMessageError,
    "rosbag2_talker.mcap": NoPoseDataError,
    "rosbag2_cdr_test_0.mcap": NoPoseDataError,
    "rosbag2_only_topics.mcap": NoPoseDataError,
    "rosbag2_test_bag_for_seek_0.mcap": NoPoseDataError,
    "foxglove_tutorial_json.mcap": NoPoseDataError,
}
READABLE = {
    "evo_nav2_turtlebot.mcap",
    "rosbags_rs_test_bag_mcap.mcap",
    "lichtblick_example_mouse.mcap",
}


def _data(mcap_dir: Path, name: str) -> bytes:
    return (mcap_dir / name).read_bytes()


def test_every_shared_file_is_covered(mcap_dir: Path) -> None:
    """The tables above name every MCAP file in the folder."""
    assert {p.name for p in mcap_dir.glob("*.mcap")} == set(REFUSED) | READABLE


@pytest.mark.parametrize(("name", "error"), sorted(REFUSED.items()))
def test_files_without_pose_data_are_refused_clearly(
    mcap_dir: Path, name: str, error: type
) -> None:
    """Empty, wrong-encoding and pose-less files raise their own error, read or inspected."""
    data = _data(mcap_dir, name)
    assert detect_format(data) == "mcap"
    with pytest.raises(error):
        read_trajectory(data)
    with pytest.raises(error):
        inspect_recording(data)


def test_wrong_encoding_error_names_the_topics_and_encoding(mcap_dir: Path) -> None:
    """The message says which topics and which encoding."""
    with pytest.raises(UndecodableMessageError, match="wrong_format") as info:
        read_trajectory(_data(mcap_dir, "rosbag2_wrong_rmw_test_0.mcap"))
    assert "/test_topic" in str(info.value)


def test_velocity_vector_is_not_taken_for_a_position(mcap_dir: Path) -> None:
    """foxglove.Vector3 on topic 'speed' is listed but not read as a pose."""
    with pytest.raises(NoPoseDataError, match="speed"):
        read_trajectory(_data(mcap_dir, "foxglove_tutorial_json.mcap"))


def test_turtlebot_lists_odometry_amcl_and_each_tf_child_frame(mcap_dir: Path) -> None:
    """Streams per topic and per /tf child frame, with the README's message counts."""
    info = inspect_recording(_data(mcap_dir, "evo_nav2_turtlebot.mcap"))
    counts = {s.name: s.n_samples for s in info.streams}
    assert counts["/odom"] == 2639
    assert counts["/amcl_pose"] == 135
    assert counts["/tf:base_link"] == 2639
    assert counts["/tf:left_wheel"] == 1862 and counts["/tf:right_wheel"] == 1862
    assert counts["/tf:odom"] == 921
    # The README says 31 static transforms; the one TFMessage on /tf_static decodes to 29.
    assert sum(1 for n in counts if n.startswith("/tf_static:")) == 29


def test_turtlebot_without_a_choice_is_ambiguous(mcap_dir: Path) -> None:
    """Six usable streams: the error lists them."""
    with pytest.raises(AmbiguousStreamError) as info:
        read_trajectory(_data(mcap_dir, "evo_nav2_turtlebot.mcap"))
    assert {"/odom", "/tf:base_link", "/amcl_pose"} <= set(info.value.candidates)


def test_turtlebot_odometry_reads_at_about_28_hz(mcap_dir: Path) -> None:
    """/odom reads in metres over ~97 s at its median rate."""
    traj = read_trajectory(
        _data(mcap_dir, "evo_nav2_turtlebot.mcap"), ReadOptions(topic="/odom", max_gap=2.0)
    )
    assert traj.units == "m" and traj.channels == ("x", "y", "z")
    assert 25 < traj.sample_rate < 31
    span = (traj.timestamps_ns[-1] - traj.timestamps_ns[0]) / 1e9
    assert 90 < span < 100


def test_tf_child_frame_is_chosen_by_body(mcap_dir: Path) -> None:
    """topic=/tf body=base_link equals topic='/tf:base_link' and body alone."""
    data = _data(mcap_dir, "evo_nav2_turtlebot.mcap")
    a = read_trajectory(data, ReadOptions(topic="/tf", body="base_link", max_gap=2.0))
    b = read_trajectory(data, ReadOptions(topic="/tf:base_link", max_gap=2.0))
    c = read_trajectory(data, ReadOptions(body="base_link", max_gap=2.0))
    assert a.source == b.source == c.source == "/tf:base_link"
    np.testing.assert_array_equal(a.positions, b.positions)
    np.testing.assert_array_equal(a.positions, c.positions)


def test_tf_odom_to_base_link_follows_odometry(mcap_dir: Path) -> None:
    """The odom->base_link transform and /odom describe the same path (within 5 cm)."""
    # rate=10 and max_gap=2: /odom has one 1.76 s hole at 40.8 s
    data = _data(mcap_dir, "evo_nav2_turtlebot.mcap")
    tf = read_trajectory(data, ReadOptions(topic="/tf:base_link", max_gap=2.0, rate=10.0))
    odom = read_trajectory(data, ReadOptions(topic="/odom", max_gap=2.0, rate=10.0))
    t = np.intersect1d(tf.timestamps_ns // 10**8, odom.timestamps_ns // 10**8)
    tf_xy = tf.positions[np.isin(tf.timestamps_ns // 10**8, t), :2]
    od_xy = odom.positions[np.isin(odom.timestamps_ns // 10**8, t), :2]
    n = min(len(tf_xy), len(od_xy))
    assert n > 500
    assert np.median(np.abs(tf_xy[:n] - od_xy[:n])) < 0.05


def test_amcl_pose_gaps_are_refused_unless_allowed(mcap_dir: Path) -> None:
    """135 AMCL poses over 97 s have long gaps."""
    data = _data(mcap_dir, "evo_nav2_turtlebot.mcap")
    with pytest.raises(GapTooLongError) as info:
        read_trajectory(data, ReadOptions(topic="/amcl_pose"))
    assert info.value.gaps
    traj = read_trajectory(data, ReadOptions(topic="/amcl_pose", max_gap=30.0))
    assert traj.missing.any()


def test_unknown_topic_lists_candidates(mcap_dir: Path) -> None:
    """A topic that is not there: StreamNotFoundError with every stream."""
    with pytest.raises(StreamNotFoundError) as info:
        read_trajectory(_data(mcap_dir, "evo_nav2_turtlebot.mcap"), ReadOptions(topic="/nope"))
    assert "/odom" in info.value.candidates


def test_rosbags_message_types_parse_to_the_constant_position(mcap_dir: Path) -> None:
    """PoseStamped, TransformStamped, TFMessage, Point(Stamped), Pose... all give (1, 2, 3)."""
    contents = read_mcap(_data(mcap_dir, "rosbags_rs_test_bag_mcap.mcap"))
    by_name = {s.name: s for s in contents.streams}
    for name in (
        "/test/geometry_msgs/pose_stamped",
        "/test/geometry_msgs/transform_stamped:child_frame",
        "/test/tf2_msgs/tf_message:child_frame",
    ):
        assert name in by_name, sorted(by_name)
    for name in (
        "/test/geometry_msgs/point",
        "/test/geometry_msgs/point_stamped",
        "/test/geometry_msgs/pose",
        "/test/geometry_msgs/pose_stamped",
        "/test/geometry_msgs/pose_with_covariance_stamped",
        "/test/geometry_msgs/transform_stamped:child_frame",
        "/test/tf2_msgs/tf_message:child_frame",
    ):
        assert by_name[name].values == [(1.0, 2.0, 3.0)] * 2, name
    assert by_name["/test/nav_msgs/odometry"].values[0] == (1.0, 2.0, 0.0)
    assert by_name["/test/geometry_msgs/pose_array:1"].values[0] == (1.0, 1.0, 0.0)
    names = set(by_name)
    assert any("odometry" in n for n in names)
    assert any("pose_with_covariance_stamped" in n for n in names)


def test_rosbags_two_message_topics_are_too_short(mcap_dir: Path) -> None:
    """Two samples cannot be segmented."""
    data = _data(mcap_dir, "rosbags_rs_test_bag_mcap.mcap")
    with pytest.raises(TooShortError):
        read_trajectory(data, ReadOptions(topic="/test/geometry_msgs/pose_stamped"))


def test_mouse_json_is_a_2d_stream_with_long_pauses(mcap_dir: Path) -> None:
    """clientX/clientY in pixels (no unit); pauses of up to 0.84 s are gaps."""
    data = _data(mcap_dir, "lichtblick_example_mouse.mcap")
    info = inspect_recording(data)
    assert [(s.name, s.dof, s.n_samples, s.units) for s in info.streams] == [("mouse", 2, 111, "")]
    with pytest.raises(GapTooLongError) as err:
        read_trajectory(data)
    assert max(b - a for a, b in err.value.gaps) > 0.8
    traj = read_trajectory(data, ReadOptions(max_gap=1.5))
    assert traj.channels == ("clientX", "clientY") and traj.units == ""
    assert traj.positions[:, 0].min() >= 1511 and traj.positions[:, 0].max() <= 1863
