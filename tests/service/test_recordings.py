"""Recordings over HTTP: upload, inspect, fetch; unreadable uploads are 4xx problems."""

from __future__ import annotations

from collections.abc import Callable

import httpx
import pytest

pytestmark = pytest.mark.anyio


async def test_uploaded_csv_reports_its_stream(
    client: httpx.AsyncClient, make_csv: Callable[..., bytes]
) -> None:
    """A t,x,y CSV is stored and reported as one 2-DOF stream at 100 Hz."""
    response = await client.post("/recordings", files={"file": ("r.csv", make_csv(2, 300))})
    assert response.status_code == 201, response.text
    body = response.json()
    assert body["format"] == "csv"
    [stream] = body["streams"]
    assert (stream["dof"], stream["n_samples"]) == (2, 300)
    assert stream["sample_rate"] == pytest.approx(100.0)
    again = await client.get(response.headers["location"])
    assert again.status_code == 200 and again.json() == body


async def test_unknown_format_is_415(client: httpx.AsyncClient) -> None:
    """Binary noise answers 415 problem+json."""
    response = await client.post("/recordings", files={"file": ("x.bin", bytes(range(256)) * 8)})
    assert response.status_code == 415, response.text
    assert response.headers["content-type"] == "application/problem+json"


async def test_empty_upload_is_422(client: httpx.AsyncClient) -> None:
    """An empty file answers 422 naming the field."""
    response = await client.post("/recordings", files={"file": ("e.csv", b"")})
    assert response.status_code == 422
    assert "'file'" in response.json()["detail"]


async def test_missing_file_field_is_422(client: httpx.AsyncClient) -> None:
    """A form without 'file' answers 422 validation error."""
    response = await client.post("/recordings", data={"topic": "x"})
    assert response.status_code == 422
    assert response.json()["type"].endswith("/validation-error")


async def test_unknown_recording_is_404(client: httpx.AsyncClient) -> None:
    """An id that was never issued answers 404."""
    assert (await client.get("/recordings/does-not-exist")).status_code == 404


async def test_missing_column_is_a_4xx_problem(
    client: httpx.AsyncClient, make_csv: Callable[..., bytes]
) -> None:
    """Asking for a column the CSV lacks answers 422 with the candidates."""
    response = await client.post(
        "/recordings", files={"file": ("r.csv", make_csv(2))}, data={"columns": "x,q"}
    )
    assert response.status_code == 422, response.text
    assert response.json()["status"] == 422
