"""A confidence per segment, runs and the window in every form of a job's result.

Against a real `dmpseg serve` (its process pool, SQLite): the job JSON, ``segments.csv``,
``runs.csv``, the annotated MCAP and ``min_confidence`` with its validation.
"""

from __future__ import annotations

import csv
import io
import json
from collections.abc import Iterator

import httpx
import numpy as np
import pytest
from mcap.reader import make_reader

from service.jobs.results import CSV_COLUMNS, RUN_COLUMNS
from service.outputs.annotate import LOG_TOPIC, RUNS_TOPIC, SEGMENTS_TOPIC
from tests.service.conftest import build_sequence_csv
from tests.service.live_server import (
    LIBRARY,
    drawing_mcap,
    http_client,
    import_drawing_library,
    running_server,
    wait_job,
)

#: The columns of segments.csv before the confidence fields were added, in their order.
OLD_COLUMNS = (
    "start",
    "end",
    "t_start",
    "t_end",
    "primitive_id",
    "primitive_name",
    "learned",
    "score",
    "tau",
)


@pytest.fixture(scope="module")
def http(tmp_path_factory: pytest.TempPathFactory) -> Iterator[httpx.Client]:
    """A client of a fresh server holding the drawing library (line, semicircle-up,
    squiggle-h) and the same library without semicircle-up."""
    with running_server(tmp_path_factory.mktemp("confidence")) as base, http_client(base) as c:
        import_drawing_library(c)
        import_drawing_library(c, "draw-no-semi")
        semi = next(
            p
            for p in c.get("/libraries/draw-no-semi/primitives").json()["items"]
            if p["name"] == "semicircle-up"
        )
        assert c.delete(f"/libraries/draw-no-semi/primitives/{semi['id']}").status_code == 204
        yield c


def _segment(http: httpx.Client, data: bytes, filename: str = "seq.csv", **fields: str) -> dict:
    accepted = http.post(
        "/segmentations",
        data={"library": LIBRARY, **fields},
        files={"file": (filename, data)},
    )
    assert accepted.status_code == 202, accepted.text
    job = wait_job(http, accepted.json()["id"])
    assert job["status"] == "succeeded", job["error"]
    return job


@pytest.fixture(scope="module")
def repeated(http: httpx.Client) -> dict:
    """A job on line, line, squiggle-h: two consecutive segments of one primitive."""
    return _segment(http, distinct_sequence_csv(("line", "line", "squiggle-h"), 3))


def distinct_sequence_csv(names: tuple[str, ...], seed: int) -> bytes:
    """Like ``build_sequence_csv``, with the k-th movement drawn from the k-th held-out
    instance, so a repeated primitive is two different movements."""
    from fixtures.drawing import DT, test_instances

    pieces = test_instances(seed)
    joined = [np.zeros((1, 2))]
    for k, name in enumerate(names):
        piece = pieces[name][k % len(pieces[name])]
        joined.append(piece[1:] - piece[0] + joined[-1][-1])
    positions = np.vstack(joined)
    rows = ["t,x,y"] + [f"{i * DT:.4f},{x:.6f},{y:.6f}" for i, (x, y) in enumerate(positions)]
    return ("\n".join(rows) + "\n").encode()


def _library_ids(http: httpx.Client, library: str) -> dict[int, str]:
    items = http.get(f"/libraries/{library}/primitives").json()["items"]
    return {p["id"]: p["name"] for p in items}


def test_every_segment_has_a_confidence_runner_up_and_posterior_over_library_ids(
    http: httpx.Client, repeated: dict
) -> None:
    """Confidence in [0, 1] equal to the label's posterior probability; the posterior is
    most probable first and names library ids or null ("new"); the runner-up is the best
    other hypothesis; nothing is uncertain without min_confidence."""
    ids = _library_ids(http, LIBRARY)
    segments = repeated["result"]["segments"]
    assert [s["primitive_name"] for s in segments] == ["line", "line", "squiggle-h"]
    for seg in segments:
        assert 0.0 <= seg["confidence"] <= 1.0
        posterior = seg["posterior"]
        probabilities = [h["probability"] for h in posterior]
        assert probabilities == sorted(probabilities, reverse=True)
        assert sum(probabilities) <= 1.0 + 1e-9
        for hypothesis in posterior:
            if hypothesis["primitive_id"] is None:
                assert hypothesis["name"] == "new"
            else:
                assert ids[hypothesis["primitive_id"]] == hypothesis["name"]
        own = [h for h in posterior if h["primitive_id"] == seg["primitive_id"]]
        assert own and own[0]["probability"] == pytest.approx(seg["confidence"])
        others = [h for h in posterior if h["primitive_id"] != seg["primitive_id"]]
        assert (others[0]["primitive_id"], others[0]["name"]) == (
            seg["runner_up_id"],
            seg["runner_up_name"],
        )
        assert seg["margin"] is not None and seg["margin_new"] is not None
        assert seg["uncertain"] is False
        assert seg["fit_start"] < seg["fit_end"]
        assert seg["amplitude"] is None  # discrete primitives


