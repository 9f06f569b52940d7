"""Results in the forms labs use: segments.csv and annotated.mcap, from a real server."""

from __future__ import annotations

import csv
import io
import json
from collections.abc import Iterator

import httpx
import pytest
from mcap.reader import make_reader

from service.outputs.annotate import LOG_TOPIC, SEGMENTS_TOPIC
from tests.service.conftest import build_sequence_csv
from tests.service.live_server import (
    LIBRARY,
    drawing_mcap,
    http_client,
    import_drawing_library,
    running_server,
    wait_job,
)


@pytest.fixture(scope="module")
def http(tmp_path_factory: pytest.TempPathFactory) -> Iterator[httpx.Client]:
    """A client of a fresh server holding the drawing library."""
    with running_server(tmp_path_factory.mktemp("results")) as base, http_client(base) as c:
        import_drawing_library(c)
        yield c


def _segment(http: httpx.Client, filename: str, data: bytes) -> dict:
    accepted = http.post(
        "/segmentations", data={"library": LIBRARY}, files={"file": (filename, data)}
    )
    assert accepted.status_code == 202, accepted.text
    job = wait_job(http, accepted.json()["id"])
    assert job["status"] == "succeeded", job["error"]
    return job


@pytest.fixture(scope="module")
def mcap_job(http: httpx.Client) -> tuple[bytes, dict]:
    """An MCAP recording and its finished job."""
    data = drawing_mcap()
    return data, _segment(http, "seq.mcap", data)


def test_segments_csv_has_one_row_per_segment_of_the_job(http: httpx.Client) -> None:
    """The CSV's rows are the job's segments: samples, times, primitive, learned, score."""
    job = _segment(http, "seq.csv", build_sequence_csv(("line", "semicircle-up"), 5))
    response = http.get(f"/segmentations/{job['id']}/segments.csv")
    assert response.status_code == 200
    assert response.headers["content-type"].startswith("text/csv")
    rows = list(csv.DictReader(io.StringIO(response.text)))
    segments = job["result"]["segments"]
    assert len(rows) == len(segments) >= 2
    for row, seg in zip(rows, segments, strict=True):
        assert (int(row["start"]), int(row["end"])) == (seg["start"], seg["end"])
        assert float(row["t_start"]) == pytest.approx(seg["t_start"])
        assert float(row["t_end"]) == pytest.approx(seg["t_end"])
        assert row["primitive_name"] == seg["primitive_name"]
        assert row["learned"] == str(seg["learned"]).lower()
        assert float(row["score"]) == pytest.approx(seg["score"])
    assert [r["primitive_name"] for r in rows] == ["line", "semicircle-up"]


def test_annotated_mcap_holds_the_original_and_a_segments_channel(
    http: httpx.Client, mcap_job: tuple[bytes, dict]
) -> None:
    """Read back: every original message unchanged, plus one JSON message per segment."""
    original, job = mcap_job
    response = http.get(f"/segmentations/{job['id']}/annotated.mcap")
    assert response.status_code == 200
    assert response.headers["content-type"] == "application/x-mcap"
    before = [
        (c.topic, m.log_time, m.data)
        for _, c, m in make_reader(io.BytesIO(original)).iter_messages()
    ]
    after: dict[str, list] = {}
    schemas = {}
    for schema, channel, message in make_reader(io.BytesIO(response.content)).iter_messages():
        after.setdefault(channel.topic, []).append(message)
        schemas[channel.topic] = (schema.name, schema.encoding, channel.message_encoding)
    copied = [("hand", m.log_time, m.data) for m in after["hand"]]
    assert copied == before
    segments = job["result"]["segments"]
    published = [json.loads(m.data) for m in after[SEGMENTS_TOPIC]]
    assert [p["primitive_name"] for p in published] == [s["primitive_name"] for s in segments]
    assert [(p["start"], p["end"]) for p in published] == [(s["start"], s["end"]) for s in segments]
    t0 = before[0][1]
    assert job["result"]["t0_ns"] == t0
    for message, seg in zip(after[SEGMENTS_TOPIC], segments, strict=True):
        assert message.log_time == t0 + round(seg["t_start"] * 1e9)
    assert schemas[SEGMENTS_TOPIC] == ("dmpseg.Segment", "jsonschema", "json")
    assert schemas[LOG_TOPIC][0] == "foxglove.Log"
    assert len(after[LOG_TOPIC]) == len(segments)


def test_annotated_mcap_of_a_csv_upload_is_a_404_problem(http: httpx.Client) -> None:
    """A CSV recording has no annotated MCAP; the problem says so."""
    job = _segment(http, "seq.csv", build_sequence_csv(("squiggle-h",), 6))
    response = http.get(f"/segmentations/{job['id']}/annotated.mcap")
    assert response.status_code == 404
    assert response.headers["content-type"] == "application/problem+json"
    assert "MCAP uploads only" in response.json()["detail"]


def test_results_of_an_unfinished_or_unknown_job_are_problems(http: httpx.Client) -> None:
    """Before a job succeeds its exports are 409 job-not-finished; unknown ids 404."""
    accepted = http.post(
        "/segmentations",
        data={"library": LIBRARY},
        files={"file": ("q.csv", build_sequence_csv(("line", "squiggle-h", "line"), 14))},
    )
    early = http.get(f"/segmentations/{accepted.json()['id']}/segments.csv")
    if early.status_code != 200:  # it may, rarely, already have finished
        assert early.status_code == 409
        assert early.json()["type"].endswith("/job-not-finished")
    assert http.get("/segmentations/nope/segments.csv").status_code == 404
    assert http.get("/segmentations/nope/annotated.mcap").status_code == 404
