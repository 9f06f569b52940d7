"""Pull positions and stamps out of decoded messages (ROS 2, Protobuf or JSON dicts).

Decoded ROS 2 and Protobuf messages expose fields as attributes, JSON messages as dict
keys; :func:`field` reads both, so one table of layouts serves every encoding.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass
from typing import Any

XYZ = ("x", "y", "z")
_MAX_NS = 2**62  # stamps beyond this are not trusted (see service.ingest.timebase)
_INDEX = "#index"


@dataclass(frozen=True)
class Layout:
    """Where a message type keeps its position(s).

    Attributes
    ----------
    path : tuple of str
        Fields leading from the message (or list element) to the position object.
    axes : tuple of str
        Fields of the position object read as channels, in order.
    list_field : str or None
        Field holding a list of poses/transforms, one stream per element key.
    key_field : str or None
        Field naming the stream of an element (``child_frame_id``), or ``"#index"``.
    """

    path: tuple[str, ...]
    axes: tuple[str, ...] = XYZ
    list_field: str | None = None
    key_field: str | None = None


@dataclass(frozen=True)
class PoseSample:
    """One position read from a message.

    Attributes
    ----------
    key : str or None
        Child frame or element index that names the sub-stream; None for single poses.
    stamp_ns : int or None
        The message's own stamp in nanoseconds, None when it has none (or a zero one).
    values : tuple of float
        Position in the message's unit (metres for ROS and Foxglove).
    """

    key: str | None
    stamp_ns: int | None
    values: tuple[float, ...]


_POSE_STAMPED = Layout(("pose", "position"))
_POSE_COV = Layout(("pose", "pose", "position"))
_TRANSFORM = Layout(("transform", "translation"), key_field="child_frame_id")
_TF = Layout(("transform", "translation"), list_field="transforms", key_field="child_frame_id")
_POSES = Layout(("position",), list_field="poses", key_field=_INDEX)
_FRAME_TRANSFORM = Layout(("translation",), key_field="child_frame_id")
_FRAME_TRANSFORMS = Layout(("translation",), list_field="transforms", key_field="child_frame_id")

KNOWN_LAYOUTS: dict[str, Layout] = {
    "geometry_msgs/PoseStamped": _POSE_STAMPED,
    "geometry_msgs/PoseWithCovarianceStamped": _POSE_COV,
    "geometry_msgs/PoseWithCovariance": Layout(("pose", "position")),
    "geometry_msgs/TransformStamped": _TRANSFORM,
    "geometry_msgs/PointStamped": Layout(("point",)),
    "geometry_msgs/Pose": Layout(("position",)),
    "geometry_msgs/Point": Layout(()),
    "geometry_msgs/PoseArray": _POSES,
    "tf2_msgs/TFMessage": _TF,
    "nav_msgs/Odometry": _POSE_COV,
    "foxglove.PoseInFrame": _POSE_STAMPED,
    "foxglove.PosesInFrame": _POSES,
    "foxglove.FrameTransform": _FRAME_TRANSFORM,
    "foxglove.FrameTransforms": _FRAME_TRANSFORMS,
    "foxglove_msgs/PoseInFrame": _POSE_STAMPED,
    "foxglove_msgs/PosesInFrame": _POSES,
    "foxglove_msgs/FrameTransform": _FRAME_TRANSFORM,
    "foxglove_msgs/FrameTransforms": _FRAME_TRANSFORMS,
}

_DERIVATIVE_WORDS = re.compile(
    r"speed|veloc|twist|accel|wrench|force|torque|gyro|imu|magnet|battery", re.IGNORECASE
)
_FLAT_AXES = (("x", "y", "z"), ("x", "y"), ("clientX", "clientY"), ("pageX", "pageY"))


def normalize_type(name: str) -> str:
    """``"geometry_msgs/msg/PoseStamped"`` -> ``"geometry_msgs/PoseStamped"``."""
    return name.replace("/msg/", "/")


def known_layout(schema_name: str) -> Layout | None:
    """Return the layout of a known pose-carrying type, else None."""
    return KNOWN_LAYOUTS.get(normalize_type(schema_name))


def looks_like_derivative(*names: str) -> bool:
    """True when a topic or schema name says velocity, force, battery... not position."""
    return any(_DERIVATIVE_WORDS.search(n) for n in names)


def field(obj: Any, name: str) -> Any:
    """Return field ``name`` of a dict, ROS or Protobuf message, or None."""
    if isinstance(obj, dict):
        return obj.get(name)
    return getattr(obj, name, None)


def _follow(obj: Any, path: tuple[str, ...]) -> Any:
    for name in path:
        obj = field(obj, name)
        if obj is None:
            return None
    return obj


def _is_number(value: Any) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool)


def infer_json_layout(message: Any) -> Layout | None:
    """Guess the layout of a JSON message from its keys; None if it has no position."""
    if not isinstance(message, dict):
        return None
    items = message.get("transforms")
    if isinstance(items, list) and items and isinstance(items[0], dict):
        return _FRAME_TRANSFORMS if "translation" in items[0] else _TF
    if isinstance(message.get("translation"), dict):
        return _FRAME_TRANSFORM
    if isinstance(message.get("transform"), dict):
        return _TRANSFORM
    if isinstance(message.get("poses"), list):
        return _POSES
    pose = message.get("pose")
    if isinstance(pose, dict):
        return _POSE_COV if isinstance(pose.get("pose"), dict) else _POSE_STAMPED
    for name in ("position", "point"):
        if isinstance(message.get(name), dict) and _flat_axes(message[name]):
            return Layout((name,), axes=_flat_axes(message[name]) or XYZ)
    axes = _flat_axes(message)
    return Layout((), axes=axes) if axes else None


def _flat_axes(obj: dict[str, Any]) -> tuple[str, ...] | None:
    for axes in _FLAT_AXES:
        if all(_is_number(obj.get(a)) for a in axes):
            return axes
    return None


def stamp_ns(obj: Any) -> int | None:
    """Return a stamp (``{sec, nanosec}``, ``{sec, nsec}``, ``{seconds, nanos}``) in ns.

    A zero stamp counts as none. A bare number is read as seconds, milliseconds,
    microseconds or nanoseconds by its magnitude.
    """
    if obj is None or isinstance(obj, bool):
        return None
    if _is_number(obj):
        return _number_stamp(float(obj))
    sec = _first_number(obj, ("sec", "seconds", "secs"))
    nsec = _first_number(obj, ("nanosec", "nsec", "nanos", "nsecs"))
    if sec is None and nsec is None:
        return None
    total = int(sec or 0) * 1_000_000_000 + int(nsec or 0)
    return total if 0 < total < _MAX_NS else None


def _first_number(obj: Any, names: tuple[str, ...]) -> float | None:
    for name in names:
        value = field(obj, name)
        if _is_number(value) and math.isfinite(value):
            return value
    return None


def _number_stamp(value: float) -> int | None:
    if not math.isfinite(value) or value <= 0 or value >= _MAX_NS:
        return None
    for limit, scale in ((1e11, 1e9), (1e14, 1e6), (1e17, 1e3)):
        if value < limit:
            return int(round(value * scale))
    return int(value)


def message_stamp(obj: Any) -> int | None:
    """Return the stamp of a message or list element: ``header.stamp``, ``timestamp``..."""
    header = field(obj, "header")
    if header is not None:
        found = stamp_ns(field(header, "stamp"))
        if found is not None:
            return found
    for name in ("timestamp", "stamp", "time"):
        found = stamp_ns(field(obj, name))
        if found is not None:
            return found
    return None


def extract(message: Any, layout: Layout) -> list[PoseSample]:
    """Return every position ``layout`` finds in ``message``.

    Elements whose position is missing or not numeric are skipped.
    """
    outer = message_stamp(message)
    if layout.list_field is None:
        elements: list[tuple[int, Any]] = [(0, message)]
    else:
        items = field(message, layout.list_field)
        elements = list(enumerate(items)) if items is not None else []
    samples = []
    for index, element in elements:
        values = _values(_follow(element, layout.path), layout.axes)
        if values is None:
            continue
        stamp = message_stamp(element) if element is not message else outer
        samples.append(PoseSample(_key(element, index, layout), stamp or outer, values))
    return samples


def _key(element: Any, index: int, layout: Layout) -> str | None:
    if layout.key_field is None:
        return None
    if layout.key_field == _INDEX:
        return str(index)
    key = field(element, layout.key_field)
    return str(key) if key else None


def _values(position: Any, axes: tuple[str, ...]) -> tuple[float, ...] | None:
    if position is None:
        return None
    values = []
    for axis in axes:
        value = field(position, axis)
        if not _is_number(value):
            return None
        values.append(float(value))
    return tuple(values)
