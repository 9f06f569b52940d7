"""A primitive's provenance (origin) is a field of the resource, not a model parameter."""

from __future__ import annotations

import json
import sqlite3
from pathlib import Path

import pytest

from service.store import Store
from tests.service.conftest import build_csv

pytestmark = pytest.mark.anyio


async def test_a_trained_primitive_exported_and_imported_has_equal_parameters(client) -> None:
    """Trained (origin demonstrations) in one library, imported (origin imported) in
    another: the two exports carry the same parameters and differ only in origin."""
    for name in ("a", "b"):
        await client.post("/libraries", json={"name": name, "dof": 2})
    trained = await client.post(
        "/libraries/a/primitives",
        data={"name": "wave"},
        files={"demonstrations": ("d.csv", build_csv(2, 150))},
    )
    assert trained.status_code == 201, trained.text
    exported = (await client.get(trained.headers["location"])).json()
    imported = await client.post("/libraries/b/primitives", json=exported)
    again = (await client.get(imported.headers["location"])).json()
    assert (exported["origin"], again["origin"]) == ("demonstrations", "imported")
    assert again["parameters"] == exported["parameters"]
    assert "origin" not in exported["parameters"]


async def test_an_older_export_with_origin_in_its_parameters_imports_without_it(
    client, make_primitive
) -> None:
    """A document exported before the change (origin inside) imports; the stored
    parameters leave origin out, the resource says imported."""
    await client.post("/libraries", json={"name": "a", "dof": 2})
    document = {**make_primitive(2, name="old").to_dict(), "origin": "learned"}
    created = await client.post("/libraries/a/primitives", json={"parameters": document})
    assert created.status_code == 201, created.text
    body = (await client.get(created.headers["location"])).json()
    assert body["origin"] == "imported" and "origin" not in body["parameters"]


def test_schema_3_moves_origin_out_of_stored_parameters(tmp_path: Path, make_primitive) -> None:
    """A version-2 database whose documents carry origin opens with it removed from the
    parameters and kept in the origin column; the numbers are unchanged."""
    path = tmp_path / "old.sqlite3"
    store = Store(path)
    store.libraries.create("a", 2)
    record = store.primitives.add("a", "p", "learned", make_primitive(2).to_dict())
    store.close()
    conn = sqlite3.connect(path)
    stored = json.loads(conn.execute("SELECT parameters FROM primitives").fetchone()[0])
    conn.execute(
        "UPDATE primitives SET parameters = ?", (json.dumps({**stored, "origin": "learned"}),)
    )
    conn.executescript(
        "DROP TRIGGER jobs_callback_outbox; DROP TABLE callbacks; PRAGMA user_version = 2;"
    )
    conn.commit()
    conn.close()
    store = Store(path)
    again = store.primitives.get("a", record.id)
    store.close()
    assert again.origin == "learned" and "origin" not in again.parameters
    assert again.parameters == record.parameters