def test_runs_merge_consecutive_segments_of_one_primitive_with_their_count(
    repeated: dict,
) -> None:
    """line, line, squiggle-h gives the runs line ×2 and squiggle-h ×1, spanning their
    segments; the window of the run is in the result."""
    result = repeated["result"]
    segments, runs = result["segments"], result["runs"]
    assert [(r["primitive_name"], r["first"], r["count"]) for r in runs] == [
        ("line", 0, 2),
        ("squiggle-h", 2, 1),
    ]
    for run in runs:
        first, last = segments[run["first"]], segments[run["first"] + run["count"] - 1]
        assert (run["start"], run["end"]) == (first["start"], last["end"])
        assert run["t_start"] == pytest.approx(first["t_start"])
        assert run["t_end"] == pytest.approx(last["t_end"])
        assert run["primitive_id"] == first["primitive_id"] and run["learned"] is False
    low, high = result["window"]
    assert 0 < low < high
    assert all(low - 0.02 <= s["t_end"] - s["t_start"] for s in segments)


def test_min_confidence_marks_the_segments_below_it_uncertain(http: httpx.Client) -> None:
    """min_confidence=1 marks every segment whose confidence is below 1; 0 marks none."""
    data = build_sequence_csv(("line", "semicircle-up", "squiggle-h"), 5)
    strict = _segment(http, data, min_confidence="1")["result"]["segments"]
    loose = _segment(http, data, min_confidence="0")["result"]["segments"]
    assert [s["uncertain"] for s in strict] == [s["confidence"] < 1.0 for s in strict]
    assert any(s["uncertain"] for s in strict)
    assert not any(s["uncertain"] for s in loose)
    assert [s["confidence"] for s in strict] == pytest.approx([s["confidence"] for s in loose])


@pytest.mark.parametrize("value", ["1.5", "-0.1", "nan", "sure"])
def test_min_confidence_outside_0_to_1_is_a_422_naming_the_field(
    http: httpx.Client, value: str
) -> None:
    """An out-of-range or non-numeric min_confidence is a validation problem naming it."""
    response = http.post(
        "/segmentations",
        data={"library": LIBRARY, "min_confidence": value},
        files={"file": ("seq.csv", build_sequence_csv(("line",), 7))},
    )
    assert response.status_code == 422
    assert response.headers["content-type"] == "application/problem+json"
    problem = response.json()
    assert ["body", "min_confidence"] in [e["loc"] for e in problem["errors"]]
    assert "min_confidence" in problem["detail"]


def test_min_confidence_is_part_of_the_idempotency_content(http: httpx.Client) -> None:
    """The same key with the same min_confidence replays the job; with another one it is
    a 409 idempotency-key-reused."""
    data = build_sequence_csv(("squiggle-h", "line"), 8)
    headers = {"idempotency-key": "confidence-key-1"}

    def post(value: str) -> httpx.Response:
        return http.post(
            "/segmentations",
            data={"library": LIBRARY, "min_confidence": value},
            files={"file": ("k.csv", data)},
            headers=headers,
        )

    first = post("0.8")
    assert first.status_code == 202
    again = post("0.8")
    assert again.status_code == 200 and again.json()["id"] == first.json()["id"]
    other = post("0.9")
    assert other.status_code == 409
    assert other.json()["type"].endswith("/idempotency-key-reused")
    wait_job(http, first.json()["id"])


