"""Segmentation jobs over HTTP: 202 + Location, polling, results, failures, restart."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import httpx
import pytest

from service.settings import Settings
from service.store import Store

pytestmark = pytest.mark.anyio


async def _upload(client: httpx.AsyncClient, data: bytes) -> str:
    response = await client.post("/recordings", files={"file": ("r.csv", data)})
    assert response.status_code == 201, response.text
    return response.json()["id"]


@pytest.mark.parametrize("fields", [{}, {"recording": "x"}])
async def test_file_xor_recording_is_required(
    client: httpx.AsyncClient, make_csv: Callable[..., bytes], fields: dict
) -> None:
    """Neither or both of file and recording answer 422."""
    await client.post("/libraries", json={"name": "a", "dof": 2})
    files = {"file": ("r.csv", make_csv(2))} if fields else None
    response = await client.post("/segmentations", data={"library": "a", **fields}, files=files)
    assert response.status_code == 422
    assert response.json()["type"].endswith("/file-or-recording")


async def test_unknown_library_or_recording_is_404(client: httpx.AsyncClient) -> None:
    """Segmenting against a missing library or recording answers 404."""
    await client.post("/libraries", json={"name": "a", "dof": 2})
    assert (
        await client.post("/segmentations", data={"library": "zz", "recording": "r"})
    ).status_code == 404
    assert (
        await client.post("/segmentations", data={"library": "a", "recording": "r"})
    ).status_code == 404
    assert (await client.get("/segmentations/nope")).status_code == 404


async def test_recording_with_wrong_dof_is_refused_before_queueing(
    client: httpx.AsyncClient, make_csv: Callable[..., bytes]
) -> None:
    """A 3-DOF recording against a 2-DOF library answers 422 and queues nothing."""
    await client.post("/libraries", json={"name": "a", "dof": 2})
    response = await client.post(
        "/segmentations", data={"library": "a"}, files={"file": ("r.csv", make_csv(3))}
    )
    assert response.status_code == 422
    assert response.json()["type"].endswith("/dof-mismatch")
    assert (await client.get("/segmentations")).json()["total"] == 0


async def test_job_whose_reading_fails_ends_failed_with_a_problem(
    client: httpx.AsyncClient, make_csv: Callable[..., bytes], helpers: Any
) -> None:
    """A stored recording segmented with a missing column: 202, then failed with a 422 problem."""
    await client.post("/libraries", json={"name": "a", "dof": 2})
    recording = await _upload(client, make_csv(2))
    response = await client.post(
        "/segmentations", data={"library": "a", "recording": recording, "columns": "x,q"}
    )
    assert response.status_code == 202
    assert response.json() == {"id": response.json()["id"], "status": "queued"}
    job = await helpers.wait_for_job(client, response.headers["location"])
    assert job["status"] == "failed" and job["result"] is None
    assert job["error"]["status"] == 422 and job["error"]["type"].startswith("https://")
    assert job["started_at"] and job["finished_at"]
    listed = (await client.get("/segmentations", params={"status": "failed"})).json()
    assert [item["id"] for item in listed["items"]] == [job["id"]]


async def test_segments_cover_the_recording_and_name_library_primitives(
    client: httpx.AsyncClient, drawing_csv: bytes, helpers: Any
) -> None:
    """A job succeeds with sorted, contiguous segments over every sample, referring to
    primitive ids of the library, and records the library version it used."""
    ids = await helpers.import_trained_drawing_library(client)
    version = (await client.get("/libraries/draw")).json()["version"]
    response = await client.post(
        "/segmentations",
        data={"library": "draw", "learn": "false"},
        files={"file": ("seq.csv", drawing_csv, "text/csv")},
    )
    assert response.status_code == 202, response.text
    job = await helpers.wait_for_job(client, response.headers["location"])
    assert job["status"] == "succeeded", job["error"]
    assert job["progress"] == 1.0 and job["library_version"] == version
    result = job["result"]
    segments = result["segments"]
    assert segments[0]["start"] == 0 and segments[-1]["end"] == result["n_samples"]
    assert all(a["end"] == b["start"] for a, b in zip(segments, segments[1:], strict=False))
    assert {s["primitive_id"] for s in segments} <= set(ids.values())
    assert result["learned_primitives"] == []


async def test_learned_primitives_join_the_library(
    client: httpx.AsyncClient, drawing_csv: bytes, helpers: Any
) -> None:
    """Segmenting against an empty library with learning on adds 'learned-N' primitives
    in one step (the version grows by one) and every segment refers to one of them."""
    await client.post("/libraries", json={"name": "empty", "dof": 2})
    response = await client.post(
        "/segmentations", data={"library": "empty"}, files={"file": ("seq.csv", drawing_csv)}
    )
    assert response.status_code == 202, response.text
    job = await helpers.wait_for_job(client, response.headers["location"])
    assert job["status"] == "succeeded", job["error"]
    learned = job["result"]["learned_primitives"]
    assert learned
    listed = (await client.get("/libraries/empty/primitives")).json()
    assert sorted(p["id"] for p in listed["items"]) == sorted(learned)
    assert {p["origin"] for p in listed["items"]} == {"learned"}
    assert all(p["name"].startswith("learned-") for p in listed["items"])
    library = (await client.get("/libraries/empty")).json()
    assert library["version"] == job["library_version"] + 1
    segments = job["result"]["segments"]
    assert all(s["learned"] and s["primitive_id"] in learned for s in segments)
    renamed = await client.patch(
        f"/libraries/empty/primitives/{learned[0]}", json={"name": "stroke"}
    )
    assert renamed.json()["name"] == "stroke"


async def test_job_queued_at_shutdown_completes_after_restart(
    make_settings: Callable[..., Settings], drawing_csv: bytes, helpers: Any
) -> None:
    """A job accepted just before the server stops is re-queued and succeeds on restart."""
    settings = make_settings()
    async with helpers.running_app(settings) as client:
        await helpers.import_trained_drawing_library(client)
        response = await client.post(
            "/segmentations", data={"library": "draw"}, files={"file": ("seq.csv", drawing_csv)}
        )
        url = response.headers["location"]
    stopped = Store(settings.db)
    assert stopped.jobs.get(url.rsplit("/", 1)[1]).status in ("queued", "running")
    stopped.close()
    async with helpers.running_app(settings) as client:
        job = await helpers.wait_for_job(client, url)
    assert job["status"] == "succeeded", job["error"]


async def test_empty_database_is_seeded_with_the_fixture_libraries(
    make_settings: Callable[..., Settings], helpers: Any
) -> None:
    """With seeding on, an empty database starts with drawing-2d (and kitchen-3d once its
    fixture exists), each holding trained primitives."""
    import importlib.util

    async with helpers.running_app(make_settings(seed_libraries=True, workers=2)) as client:
        libraries = {lib["name"]: lib for lib in (await client.get("/libraries")).json()["items"]}
    assert libraries["drawing-2d"]["dof"] == 2 and libraries["drawing-2d"]["n_primitives"] == 10
    if importlib.util.find_spec("fixtures.kitchen") is not None:
        assert libraries["kitchen-3d"]["dof"] == 3
