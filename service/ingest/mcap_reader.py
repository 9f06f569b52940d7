"""Read every pose-like stream of an MCAP file, tolerating missing summaries and truncation.

The file is read front to back with :class:`mcap.stream_reader.StreamReader`, so a file
without summary or index, or one whose recorder crashed, reads the same way as a complete
one; the messages are sorted later.
"""

from __future__ import annotations

import dataclasses
import io
import json
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from typing import Any

from mcap.exceptions import UnsupportedCompressionError
from mcap.records import Channel, Chunk, Message, Schema
from mcap.stream_reader import StreamReader, breakup_chunk
from mcap_protobuf.decoder import DecoderFactory as ProtobufDecoderFactory
from mcap_ros2.decoder import DecoderFactory as Ros2DecoderFactory

from service.ingest.errors import (
    EmptyRecordingError,
    MalformedFileError,
    NoPoseDataError,
    TooLongError,
    TruncatedFileError,
    UndecodableMessageError,
)
from service.ingest.limits import MAX_MCAP_CHUNK_BYTES, MAX_MESSAGES
from service.ingest.mcap_contents import McapContents, StreamSamples
from service.ingest.messages import (
    Layout,
    extract,
    infer_json_layout,
    known_layout,
    looks_like_derivative,
)
from service.ingest.timebase import MAX_ABS_NS

_ENCODINGS = ("cdr", "protobuf", "json")
Decoder = Callable[[bytes], Any]


@dataclass
class _ChannelState:
    """What is known about one channel while reading."""

    topic: str
    schema_name: str
    decode: Decoder | None = None
    layout: Layout | None = None
    units: str = "m"
    skip: bool = False
    failures: int = 0
    first_error: str = ""
    n_messages: int = 0


@dataclass
class _Scan:
    """Accumulates the records of one pass over the file."""

    schemas: dict[int, Schema] = field(default_factory=dict)
    channels: dict[int, _ChannelState] = field(default_factory=dict)
    streams: dict[str, StreamSamples] = field(default_factory=dict)
    undecodable: dict[str, str] = field(default_factory=dict)
    n_messages: int = 0
    orphans: int = 0


def read_mcap(data: bytes) -> McapContents:
    """Read every pose-like stream of an MCAP file.

    Parameters
    ----------
    data : bytes
        The whole file.

    Returns
    -------
    McapContents
        Streams keyed ``topic`` or ``topic:child_frame``, and warnings.

    Raises
    ------
    TruncatedFileError
        The file ends before any message could be read.
    EmptyRecordingError
        The file holds no messages.
    UndecodableMessageError
        No pose stream, and some channels cannot be decoded.
    NoPoseDataError
        Messages, but none with positions.
    TooLongError
        More than :data:`~service.ingest.limits.MAX_MESSAGES` messages.
    MalformedFileError
        A chunk declares more than :data:`~service.ingest.limits.MAX_MCAP_CHUNK_BYTES`
        uncompressed (it is not decompressed). A record declaring more bytes than the
        whole file holds is refused from its header (``record_size_limit``) as a
        truncation, and never allocated.
    """
    scan = _Scan()
    factories = (Ros2DecoderFactory(), ProtobufDecoderFactory())
    warnings: list[str] = []
    reader = StreamReader(
        io.BytesIO(data), validate_crcs=False, record_size_limit=len(data), emit_chunks=True
    )
    try:
        for record in reader.records:
            for item in _unchunked(record):
                _take(item, scan, factories)
    except (TooLongError, MalformedFileError):
        raise
    except Exception as exc:  # noqa: BLE001 - any failure of the third-party parser on untrusted bytes
        if not scan.channels and not scan.n_messages:
            raise TruncatedFileError(
                f"not a readable MCAP file: {type(exc).__name__} before any channel or message "
                f"({len(data)} bytes)"
            ) from None
        warnings.append(
            f"the MCAP file is truncated or damaged ({type(exc).__name__}); "
            f"read the {scan.n_messages} messages before the damage"
        )
    warnings.extend(_decode_warnings(scan))
    if scan.orphans:
        warnings.append(f"{scan.orphans} messages refer to an unknown channel and were skipped")
    _refuse_if_unusable(scan)
    return McapContents(tuple(scan.streams.values()), tuple(warnings))


def _unchunked(record: object) -> Iterable[object]:
    """The records inside a chunk (decompressed within its bound), or the record itself."""
    if not isinstance(record, Chunk):
        return (record,)
    data = _decompressed(record)
    return breakup_chunk(dataclasses.replace(record, compression="", data=data))


def _decompressed(chunk: Chunk) -> bytes:
    """The chunk's records, never decompressing past its declared size or the limit.

    Raises
    ------
    MalformedFileError
        The chunk declares more than ``MAX_MCAP_CHUNK_BYTES``, or decompresses to more
        than it declares.
    """
    declared = chunk.uncompressed_size
    if declared > MAX_MCAP_CHUNK_BYTES:
        raise MalformedFileError(
            f"an MCAP chunk declares {declared} bytes uncompressed; "
            f"the limit is {MAX_MCAP_CHUNK_BYTES}"
        )
    if chunk.compression == "":
        data = chunk.data
    elif chunk.compression == "zstd":
        data = _zstd_bounded(chunk.data, declared + 1)
    elif chunk.compression == "lz4":
        import lz4.frame

        data = lz4.frame.LZ4FrameDecompressor().decompress(chunk.data, max_length=declared + 1)
    else:
        raise UnsupportedCompressionError(chunk.compression)
    if len(data) > declared:
        raise MalformedFileError(
            f"an MCAP chunk decompresses to more than the {declared} bytes it declares"
        )
    return data


