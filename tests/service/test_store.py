"""The SQLite store: pragmas, migrations, job lifecycle, learned primitives in one step."""

from __future__ import annotations

import sqlite3
from collections.abc import Callable
from pathlib import Path

import pytest

from engine.primitives.primitive import Primitive
from service.store import SCHEMA_VERSION, ConflictError, NotFoundError, Store


@pytest.fixture
def store(tmp_path: Path) -> Store:
    s = Store(tmp_path / "db.sqlite3")
    yield s
    s.close()


def test_database_uses_wal_foreign_keys_and_schema_version(tmp_path: Path) -> None:
    """The file is in WAL mode at the current user_version, and reopening keeps it."""
    Store(tmp_path / "db.sqlite3").close()
    conn = sqlite3.connect(tmp_path / "db.sqlite3")
    assert conn.execute("PRAGMA journal_mode").fetchone()[0] == "wal"
    assert conn.execute("PRAGMA user_version").fetchone()[0] == SCHEMA_VERSION
    conn.close()
    reopened = Store(tmp_path / "db.sqlite3")
    with reopened.db.reading() as c:
        assert c.execute("PRAGMA foreign_keys").fetchone()[0] == 1
    reopened.close()


def test_newer_schema_is_refused(tmp_path: Path) -> None:
    """A database from a newer dmpseg is not touched."""
    conn = sqlite3.connect(tmp_path / "db.sqlite3")
    conn.execute(f"PRAGMA user_version = {SCHEMA_VERSION + 1}")
    conn.close()
    with pytest.raises(RuntimeError, match="newer"):
        Store(tmp_path / "db.sqlite3")


def test_primitives_are_stored_as_json_and_deleted_with_their_library(
    store: Store, make_primitive: Callable[..., Primitive]
) -> None:
    """Parameters round-trip through JSON; deleting the library cascades."""
    store.libraries.create("a", 2)
    doc = make_primitive(2).to_dict()
    record = store.primitives.add("a", "p", "demonstrations", doc)
    assert Primitive.from_dict(record.parameters).to_dict() == {**doc, "name": "p"}
    store.libraries.delete("a")
    with store.db.reading() as conn:
        assert conn.execute("SELECT COUNT(*) FROM primitives").fetchone()[0] == 0


def _job(store: Store) -> str:
    recording = store.recordings.add(b"t,x,y\n", "csv", {"streams": []})
    return store.jobs.create("a", recording.id, {"reader": {}, "segment": {}}).id


def test_finished_job_writes_learned_primitives_and_maps_keys(
    store: Store, make_primitive: Callable[..., Primitive]
) -> None:
    """Learned primitives get ids and names learned-N, the version bumps once, segments
    refer to DB ids, and the job records the version it started with."""
    store.libraries.create("a", 2)
    known = store.primitives.add("a", "line", "demonstrations", make_primitive(2).to_dict())
    job_id = _job(store)
    job, primitives = store.jobs.start(job_id)
    assert job.status == "running" and [p.id for p in primitives] == [known.id]
    version_used = job.library_version
    learned = make_primitive(2, name="new-1").with_(key="new-1", origin="learned")
    segment = {
        "t_start": 0.0,
        "t_end": 1.0,
        "learned": False,
        "score": 1.0,
        "tau": 1.0,
        "goal": [1.0, 1.0],
    }
    outcome = {
        "segments": [
            {
                **segment,
                "start": 0,
                "end": 100,
                "primitive_key": str(known.id),
                "primitive_name": "line",
            },
            {
                **segment,
                "start": 100,
                "end": 150,
                "primitive_key": "new-1",
                "primitive_name": "new-1",
                "learned": True,
            },
        ],
        "learned": [{"key": "new-1", "parameters": learned.to_dict()}],
        "n_samples": 150,
        "sample_rate": 100.0,
        "warnings": [],
    }
    done = store.jobs.succeed(job_id, outcome)
    assert done.status == "succeeded" and done.progress == 1.0
    assert done.library_version == version_used
    [new_id] = done.result["learned_primitives"]
    new = store.primitives.get("a", new_id)
    assert (new.name, new.origin) == ("learned-1", "learned")
    segments = done.result["segments"]
    assert [s["primitive_id"] for s in segments] == [known.id, new_id]
    assert segments[1]["primitive_name"] == "learned-1"
    assert store.libraries.get("a").version == version_used + 1


def test_interrupted_jobs_are_requeued_oldest_first(store: Store) -> None:
    """Running jobs go back to queued; queued ones stay; finished ones are not touched."""
    store.libraries.create("a", 2)
    first, second, third = _job(store), _job(store), _job(store)
    store.jobs.start(first)
    store.jobs.start(third)
    store.jobs.fail(third, {"type": "x", "title": "x", "status": 422, "detail": "x"})
    assert store.jobs.requeue_interrupted() == ([first, second], [])
    assert store.jobs.get(first).status == "queued"


def test_library_with_pending_jobs_cannot_be_deleted(store: Store) -> None:
    """Deleting a library while a job on it is queued is a conflict."""
    store.libraries.create("a", 2)
    _job(store)
    with pytest.raises(ConflictError, match="queued or running"):
        store.libraries.delete("a")


def test_unknown_names_raise_not_found(store: Store) -> None:
    """Looking up what does not exist raises NotFoundError."""
    with pytest.raises(NotFoundError):
        store.libraries.get("nope")
    with pytest.raises(NotFoundError):
        store.jobs.get("nope")


def test_libraries_created_together_are_all_or_none(
    store: Store, make_primitive: Callable[..., Primitive]
) -> None:
    """create_libraries_with writes every library or, when one name is taken, none."""
    items = [("line", "demonstrations", make_primitive(2).to_dict())]
    store.primitives.create_library_with("taken", 2, items)
    with pytest.raises(ConflictError):
        store.primitives.create_libraries_with([("fresh", 2, items), ("taken", 2, items)])
    assert [lib.name for lib in store.libraries.list()] == ["taken"]
    ids = store.primitives.create_libraries_with([("a", 2, items), ("b", 2, [])])
    assert len(ids) == 2 and store.primitives.all("a")[0].name == "line"
