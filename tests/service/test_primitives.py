"""Primitives over HTTP: import/export round trip, list, rename, delete, train, roll out."""

from __future__ import annotations

from collections.abc import Callable

import httpx
import pytest

from engine.primitives.primitive import Primitive

pytestmark = pytest.mark.anyio


async def _import(client: httpx.AsyncClient, lib: str, primitive: Primitive) -> httpx.Response:
    return await client.post(
        f"/libraries/{lib}/primitives",
        json={"name": primitive.name, "parameters": primitive.to_dict()},
    )


async def test_export_then_import_round_trips_unchanged(
    client: httpx.AsyncClient, make_primitive: Callable[..., Primitive]
) -> None:
    """What one library exports, another imports with identical parameters."""
    for name in ("a", "b"):
        await client.post("/libraries", json={"name": name, "dof": 2})
    created = await _import(client, "a", make_primitive(2, name="circle"))
    assert created.status_code == 201
    exported = (await client.get(created.headers["location"])).json()
    assert exported["origin"] == "imported" and exported["dof"] == 2
    imported = await client.post("/libraries/b/primitives", json=exported)
    assert imported.status_code == 201
    again = imported.json()
    assert again["parameters"] == exported["parameters"]
    assert again["name"] == "circle" and again["library"] == "b"
    rebuilt = Primitive.from_dict(again["parameters"])
    assert rebuilt.n_basis == exported["n_basis"]


async def test_import_with_wrong_dof_is_422(
    client: httpx.AsyncClient, make_primitive: Callable[..., Primitive]
) -> None:
    """A 3-DOF primitive cannot go into a 2-DOF library."""
    await client.post("/libraries", json={"name": "a", "dof": 2})
    response = await _import(client, "a", make_primitive(3))
    assert response.status_code == 422
    assert response.json()["type"].endswith("/dof-mismatch")


async def test_malformed_parameters_are_422_engine_problem(client: httpx.AsyncClient) -> None:
    """Parameters the engine rejects answer 422 naming the problem, never 500."""
    await client.post("/libraries", json={"name": "a", "dof": 2})
    response = await client.post(
        "/libraries/a/primitives", json={"name": "x", "parameters": {"weights": [[1, 2]]}}
    )
    assert response.status_code == 422
    assert response.json()["type"].endswith("/invalid-primitive")


async def test_unsupported_content_type_is_415(client: httpx.AsyncClient) -> None:
    """A text/plain body to the primitives collection answers 415."""
    await client.post("/libraries", json={"name": "a", "dof": 2})
    response = await client.post(
        "/libraries/a/primitives", content=b"hi", headers={"content-type": "text/plain"}
    )
    assert response.status_code == 415


async def test_list_pages_and_counts(
    client: httpx.AsyncClient, make_primitive: Callable[..., Primitive]
) -> None:
    """limit/offset page the list; total counts all; items carry the summary fields."""
    await client.post("/libraries", json={"name": "a", "dof": 2})
    for i in range(3):
        await _import(client, "a", make_primitive(2, name=f"p{i}", seed=i))
    page = (await client.get("/libraries/a/primitives", params={"limit": 2, "offset": 1})).json()
    assert page["total"] == 3
    assert [p["name"] for p in page["items"]] == ["p1", "p2"]
    assert set(page["items"][0]) >= {"id", "name", "dof", "n_basis", "origin", "created_at"}


async def test_rename_delete_and_version_increments(
    client: httpx.AsyncClient, make_primitive: Callable[..., Primitive]
) -> None:
    """Each change bumps the library version; a taken name is 409; deleted is 404."""
    await client.post("/libraries", json={"name": "a", "dof": 2})
    first = (await _import(client, "a", make_primitive(2, name="one"))).json()
    await _import(client, "a", make_primitive(2, name="two"))
    url = f"/libraries/a/primitives/{first['id']}"
    renamed = await client.patch(url, json={"name": "wipe"})
    assert renamed.status_code == 200 and renamed.json()["name"] == "wipe"
    assert renamed.json()["parameters"]["name"] == "wipe"
    assert (await client.patch(url, json={"name": "two"})).status_code == 409
    assert (await client.delete(url)).status_code == 204
    assert (await client.get(url)).status_code == 404
    library = (await client.get("/libraries/a")).json()
    assert library["version"] == 1 + 2 + 1 + 1
    assert library["n_primitives"] == 1


async def test_multipart_training_needs_demonstrations(client: httpx.AsyncClient) -> None:
    """A training form without files answers 422 naming the field."""
    await client.post("/libraries", json={"name": "a", "dof": 2})
    response = await client.post(
        "/libraries/a/primitives", data={"name": "x"}, files={"other": ("a.txt", b"1")}
    )
    assert response.status_code == 422
    assert "demonstrations" in response.json()["detail"]


async def test_training_from_csv_files_creates_a_primitive(
    client: httpx.AsyncClient, make_csv: Callable[..., bytes]
) -> None:
    """Two CSV demonstrations train a 2-DOF primitive with origin 'demonstrations'."""
    await client.post("/libraries", json={"name": "a", "dof": 2})
    files = [
        ("demonstrations", (f"d{i}.csv", make_csv(2, 120 + 10 * i), "text/csv")) for i in range(2)
    ]
    response = await client.post(
        "/libraries/a/primitives", data={"name": "wave", "n_basis": "10"}, files=files
    )
    assert response.status_code == 201, response.text
    body = response.json()
    assert (body["name"], body["origin"], body["dof"], body["n_basis"]) == (
        "wave",
        "demonstrations",
        2,
        10,
    )


async def test_training_with_unreadable_file_is_415(client: httpx.AsyncClient) -> None:
    """Random bytes as a demonstration answer 415 (unknown format), not 500."""
    await client.post("/libraries", json={"name": "a", "dof": 2})
    files = [("demonstrations", ("x.bin", bytes(range(256)) * 4, "application/octet-stream"))]
    response = await client.post("/libraries/a/primitives", data={"name": "w"}, files=files)
    assert response.status_code == 415, response.text


async def test_rollout_goes_from_start_to_goal(
    client: httpx.AsyncClient, make_primitive: Callable[..., Primitive]
) -> None:
    """A rollout has duration*rate samples, t = i/rate, and ends near the goal."""
    await client.post("/libraries", json={"name": "a", "dof": 2})
    created = (await _import(client, "a", make_primitive(2))).json()
    response = await client.post(
        f"/libraries/a/primitives/{created['id']}/rollout",
        json={"start": [0.0, 0.0], "goal": [0.5, -0.2], "duration": 1.0, "rate": 100},
    )
    assert response.status_code == 200, response.text
    body = response.json()
    assert body["t"][1] == pytest.approx(0.01)
    assert len(body["positions"]) == len(body["t"]) == pytest.approx(100, abs=1)
    assert body["positions"][0] == pytest.approx([0.0, 0.0], abs=1e-6)
    assert body["positions"][-1] == pytest.approx([0.5, -0.2], abs=0.05)


async def test_rollout_with_wrong_start_length_is_422(
    client: httpx.AsyncClient, make_primitive: Callable[..., Primitive]
) -> None:
    """A start of the wrong dimension answers 422."""
    await client.post("/libraries", json={"name": "a", "dof": 2})
    created = (await _import(client, "a", make_primitive(2))).json()
    response = await client.post(
        f"/libraries/a/primitives/{created['id']}/rollout", json={"start": [0.0], "rate": 50}
    )
    assert response.status_code == 422
