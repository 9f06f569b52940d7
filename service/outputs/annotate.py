"""The annotated MCAP: the original recording plus the segments of a job.

Every schema, channel, message, attachment and metadata record of the upload is copied
unchanged; three channels are added:

- ``/dmpseg/segments`` (JSON, schema ``dmpseg.Segment``), one message per segment at its
  start time: start and end sample and time, primitive id and name, whether it was
  learned, score, ``tau``, the confidence, runner-up, margins, posterior and
  ``uncertain`` flag, a rhythmic segment's amplitude, and the index of its run;
- ``/dmpseg/runs`` (JSON, schema ``dmpseg.Run``), one message per run of consecutive
  segments of one primitive at its start time, with their count;
- ``/dmpseg/log`` (JSON, schema ``foxglove.Log``): one readable line per segment (a
  warning for an uncertain one, naming the runner-up), so the segments show in the Log
  panel of Foxglove or Lichtblick beside the data.
"""

from __future__ import annotations

import io
import json
from typing import Any

from mcap.reader import make_reader
from mcap.records import Channel, Schema
from mcap.writer import Writer

from service.jobs.results import run_of_segments

SEGMENTS_TOPIC = "/dmpseg/segments"
RUNS_TOPIC = "/dmpseg/runs"
LOG_TOPIC = "/dmpseg/log"
_TIME = {
    "type": "object",
    "properties": {"sec": {"type": "integer"}, "nsec": {"type": "integer"}},
}
#: What a segment and a run message share: the samples and times they span, their primitive.
_SPAN: dict[str, Any] = {
    "index": {"type": "integer"},
    "start": {"type": "integer", "description": "first sample"},
    "end": {"type": "integer", "description": "one past the last sample"},
    "t_start": {"type": "number", "description": "seconds from sample 0"},
    "t_end": {"type": "number", "description": "seconds from sample 0"},
    "start_time": _TIME,
    "end_time": _TIME,
    "primitive_id": {"type": ["integer", "null"]},
    "primitive_name": {"type": "string"},
    "learned": {"type": "boolean"},
}
SEGMENT_SCHEMA: dict[str, Any] = {
    "title": "dmpseg.Segment",
    "description": "One segment of a dmpseg segmentation: samples [start, end)",
    "type": "object",
    "properties": {
        **_SPAN,
        "score": {"type": ["number", "null"]},
        "tau": {"type": ["number", "null"]},
        "amplitude": {
            "type": ["array", "null"],
            "items": {"type": "number"},
            "description": "fitted amplitude per DOF of a rhythmic primitive",
        },
        "confidence": {
            "type": ["number", "null"],
            "description": "posterior probability of the label (null for DTW)",
        },
        "runner_up_id": {"type": ["integer", "null"], "description": "null: a new primitive"},
        "runner_up_name": {"type": ["string", "null"]},
        "margin": {
            "type": ["number", "null"],
            "description": "log-likelihood ratio per sample against the runner-up",
        },
        "margin_new": {
            "type": ["number", "null"],
            "description": "log-likelihood ratio per sample against a new primitive",
        },
        "posterior": {
            "type": "array",
            "items": {
                "type": "object",
                "properties": {
                    "primitive_id": {"type": ["integer", "null"]},
                    "name": {"type": ["string", "null"]},
                    "probability": {"type": "number"},
                },
            },
        },
        "uncertain": {"type": "boolean", "description": "confidence below min_confidence"},
        "run": {"type": ["integer", "null"], "description": "index of the segment's run"},
        "library": {"type": "string"},
    },
}
RUN_SCHEMA: dict[str, Any] = {
    "title": "dmpseg.Run",
    "description": "Consecutive segments of one primitive: samples [start, end)",
    "type": "object",
    "properties": {
        **_SPAN,
        "first": {"type": "integer", "description": "index of its first segment"},
        "count": {"type": "integer", "description": "segments in the run"},
        "library": {"type": "string"},
    },
}
LOG_SCHEMA: dict[str, Any] = {
    "title": "foxglove.Log",
    "type": "object",
    "properties": {
        "timestamp": _TIME,
        "level": {"type": "integer", "description": "1 debug, 2 info, 3 warning, 4 error"},
        "message": {"type": "string"},
        "name": {"type": "string"},
        "file": {"type": "string"},
        "line": {"type": "integer"},
    },
}


