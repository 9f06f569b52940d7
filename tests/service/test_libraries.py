"""Libraries over HTTP: create, list, show, delete, and their problems."""

from __future__ import annotations

import httpx
import pytest

pytestmark = pytest.mark.anyio


async def test_health_reports_ok_and_version(client: httpx.AsyncClient) -> None:
    """GET /health answers ok with the package version."""
    response = await client.get("/health")
    assert response.status_code == 200
    assert response.json()["status"] == "ok"
    assert response.json()["version"]


async def test_created_library_is_listed_and_shown(client: httpx.AsyncClient) -> None:
    """A created library appears in the list and at its own URL, version 1, empty."""
    created = await client.post("/libraries", json={"name": "arm-3d", "dof": 3})
    assert created.status_code == 201
    assert created.headers["location"] == "/libraries/arm-3d"
    listed = (await client.get("/libraries")).json()
    assert [lib["name"] for lib in listed["items"]] == ["arm-3d"]
    shown = (await client.get("/libraries/arm-3d")).json()
    assert (shown["dof"], shown["version"], shown["n_primitives"]) == (3, 1, 0)


async def test_duplicate_library_is_a_409_problem(client: httpx.AsyncClient) -> None:
    """Creating a library twice answers 409 problem+json."""
    await client.post("/libraries", json={"name": "a", "dof": 2})
    response = await client.post("/libraries", json={"name": "a", "dof": 2})
    assert response.status_code == 409
    assert response.headers["content-type"] == "application/problem+json"
    body = response.json()
    assert body["type"] == "https://dmpseg.dev/problems/conflict"
    assert body["status"] == 409 and "'a'" in body["detail"]


@pytest.mark.parametrize(
    "payload",
    [{"name": "a"}, {"name": "bad name!", "dof": 2}, {"name": "a", "dof": 0}, {"dof": 2}],
)
async def test_invalid_library_fields_are_422(client: httpx.AsyncClient, payload: dict) -> None:
    """Missing or out-of-range fields answer 422 with the field named."""
    response = await client.post("/libraries", json=payload)
    assert response.status_code == 422
    body = response.json()
    assert body["type"].endswith("/validation-error")
    assert body["errors"] and body["errors"][0]["loc"][0] == "body"


async def test_malformed_json_is_400(client: httpx.AsyncClient) -> None:
    """A body that is not JSON answers 400, not 422 or 500."""
    response = await client.post(
        "/libraries", content=b"{oops", headers={"content-type": "application/json"}
    )
    assert response.status_code == 400
    assert response.json()["type"].endswith("/malformed-body")


async def test_unknown_library_and_route_are_404_problems(client: httpx.AsyncClient) -> None:
    """Unknown resources and unknown paths both answer 404 problem+json."""
    for path in ("/libraries/nope", "/libraries/nope/primitives", "/no/such/path"):
        response = await client.get(path)
        assert response.status_code == 404, path
        assert response.headers["content-type"] == "application/problem+json"


async def test_deleted_library_is_gone(client: httpx.AsyncClient) -> None:
    """DELETE answers 204 and the library then 404s."""
    await client.post("/libraries", json={"name": "a", "dof": 2})
    assert (await client.delete("/libraries/a")).status_code == 204
    assert (await client.get("/libraries/a")).status_code == 404
    assert (await client.delete("/libraries/a")).status_code == 404


async def test_openapi_declares_problem_media_type(client: httpx.AsyncClient) -> None:
    """Error responses in the OpenAPI document are application/problem+json."""
    spec = (await client.get("/openapi.json")).json()
    responses = spec["paths"]["/libraries"]["post"]["responses"]
    assert "application/problem+json" in responses["409"]["content"]
    assert "application/problem+json" in responses["422"]["content"]
    create = spec["paths"]["/libraries/{lib}/primitives"]["post"]["requestBody"]["content"]
    assert {"multipart/form-data", "application/json"} <= set(create)
    assert "PrimitiveImport" in spec["components"]["schemas"]
