"""Foxglove Protobuf message classes built at test time (no extra package needed).

The fields and numbers follow the published ``foxglove`` .proto schemas for the types
the ingest reads: Vector3, Quaternion, Pose, PoseInFrame, PosesInFrame, FrameTransform
and FrameTransforms.
"""

from __future__ import annotations

from typing import Any

from google.protobuf import descriptor_pb2, descriptor_pool, message_factory, timestamp_pb2

_F = descriptor_pb2.FieldDescriptorProto


def _message(name: str, fields: list[tuple[str, int, int, str | None, bool]]) -> Any:
    msg = descriptor_pb2.DescriptorProto(name=name)
    for field_name, number, kind, type_name, repeated in fields:
        field = msg.field.add(name=field_name, number=number, type=kind)
        field.label = _F.LABEL_REPEATED if repeated else _F.LABEL_OPTIONAL
        if type_name:
            field.type_name = type_name
    return msg


def _file(name: str, message: Any, deps: list[str]) -> descriptor_pb2.FileDescriptorProto:
    proto = descriptor_pb2.FileDescriptorProto(
        name=f"foxglove/{name}.proto", package="foxglove", syntax="proto3"
    )
    proto.dependency.extend(deps)
    proto.message_type.add().CopyFrom(message)
    return proto


def build_classes() -> dict[str, type]:
    """Return message classes keyed by short name (``"PoseInFrame"``...)."""
    pool = descriptor_pool.DescriptorPool()
    ts = descriptor_pb2.FileDescriptorProto()
    timestamp_pb2.DESCRIPTOR.CopyToProto(ts)
    pool.Add(ts)
    d, m, s = _F.TYPE_DOUBLE, _F.TYPE_MESSAGE, _F.TYPE_STRING
    tsn = ".google.protobuf.Timestamp"
    specs = [
        (
            "Vector3",
            [("x", 1, d, None, False), ("y", 2, d, None, False), ("z", 3, d, None, False)],
            [],
        ),
        (
            "Quaternion",
            [(a, i + 1, d, None, False) for i, a in enumerate("xyzw")],
            [],
        ),
        (
            "Pose",
            [
                ("position", 1, m, ".foxglove.Vector3", False),
                ("orientation", 2, m, ".foxglove.Quaternion", False),
            ],
            ["foxglove/Vector3.proto", "foxglove/Quaternion.proto"],
        ),
        (
            "PoseInFrame",
            [
                ("timestamp", 1, m, tsn, False),
                ("frame_id", 2, s, None, False),
                ("pose", 3, m, ".foxglove.Pose", False),
            ],
            ["google/protobuf/timestamp.proto", "foxglove/Pose.proto"],
        ),
        (
            "PosesInFrame",
            [
                ("timestamp", 1, m, tsn, False),
                ("frame_id", 2, s, None, False),
                ("poses", 3, m, ".foxglove.Pose", True),
            ],
            ["google/protobuf/timestamp.proto", "foxglove/Pose.proto"],
        ),
        (
            "FrameTransform",
            [
                ("timestamp", 1, m, tsn, False),
                ("parent_frame_id", 2, s, None, False),
                ("child_frame_id", 3, s, None, False),
                ("translation", 4, m, ".foxglove.Vector3", False),
                ("rotation", 5, m, ".foxglove.Quaternion", False),
            ],
            [
                "google/protobuf/timestamp.proto",
                "foxglove/Vector3.proto",
                "foxglove/Quaternion.proto",
            ],
        ),
        (
            "FrameTransforms",
            [("transforms", 1, m, ".foxglove.FrameTransform", True)],
            ["foxglove/FrameTransform.proto"],
        ),
    ]
    for name, fields, deps in specs:
        pool.Add(_file(name, _message(name, fields), deps))
    return {
        name: message_factory.GetMessageClass(pool.FindMessageTypeByName(f"foxglove.{name}"))
        for name, _, _ in specs
    }