def _time(ns: int) -> dict[str, int]:
    return {"sec": ns // 1_000_000_000, "nsec": ns % 1_000_000_000}


class _Copier:
    """Registers the original schemas and channels in the writer on first use."""

    def __init__(self, writer: Writer) -> None:
        self._writer = writer
        self._schemas: dict[int, int] = {0: 0}
        self._channels: dict[int, int] = {}

    def schema(self, schema: Schema | None) -> int:
        if schema is None or schema.id == 0:
            return 0
        if schema.id not in self._schemas:
            self._schemas[schema.id] = self._writer.register_schema(
                schema.name, schema.encoding, schema.data
            )
        return self._schemas[schema.id]

    def channel(self, channel: Channel, schema: Schema | None) -> int:
        if channel.id not in self._channels:
            self._channels[channel.id] = self._writer.register_channel(
                channel.topic, channel.message_encoding, self.schema(schema), channel.metadata
            )
        return self._channels[channel.id]


def _copy(data: bytes, writer: Writer) -> int | None:
    """Copy every record of ``data`` into ``writer``; return the first log time seen."""
    reader = make_reader(io.BytesIO(data))
    copier = _Copier(writer)
    summary = reader.get_summary()
    if summary is not None:
        for channel in summary.channels.values():
            copier.channel(channel, summary.schemas.get(channel.schema_id))
    first: int | None = None
    for schema, channel, message in reader.iter_messages(log_time_order=False):
        first = message.log_time if first is None else min(first, message.log_time)
        writer.add_message(
            copier.channel(channel, schema),
            log_time=message.log_time,
            data=message.data,
            publish_time=message.publish_time,
            sequence=message.sequence,
        )
    for attachment in reader.iter_attachments():
        writer.add_attachment(
            attachment.create_time,
            attachment.log_time,
            attachment.name,
            attachment.media_type,
            attachment.data,
        )
    for metadata in reader.iter_metadata():
        writer.add_metadata(metadata.name, dict(metadata.metadata))
    return first


def _log(stamp: int, level: int, message: str) -> dict[str, Any]:
    return {
        "timestamp": _time(stamp),
        "level": level,
        "message": message,
        "name": "dmpseg",
        "file": "",
        "line": 0,
    }


def _log_line(index: int, seg: dict[str, Any]) -> tuple[int, str]:
    """The log level and line of a segment: a warning for an uncertain one."""
    label = seg["primitive_name"] + (" (learned)" if seg.get("learned") else "")
    score, confidence = seg.get("score"), seg.get("confidence")
    text = (
        f"segment {index}: {label}, {seg['t_start']:.3f}-{seg['t_end']:.3f} s, "
        f"score {'n/a' if score is None else f'{score:.3g}'}"
    )
    if confidence is not None:
        text += f", confidence {confidence:.2f}"
    if seg.get("uncertain"):
        return 3, f"{text}: uncertain, runner-up {seg.get('runner_up_name')}"
    return 2, text


def segment_messages(
    result: dict[str, Any], library: str, t0_ns: int
) -> list[tuple[int, dict[str, Any], dict[str, Any]]]:
    """``(log_time, segment message, log message)`` per segment of ``result``."""
    out = []
    runs = run_of_segments(result)
    for index, seg in enumerate(result.get("segments", [])):
        start_ns = t0_ns + round(float(seg["t_start"]) * 1e9)
        end_ns = t0_ns + round(float(seg["t_end"]) * 1e9)
        message = {
            "index": index,
            "start": seg["start"],
            "end": seg["end"],
            "t_start": seg["t_start"],
            "t_end": seg["t_end"],
            "start_time": _time(start_ns),
            "end_time": _time(end_ns),
            "primitive_id": seg.get("primitive_id"),
            "primitive_name": seg["primitive_name"],
            "learned": bool(seg.get("learned")),
            "score": seg.get("score"),
            "tau": seg.get("tau"),
            "amplitude": seg.get("amplitude"),
            "confidence": seg.get("confidence"),
            "runner_up_id": seg.get("runner_up_id"),
            "runner_up_name": seg.get("runner_up_name"),
            "margin": seg.get("margin"),
            "margin_new": seg.get("margin_new"),
            "posterior": seg.get("posterior", []),
            "uncertain": bool(seg.get("uncertain")),
            "run": runs[index],
            "library": library,
        }
        level, line = _log_line(index, seg)
        out.append((start_ns, message, _log(start_ns, level, line)))
    return out


def run_messages(
    result: dict[str, Any], library: str, t0_ns: int
) -> list[tuple[int, dict[str, Any]]]:
    """``(log_time, run message)`` per run of ``result``."""
    out = []
    for index, run in enumerate(result.get("runs", [])):
        start_ns = t0_ns + round(float(run["t_start"]) * 1e9)
        end_ns = t0_ns + round(float(run["t_end"]) * 1e9)
        message = {
            "index": index,
            **{k: run[k] for k in ("start", "end", "t_start", "t_end")},
            "start_time": _time(start_ns),
            "end_time": _time(end_ns),
            **{k: run[k] for k in ("primitive_id", "primitive_name", "learned", "first", "count")},
            "library": library,
        }
        out.append((start_ns, message))
    return out


def annotate_mcap(data: bytes, result: dict[str, Any], library: str) -> bytes:
    """The MCAP ``data`` with the segments of ``result`` added on two new channels."""
    header = make_reader(io.BytesIO(data)).get_header()
    buffer = io.BytesIO()
    writer = Writer(buffer)
    writer.start(profile=header.profile, library=f"dmpseg annotate; original: {header.library}")
    first = _copy(data, writer)
    t0 = result.get("t0_ns")
    t0_ns = int(t0) if t0 is not None else (first or 0)
    segments = writer.register_channel(
        SEGMENTS_TOPIC,
        "json",
        writer.register_schema("dmpseg.Segment", "jsonschema", json.dumps(SEGMENT_SCHEMA).encode()),
    )
    runs = writer.register_channel(
        RUNS_TOPIC,
        "json",
        writer.register_schema("dmpseg.Run", "jsonschema", json.dumps(RUN_SCHEMA).encode()),
    )
    logs = writer.register_channel(
        LOG_TOPIC,
        "json",
        writer.register_schema("foxglove.Log", "jsonschema", json.dumps(LOG_SCHEMA).encode()),
    )
    for sequence, (stamp, message, log) in enumerate(segment_messages(result, library, t0_ns)):
        for channel, body in ((segments, message), (logs, log)):
            _add(writer, channel, stamp, body, sequence)
    for sequence, (stamp, message) in enumerate(run_messages(result, library, t0_ns)):
        _add(writer, runs, stamp, message, sequence)
    writer.finish()
    return buffer.getvalue()


def _add(writer: Writer, channel: int, stamp: int, body: dict[str, Any], sequence: int) -> None:
    writer.add_message(
        channel,
        log_time=stamp,
        data=json.dumps(body).encode(),
        publish_time=stamp,
        sequence=sequence,
    )
