"""Choose the MCAP stream a client asked for (topic, child frame), or the only one."""

from __future__ import annotations

from service.ingest.errors import AmbiguousStreamError, StreamNotFoundError
from service.ingest.limits import MIN_SAMPLES
from service.ingest.mcap_contents import McapContents, StreamSamples
from service.ingest.options import ReadOptions
from service.ingest.raw import RawStream


def select_mcap_stream(contents: McapContents, options: ReadOptions) -> RawStream:
    """Return the stream named by ``options.topic`` / ``options.body``, or the only one.

    ``topic`` may name a stream exactly (``"/tf:base_link"``) or a topic whose child
    frame ``body`` names (``topic="/tf", body="base_link"``); ``body`` alone matches
    the child frame on any topic. Streams with fewer than
    :data:`~service.ingest.limits.MIN_SAMPLES` samples are not chosen automatically.

    Raises
    ------
    StreamNotFoundError
        Nothing matches.
    AmbiguousStreamError
        Several streams match and none is chosen.
    """
    streams = {s.name: s for s in contents.streams}
    chosen = _choose(streams, options)
    return chosen.to_raw()


def _choose(streams: dict[str, StreamSamples], options: ReadOptions) -> StreamSamples:
    topic, body = options.topic, options.body
    if topic is not None and body is not None and f"{topic}:{body}" in streams:
        return streams[f"{topic}:{body}"]
    if topic is not None and topic in streams and body is None:
        return streams[topic]
    if topic is not None:
        matches = [s for n, s in streams.items() if n.startswith(topic + ":")]
        if body is not None:
            matches = [s for s in matches if s.name == f"{topic}:{body}"]
        return _one(matches, streams, f"topic {topic!r}" + (f" body {body!r}" if body else ""))
    if body is not None:
        matches = [s for n, s in streams.items() if n.rsplit(":", 1)[-1] == body]
        return _one(matches, streams, f"body (child frame) {body!r}")
    usable = [s for s in streams.values() if len(s.values) >= MIN_SAMPLES]
    if len(streams) == 1:
        return next(iter(streams.values()))
    if len(usable) == 1:
        return usable[0]
    return _one(usable or list(streams.values()), streams, "no choice")


def _one(
    matches: list[StreamSamples], streams: dict[str, StreamSamples], what: str
) -> StreamSamples:
    if len(matches) == 1:
        return matches[0]
    if not matches:
        raise StreamNotFoundError(
            f"{what} matches no pose stream; streams are: {_listing(list(streams.values()))}",
            tuple(streams),
        )
    raise AmbiguousStreamError(
        f"{len(matches)} pose streams and {what}; pass topic= (and body= for a child frame) "
        f"one of: {_listing(matches)}",
        tuple(s.name for s in matches),
    )


def _listing(streams: list[StreamSamples]) -> str:
    shown = ", ".join(f"{s.name} ({len(s.values)} samples)" for s in streams[:40])
    return shown + (f" and {len(streams) - 40} more" if len(streams) > 40 else "")
