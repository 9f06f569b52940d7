"""Builders of small recordings for the ingest tests (MCAP via the mcap writers, CSV text)."""

from __future__ import annotations

import io
import json
import os
from collections.abc import Iterable
from pathlib import Path

import numpy as np
from mcap.writer import CompressionType, IndexType
from mcap.writer import Writer as McapWriter
from mcap_ros2.writer import Writer as Ros2Writer

SEP = "=" * 80

_POINT = "MSG: geometry_msgs/Point\nfloat64 x\nfloat64 y\nfloat64 z"
_QUAT = "MSG: geometry_msgs/Quaternion\nfloat64 x 0\nfloat64 y 0\nfloat64 z 0\nfloat64 w 1"
_VEC3 = "MSG: geometry_msgs/Vector3\nfloat64 x\nfloat64 y\nfloat64 z"
_HEADER = "MSG: std_msgs/Header\nbuiltin_interfaces/Time stamp\nstring frame_id"
_TIME = "MSG: builtin_interfaces/Time\nint32 sec\nuint32 nanosec"
_POSE = "MSG: geometry_msgs/Pose\nPoint position\nQuaternion orientation"

POSE_STAMPED_DEF = "\n".join(
    [
        "std_msgs/Header header\ngeometry_msgs/Pose pose",
        SEP,
        _HEADER,
        SEP,
        _TIME,
        SEP,
        _POSE,
        SEP,
        _POINT,
        SEP,
        _QUAT,
    ]
)
TF_MESSAGE_DEF = "\n".join(
    [
        "geometry_msgs/TransformStamped[] transforms",
        SEP,
        "MSG: geometry_msgs/TransformStamped\nstd_msgs/Header header\nstring child_frame_id\n"
        "Transform transform",
        SEP,
        _HEADER,
        SEP,
        _TIME,
        SEP,
        "MSG: geometry_msgs/Transform\nVector3 translation\nQuaternion rotation",
        SEP,
        _VEC3,
        SEP,
        _QUAT,
    ]
)

COMPRESSIONS = {
    "none": CompressionType.NONE,
    "zstd": CompressionType.ZSTD,
    "lz4": CompressionType.LZ4,
}


def sine_positions(n: int, rng: np.random.Generator, dof: int = 3) -> np.ndarray:
    """Smooth positions in metres, shape (n, dof), with a seeded random phase."""
    t = np.linspace(0.0, 1.0, n)
    phase = rng.uniform(0.0, 2 * np.pi, size=dof)
    return 0.3 * np.sin(2 * np.pi * t[:, None] + phase[None, :])


def _stamp(ns: int) -> dict[str, int]:
    return {"sec": ns // 1_000_000_000, "nanosec": ns % 1_000_000_000}


def ros2_pose_mcap(
    times_ns: Iterable[int],
    positions: np.ndarray,
    *,
    topic: str = "/pose",
    compression: str = "zstd",
    chunk_size: int = 1024 * 1024,
    log_offset_ns: int = 0,
) -> bytes:
    """Write geometry_msgs/PoseStamped messages (header stamps = ``times_ns``)."""
    buf = io.BytesIO()
    writer = Ros2Writer(buf, chunk_size=chunk_size, compression=COMPRESSIONS[compression])
    schema = writer.register_msgdef("geometry_msgs/msg/PoseStamped", POSE_STAMPED_DEF)
    for t, p in zip(times_ns, positions, strict=True):
        msg = {
            "header": {"stamp": _stamp(int(t)), "frame_id": "map"},
            "pose": {
                "position": {"x": float(p[0]), "y": float(p[1]), "z": float(p[2])},
                "orientation": {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0},
            },
        }
        writer.write_message(topic, schema, msg, log_time=int(t) + log_offset_ns)
    writer.finish()
    return buf.getvalue()


def ros2_tf_mcap(times_ns: np.ndarray, frames: dict[str, np.ndarray]) -> bytes:
    """Write tf2_msgs/TFMessage on /tf, one transform per child frame per message."""
    buf = io.BytesIO()
    writer = Ros2Writer(buf)
    schema = writer.register_msgdef("tf2_msgs/msg/TFMessage", TF_MESSAGE_DEF)
    for i, t in enumerate(times_ns):
        transforms = [
            {
                "header": {"stamp": _stamp(int(t)), "frame_id": "world"},
                "child_frame_id": child,
                "transform": {
                    "translation": {"x": float(p[i, 0]), "y": float(p[i, 1]), "z": float(p[i, 2])},
                    "rotation": {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0},
                },
            }
            for child, p in frames.items()
        ]
        writer.write_message("/tf", schema, {"transforms": transforms}, log_time=int(t))
    writer.finish()
    return buf.getvalue()


def json_mcap(
    messages: Iterable[tuple[int, dict]],
    *,
    topic: str = "hand",
    schema_name: str = "Hand",
    summary: bool = True,
    compression: str = "zstd",
    chunk_size: int = 1024 * 1024,
) -> bytes:
    """Write JSON messages ``(log_time_ns, payload)`` in the order given."""
    buf = io.BytesIO()
    extra = (
        {}
        if summary
        else {
            "use_statistics": False,
            "use_summary_offsets": False,
            "repeat_channels": False,
            "repeat_schemas": False,
            "index_types": IndexType.NONE,
        }
    )
    writer = McapWriter(buf, compression=COMPRESSIONS[compression], chunk_size=chunk_size, **extra)
    writer.start(profile="", library="dmpseg tests")
    schema_id = writer.register_schema(schema_name, "jsonschema", b'{"type":"object"}')
    channel_id = writer.register_channel(topic, "json", schema_id)
    for log_time, payload in messages:
        writer.add_message(
            channel_id, log_time=log_time, data=json.dumps(payload).encode(), publish_time=log_time
        )
    writer.finish()
    return buf.getvalue()


def csv_text(header: list[str] | None, rows: np.ndarray, sep: str = ",", eol: str = "\n") -> str:
    """Format ``rows`` (n, m) as delimited text with an optional header."""
    lines = [sep.join(header)] if header else []
    lines += [sep.join(f"{v:.9g}" for v in row) for row in rows]
    return eol.join(lines) + eol


def shared_data_dir() -> Path | None:
    """Return ``shared/data`` (env ``DMPSEG_SHARED_DATA``, else found walking up), or None."""
    env = os.environ.get("DMPSEG_SHARED_DATA")
    if env:
        return Path(env) if Path(env).is_dir() else None
    for parent in Path(__file__).resolve().parents:
        for candidate in (parent / "shared" / "data", parent / ".." / "shared" / "data"):
            if candidate.is_dir():
                return candidate.resolve()
    return None
