"""Idempotent uploads on a real server: one recording per SHA-256, Idempotency-Key rules."""

from __future__ import annotations

import hashlib
from collections.abc import Iterator
from pathlib import Path

import httpx
import pytest

from tests.service.conftest import build_sequence_csv
from tests.service.live_server import (
    LIBRARY,
    http_client,
    import_drawing_library,
    running_server,
    wait_job,
)


@pytest.fixture(scope="module")
def http(tmp_path_factory: pytest.TempPathFactory) -> Iterator[httpx.Client]:
    """A client of a fresh server holding the drawing library."""
    with running_server(tmp_path_factory.mktemp("idempotency")) as base, http_client(base) as c:
        import_drawing_library(c)
        yield c


def _post(http: httpx.Client, key: str | None, data: bytes, **fields: str) -> httpx.Response:
    headers = {"idempotency-key": key} if key else {}
    return http.post(
        "/segmentations",
        data={"library": LIBRARY, **fields},
        files={"file": ("r.csv", data)},
        headers=headers,
    )


def test_same_bytes_are_stored_once_and_found_by_sha256(http: httpx.Client) -> None:
    """Uploading the same bytes twice gives one recording (201 then 200), findable by hash."""
    data = build_sequence_csv(("line",), 7)
    first = http.post("/recordings", files={"file": ("a.csv", data)})
    again = http.post("/recordings", files={"file": ("b.csv", data)})
    assert (first.status_code, again.status_code) == (201, 200)
    assert first.json()["id"] == again.json()["id"]
    digest = hashlib.sha256(data).hexdigest()
    found = http.get("/recordings", params={"sha256": digest}).json()
    assert found["total"] == 1 and found["items"][0]["id"] == first.json()["id"]
    assert http.get("/recordings", params={"sha256": "0" * 64}).json()["items"] == []


def test_same_key_and_content_returns_the_first_job(http: httpx.Client) -> None:
    """A repeated request answers 200 with the same id and Location, and no new job."""
    data = build_sequence_csv(("line", "squiggle-h"), 8)
    before = http.get("/segmentations").json()["total"]
    first = _post(http, "key-same", data, method="dmp")
    assert first.status_code == 202, first.text
    again = _post(http, "key-same", data, method="dmp")
    assert again.status_code == 200, again.text
    assert again.json()["id"] == first.json()["id"]
    assert again.headers["location"] == first.headers["location"]
    assert http.get("/segmentations").json()["total"] == before + 1
    wait_job(http, first.json()["id"])
    finished = _post(http, "key-same", data, method="dmp")
    assert finished.json() == {"id": first.json()["id"], "status": "succeeded"}


def test_same_key_by_recording_id_is_the_same_request(http: httpx.Client) -> None:
    """Sending the stored recording's id instead of its bytes replays the same job."""
    data = build_sequence_csv(("semicircle-up",), 9)
    first = _post(http, "key-by-id", data)
    recording = http.get(f"/segmentations/{first.json()['id']}").json()["recording"]
    again = http.post(
        "/segmentations",
        data={"library": LIBRARY, "recording": recording},
        headers={"idempotency-key": "key-by-id"},
    )
    assert again.status_code == 200 and again.json()["id"] == first.json()["id"]


@pytest.mark.parametrize(
    ("other_bytes", "fields"),
    [(False, {"search": "greedy"}), (True, {})],
    ids=["other-options", "other-file"],
)
def test_same_key_with_other_content_is_a_409_problem(
    http: httpx.Client, other_bytes: bool, fields: dict[str, str]
) -> None:
    """Reusing a key for other bytes or options is refused with problem+json, no job made."""
    key = f"key-conflict-{other_bytes}"
    data = build_sequence_csv(("line",), 10)
    assert _post(http, key, data).status_code == 202
    before = http.get("/segmentations").json()["total"]
    other = build_sequence_csv(("line",), 11) if other_bytes else data
    response = _post(http, key, other, **fields)
    assert response.status_code == 409
    assert response.headers["content-type"] == "application/problem+json"
    problem = response.json()
    assert problem["type"].endswith("/idempotency-key-reused") and key in problem["detail"]
    assert http.get("/segmentations").json()["total"] == before


def test_requests_without_a_key_make_new_jobs_on_one_recording(http: httpx.Client) -> None:
    """Without a key every POST is a new job, but the bytes are still stored once."""
    data = build_sequence_csv(("squiggle-h",), 12)
    ids = [_post(http, None, data).json()["id"] for _ in range(2)]
    jobs = [http.get(f"/segmentations/{i}").json() for i in ids]
    assert ids[0] != ids[1] and jobs[0]["recording"] == jobs[1]["recording"]


def test_a_malformed_key_is_a_400_problem(http: httpx.Client) -> None:
    """An over-long Idempotency-Key is refused before anything is stored."""
    response = _post(http, "k" * 201, build_sequence_csv(("line",), 13))
    assert response.status_code == 400
    assert response.json()["type"].endswith("/invalid-idempotency-key")


def test_migration_merges_duplicate_recordings(tmp_path: Path) -> None:
    """A version-1 database with the same bytes stored twice keeps one row; jobs follow it."""
    import sqlite3

    from service.store import Store
    from service.store.database import _MIGRATIONS

    path = tmp_path / "old.sqlite3"
    conn = sqlite3.connect(path)
    conn.executescript(_MIGRATIONS[0] + "PRAGMA user_version = 1;")
    conn.execute("INSERT INTO libraries VALUES (1, 'a', 2, 1, 't', 't')")
    for rid in ("r1", "r2"):
        conn.execute("INSERT INTO recordings VALUES (?, 'abc', 'csv', 1, x'00', '{}', 't')", (rid,))
        conn.execute(
            "INSERT INTO jobs (id, library_id, library_name, recording_id, options, status,"
            " created_at) VALUES (?, 1, 'a', ?, '{}', 'queued', 't')",
            (f"j-{rid}", rid),
        )
    conn.commit()
    conn.close()
    store = Store(path)
    assert store.jobs.get("j-r1").recording_id == store.jobs.get("j-r2").recording_id == "r1"
    assert store.recordings.list()[1] == 1
    store.close()