def test_learned_primitives_in_runs_and_posteriors_carry_their_new_ids(
    http: httpx.Client,
) -> None:
    """Without semicircle-up, line, semicircle-up ×2, squiggle-h learns one primitive: its
    two segments, their run and their posterior name its new id, which the library lists."""
    job = _segment(
        http,
        distinct_sequence_csv(("line", "semicircle-up", "semicircle-up", "squiggle-h"), 3),
        library="draw-no-semi",
    )
    result = job["result"]
    (learned_id,) = result["learned_primitives"]
    ids = _library_ids(http, "draw-no-semi")
    name = ids[learned_id]
    assert [(r["primitive_id"], r["count"]) for r in result["runs"]] == [
        (next(i for i, n in ids.items() if n == "line"), 1),
        (learned_id, 2),
        (next(i for i, n in ids.items() if n == "squiggle-h"), 1),
    ]
    assert result["runs"][1]["primitive_name"] == name and result["runs"][1]["learned"]
    for seg in result["segments"][1:3]:
        assert seg["primitive_id"] == learned_id
        assert {"primitive_id": learned_id, "name": name} == {
            k: v for k, v in seg["posterior"][0].items() if k != "probability"
        }
    named = [h["primitive_id"] for s in result["segments"] for h in s["posterior"]]
    named += [s["runner_up_id"] for s in result["segments"]]
    assert {i for i in named if i is not None} <= set(ids)


def test_segments_csv_keeps_its_columns_first_and_adds_confidence_and_run(
    http: httpx.Client, repeated: dict
) -> None:
    """The old columns come first, in order, then the confidence fields and the index of
    the segment's run; every cell matches the job's JSON."""
    response = http.get(f"/segmentations/{repeated['id']}/segments.csv")
    assert response.status_code == 200
    header = response.text.splitlines()[0].split(",")
    assert tuple(header[: len(OLD_COLUMNS)]) == OLD_COLUMNS
    assert tuple(header) == CSV_COLUMNS
    assert header[len(OLD_COLUMNS) :] == [
        "confidence",
        "runner_up_id",
        "runner_up_name",
        "margin",
        "margin_new",
        "uncertain",
        "run",
    ]
    rows = list(csv.DictReader(io.StringIO(response.text)))
    segments = repeated["result"]["segments"]
    assert len(rows) == len(segments)
    for row, seg in zip(rows, segments, strict=True):
        assert float(row["confidence"]) == pytest.approx(seg["confidence"])
        assert row["runner_up_name"] == seg["runner_up_name"]
        assert row["runner_up_id"] == (
            "" if seg["runner_up_id"] is None else str(seg["runner_up_id"])
        )
        assert float(row["margin"]) == pytest.approx(seg["margin"])
        assert float(row["margin_new"]) == pytest.approx(seg["margin_new"])
        assert row["uncertain"] == "false"
    assert [row["run"] for row in rows] == ["0", "0", "1"]


def test_runs_csv_has_one_row_per_run(http: httpx.Client, repeated: dict) -> None:
    """runs.csv lists the runs of the JSON result with their index, span and count."""
    response = http.get(f"/segmentations/{repeated['id']}/runs.csv")
    assert response.status_code == 200
    assert response.headers["content-type"].startswith("text/csv")
    assert "runs.csv" in response.headers["content-disposition"]
    assert tuple(response.text.splitlines()[0].split(",")) == RUN_COLUMNS
    rows = list(csv.DictReader(io.StringIO(response.text)))
    runs = repeated["result"]["runs"]
    assert [int(r["run"]) for r in rows] == list(range(len(runs)))
    for row, run in zip(rows, runs, strict=True):
        assert (int(row["start"]), int(row["end"])) == (run["start"], run["end"])
        assert (int(row["first"]), int(row["count"])) == (run["first"], run["count"])
        assert row["primitive_name"] == run["primitive_name"]
        assert int(row["primitive_id"]) == run["primitive_id"]
    assert http.get("/segmentations/nope/runs.csv").status_code == 404


def test_annotated_mcap_carries_confidence_runs_and_logs_uncertain_segments(
    http: httpx.Client,
) -> None:
    """With min_confidence=1: each /dmpseg/segments message has its confidence fields and
    run; /dmpseg/runs has one message per run at its start; the log warns of each
    uncertain segment, naming its runner-up."""
    original = drawing_mcap(3, ("line", "line", "squiggle-h"))
    job = _segment(http, original, "seq.mcap", min_confidence="1")
    result = job["result"]
    response = http.get(f"/segmentations/{job['id']}/annotated.mcap")
    assert response.status_code == 200
    topics: dict[str, list] = {}
    schemas = {}
    for schema, channel, message in make_reader(io.BytesIO(response.content)).iter_messages():
        topics.setdefault(channel.topic, []).append(message)
        schemas[channel.topic] = schema.name
    assert schemas[RUNS_TOPIC] == "dmpseg.Run"
    published = [json.loads(m.data) for m in topics[SEGMENTS_TOPIC]]
    for message, seg in zip(published, result["segments"], strict=True):
        for key in ("confidence", "runner_up_id", "runner_up_name", "uncertain", "posterior"):
            assert message[key] == seg[key]
    assert [m["run"] for m in published] == [0, 0, 1]
    runs = [json.loads(m.data) for m in topics[RUNS_TOPIC]]
    assert [(r["primitive_name"], r["count"]) for r in runs] == [
        (r["primitive_name"], r["count"]) for r in result["runs"]
    ]
    t0 = result["t0_ns"]
    for message, run in zip(topics[RUNS_TOPIC], result["runs"], strict=True):
        assert message.log_time == t0 + round(run["t_start"] * 1e9)
    logs = [json.loads(m.data) for m in topics[LOG_TOPIC]]
    assert len(logs) == len(result["segments"])
    for log, seg in zip(logs, result["segments"], strict=True):
        assert f"confidence {seg['confidence']:.2f}" in log["message"]
        if seg["uncertain"]:
            assert log["level"] == 3
            assert f"uncertain, runner-up {seg['runner_up_name']}" in log["message"]
        else:
            assert log["level"] == 2
    assert any(seg["uncertain"] for seg in result["segments"])