def _zstd_bounded(data: bytes, limit: int) -> bytes:
    """At most ``limit`` bytes of the zstd stream ``data``, read in 1 MiB blocks."""
    import zstandard

    parts: list[bytes] = []
    total = 0
    with zstandard.ZstdDecompressor().stream_reader(data, read_across_frames=True) as reader:
        while total < limit:
            block = reader.read(min(1 << 20, limit - total))
            if not block:
                break
            parts.append(block)
            total += len(block)
    return b"".join(parts)


def _take(record: object, scan: _Scan, factories: tuple[Any, ...]) -> None:
    if isinstance(record, Schema):
        scan.schemas[record.id] = record
    elif isinstance(record, Channel):
        if record.id not in scan.channels:
            scan.channels[record.id] = _channel_state(record, scan, factories)
    elif isinstance(record, Message):
        scan.n_messages += 1
        if scan.n_messages > MAX_MESSAGES:
            raise TooLongError(f"more than {MAX_MESSAGES} messages in the MCAP file")
        state = scan.channels.get(record.channel_id)
        if state is None:
            scan.orphans += 1
            return
        state.n_messages += 1
        _take_message(record, state, scan)


def _channel_state(channel: Channel, scan: _Scan, factories: tuple[Any, ...]) -> _ChannelState:
    schema = scan.schemas.get(channel.schema_id)
    name = schema.name if schema is not None else ""
    state = _ChannelState(topic=channel.topic, schema_name=name)
    encoding = channel.message_encoding
    if encoding not in _ENCODINGS:
        scan.undecodable[channel.topic] = (
            f"message encoding {encoding!r} is not one of cdr, protobuf, json"
        )
        state.skip = True
        return state
    state.layout = known_layout(name) if name else None
    if encoding == "json":
        state.decode = json.loads
        if state.layout is None:
            state.units = ""
            state.skip = looks_like_derivative(channel.topic, name)
        return state
    if state.layout is None:
        state.skip = True
        return state
    state.decode = _native_decoder(channel, schema, factories, scan)
    state.skip = state.decode is None
    return state


def _native_decoder(
    channel: Channel, schema: Schema | None, factories: tuple[Any, ...], scan: _Scan
) -> Decoder | None:
    for factory in factories:
        try:
            decoder = factory.decoder_for(channel.message_encoding, schema)
        except Exception as exc:  # noqa: BLE001 - schema text from the file may not parse
            scan.undecodable[channel.topic] = f"schema does not parse ({exc})"
            return None
        if decoder is not None:
            return decoder
    scan.undecodable[channel.topic] = (
        f"no decoder for encoding {channel.message_encoding!r} with schema "
        f"{schema.encoding if schema else 'none'!r}"
    )
    return None


def _take_message(message: Message, state: _ChannelState, scan: _Scan) -> None:
    if state.skip or state.decode is None:
        return
    if message.log_time >= MAX_ABS_NS:
        state.failures += 1
        state.first_error = state.first_error or f"log time {message.log_time} out of range"
        return
    try:
        decoded = state.decode(message.data)
    except Exception as exc:  # noqa: BLE001 - message bytes from the file may not decode
        state.failures += 1
        state.first_error = state.first_error or f"{type(exc).__name__}: {str(exc)[:80]}"
        return
    if state.layout is None:
        state.layout = infer_json_layout(decoded)
        if state.layout is None:
            state.skip = True
            return
    for sample in extract(decoded, state.layout):
        name = state.topic if sample.key is None else f"{state.topic}:{sample.key}"
        stream = scan.streams.get(name)
        if stream is None:
            stream = StreamSamples(name, state.layout.axes, state.units)
            scan.streams[name] = stream
        stream.add(sample.stamp_ns, message.log_time, sample.values)


def _decode_warnings(scan: _Scan) -> list[str]:
    warnings = []
    for state in scan.channels.values():
        if state.failures and state.failures == state.n_messages:
            scan.undecodable[state.topic] = f"no message decodes ({state.first_error})"
        if state.failures:
            warnings.append(
                f"topic {state.topic}: {state.failures} of {state.n_messages} messages "
                f"could not be decoded ({state.first_error})"
            )
    for topic, reason in scan.undecodable.items():
        warnings.append(f"topic {topic}: {reason}")
    return warnings


def _refuse_if_unusable(scan: _Scan) -> None:
    if scan.streams:
        return
    if scan.n_messages == 0:
        raise EmptyRecordingError(
            f"the MCAP file holds {len(scan.channels)} channel(s) and no messages"
        )
    if scan.undecodable:
        detail = "; ".join(f"{t}: {r}" for t, r in list(scan.undecodable.items())[:10])
        raise UndecodableMessageError(f"no pose data could be decoded: {detail}")
    topics = ", ".join(
        f"{s.topic} ({s.schema_name or 'no schema'})" for s in list(scan.channels.values())[:20]
    )
    raise NoPoseDataError(
        f"no topic carries positions (PoseStamped, TF, Odometry, Foxglove poses or JSON x/y): "
        f"{topics}"
    )