def test_dtw_segments_have_no_confidence(http: httpx.Client) -> None:
    """The DTW baseline reports no confidence, runner-up or posterior, yet has its runs."""
    job = _segment(http, build_sequence_csv(("line", "squiggle-h"), 9), method="dtw")
    for seg in job["result"]["segments"]:
        assert seg["confidence"] is None and seg["runner_up_id"] is None
        assert seg["posterior"] == [] and seg["uncertain"] is False
    assert sum(r["count"] for r in job["result"]["runs"]) == len(job["result"]["segments"])
    rows = list(
        csv.DictReader(io.StringIO(http.get(f"/segmentations/{job['id']}/segments.csv").text))
    )
    assert all(row["confidence"] == "" for row in rows)


def test_with_split_parts_no_run_spans_a_gap(http: httpx.Client) -> None:
    """Read in two parts, the runs index the segments of the whole recording, each lies
    inside one part, and together they count every segment."""
    from tests.service.test_reader_fields import gapped_csv

    job = _segment(http, gapped_csv(1.0), "gap.csv", split="true", max_gap="0.5")
    result = job["result"]
    segments, parts = result["segments"], result["parts"]
    assert len(parts) == 2
    assert sum(r["count"] for r in result["runs"]) == len(segments)
    for run in result["runs"]:
        assert any(p["start"] <= run["start"] < run["end"] <= p["end"] for p in parts)
        members = segments[run["first"] : run["first"] + run["count"]]
        assert {s["primitive_id"] for s in members} == {run["primitive_id"]}
        assert (members[0]["start"], members[-1]["end"]) == (run["start"], run["end"])
    assert result["window"][0] < result["window"][1]


@pytest.mark.anyio
async def test_a_result_stored_before_confidence_and_runs_still_serves(
    make_settings, helpers
) -> None:
    """A stored result without the new fields (as jobs finished before them) validates,
    with null confidences, no runs and no window; its CSVs have the new columns empty."""
    import sqlite3

    settings = make_settings()
    async with helpers.running_app(settings) as client:
        await helpers.import_trained_drawing_library(client)
        accepted = await client.post(
            "/segmentations",
            data={"library": "draw"},
            files={"file": ("s.csv", build_sequence_csv(("line", "squiggle-h"), 4))},
        )
        job = await helpers.wait_for_job(client, accepted.headers["location"])
        old = dict(job["result"])
        old["segments"] = [{k: s[k] for k in OLD_COLUMNS + ("goal",)} for s in old["segments"]]
        for key in ("runs", "window"):
            del old[key]
        with sqlite3.connect(settings.db) as conn:
            conn.execute("UPDATE jobs SET result = ? WHERE id = ?", (json.dumps(old), job["id"]))
        again = (await client.get(f"/segmentations/{job['id']}")).json()["result"]
        assert again["runs"] == [] and again["window"] is None
        assert all(s["confidence"] is None and s["posterior"] == [] for s in again["segments"])
        table = (await client.get(f"/segmentations/{job['id']}/segments.csv")).text
        rows = list(csv.DictReader(io.StringIO(table)))
        assert [r["primitive_name"] for r in rows] == [s["primitive_name"] for s in old["segments"]]
        assert all(r["confidence"] == "" and r["run"] == "" for r in rows)
        runs = (await client.get(f"/segmentations/{job['id']}/runs.csv")).text
        assert runs.splitlines() == [",".join(RUN_COLUMNS)]
        plot = await client.get(f"/segmentations/{job['id']}/plot.png")
        assert plot.status_code == 200
