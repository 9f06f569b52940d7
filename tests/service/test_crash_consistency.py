"""A `dmpseg serve` killed with SIGKILL in the middle of writes loses nothing.

The server runs in a process group of its own and the whole group (API process, worker
processes, progress manager) is killed at once, as when a container or a machine dies,
while segmentation jobs run and another thread creates libraries and imports
primitives. Then the SQLite file must pass ``PRAGMA integrity_check``, every library
change must be whole (a library's version counts exactly the changes whose rows are
there; learned primitives exist exactly for the jobs that succeeded), and a server
started again on the same file must run the interrupted jobs to success.
"""

from __future__ import annotations

import contextlib
import json
import os
import signal
import sqlite3
import subprocess
import threading
import time
from collections.abc import Iterator
from pathlib import Path

import httpx

from service.client.local_server import free_port, serve_command, wait_healthy
from tests.service.conftest import build_sequence_csv
from tests.service.live_server import KEY, http_client, import_drawing_library, wait_job
from tests.service.test_e2e_server import ROOT

#: Most libraries the writer thread creates before it stops on its own.
MAX_WRITES = 300


@contextlib.contextmanager
def killable_server(
    db: Path, log: Path, *, workers: int = 2, **env: str
) -> Iterator[tuple[str, subprocess.Popen]]:
    """`dmpseg serve` on ``db`` in a new session; the caller may SIGKILL its group."""
    port = free_port()
    environment = {
        **os.environ,
        "DMPSEG_API_KEYS": KEY,
        "DMPSEG_SEED_LIBRARIES": "false",
        "PYTHONPATH": str(ROOT),
        **env,
    }
    command = serve_command(port, db, workers)
    with log.open("ab") as log_file:
        process = subprocess.Popen(
            command, cwd=ROOT, env=environment, stderr=log_file, start_new_session=True
        )
        try:
            base = f"http://127.0.0.1:{port}"
            wait_healthy(base, process)
            yield base, process
        finally:
            kill_group(process)


def kill_group(process: subprocess.Popen) -> None:
    """SIGKILL the server's process group (it leads its own session) and reap it."""
    with contextlib.suppress(ProcessLookupError):
        os.killpg(process.pid, signal.SIGKILL)
    process.wait(timeout=30)


def _primitive_document(http: httpx.Client) -> dict:
    """An exported primitive of the drawing library, to import again and again."""
    first = http.get("/libraries/draw/primitives").json()["items"][0]["id"]
    exported = http.get(f"/libraries/draw/primitives/{first}").json()
    return {"name": "copy", "parameters": exported["parameters"]}


def _write_libraries(base: str, document: dict, stop: threading.Event, written: list[int]) -> None:
    """Create libraries and import a primitive into each until the server dies.

    ``written`` gets one entry per library created and filled."""
    with http_client(base) as http:
        for i in range(MAX_WRITES):
            if stop.is_set():
                return
            try:
                http.post("/libraries", json={"name": f"lib-{i}", "dof": 2})
                http.post(f"/libraries/lib-{i}/primitives", json=document)
            except httpx.TransportError:
                return
            written.append(i)


def _wait_for_writes(written: list[int], n: int, timeout: float = 60.0) -> None:
    deadline = time.monotonic() + timeout
    while len(written) < n:
        if time.monotonic() > deadline:
            raise TimeoutError(f"fewer than {n} library writes")
        time.sleep(0.01)


def _wait_for_running(http: httpx.Client, timeout: float = 60.0) -> None:
    deadline = time.monotonic() + timeout
    while http.get("/segmentations", params={"status": "running"}).json()["total"] == 0:
        if time.monotonic() > deadline:
            raise TimeoutError("no job started running")
        time.sleep(0.05)


def _check_file(db: Path) -> dict[str, str]:
    """Integrity and whole changes in the file; returns job id -> status."""
    conn = sqlite3.connect(db)
    conn.row_factory = sqlite3.Row
    try:
        assert conn.execute("PRAGMA integrity_check").fetchone()[0] == "ok"
        assert conn.execute("PRAGMA foreign_key_check").fetchall() == []
        jobs = conn.execute("SELECT id, status, library_name, result FROM jobs").fetchall()
        learned_by_jobs = sorted(
            pid
            for job in jobs
            if job["status"] == "succeeded"
            for pid in json.loads(job["result"])["learned_primitives"]
        )
        learned_rows = conn.execute(
            "SELECT id FROM primitives WHERE origin = 'learned' ORDER BY id"
        ).fetchall()
        assert learned_by_jobs == [row["id"] for row in learned_rows]
        for library in conn.execute("SELECT id, name, version FROM libraries").fetchall():
            count = conn.execute(
                "SELECT COUNT(*) FROM primitives WHERE library_id = ?", (library["id"],)
            ).fetchone()[0]
            if library["name"].startswith("lib-"):  # created empty, then one import
                assert library["version"] == 1 + count, dict(library)
            if library["name"] == "learn":  # created empty, one version per learning job
                learning_jobs = sum(
                    1
                    for job in jobs
                    if job["library_name"] == "learn"
                    and job["status"] == "succeeded"
                    and json.loads(job["result"])["learned_primitives"]
                )
                assert library["version"] == 1 + learning_jobs
        return {job["id"]: job["status"] for job in jobs}
    finally:
        conn.close()


def test_sigkill_mid_writes_keeps_the_file_whole_and_reruns_the_jobs(tmp_path: Path) -> None:
    """SIGKILL during jobs and library writes: integrity ok, no half-written change, and
    the jobs queued or running at the kill succeed after a restart."""
    db, log = tmp_path / "db.sqlite3", tmp_path / "server.log"
    with killable_server(db, log) as (base, process), http_client(base) as http:
        import_drawing_library(http)
        assert http.post("/libraries", json={"name": "learn", "dof": 2}).status_code == 201
        document = _primitive_document(http)
        jobs = []
        # Long recordings (48 segments each) and five times as many jobs as workers, and
        # the kill as soon as a few library writes have landed (not after a fixed time),
        # so that some job is still queued or running when it comes, however fast the
        # engine is.
        for seed, library, learn in (
            (5, "learn", "true"),
            (6, "draw", "false"),
            (7, "draw", "true"),
            (8, "draw", "false"),
            (9, "learn", "true"),
            (10, "draw", "false"),
            (11, "draw", "true"),
            (12, "learn", "true"),
            (13, "draw", "false"),
            (14, "draw", "true"),
        ):
            recording = build_sequence_csv(("line", "squiggle-h") * 24, seed)
            response = http.post(
                "/segmentations",
                data={"library": library, "learn": learn},
                files={"file": (f"seq-{seed}.csv", recording)},
            )
            assert response.status_code == 202, response.text
            jobs.append(response.json()["id"])
        stop = threading.Event()
        written: list[int] = []
        writer = threading.Thread(target=_write_libraries, args=(base, document, stop, written))
        writer.start()
        _wait_for_running(http)
        _wait_for_writes(written, 3)
        kill_group(process)
        stop.set()
        writer.join(timeout=30)
    before = _check_file(db)
    interrupted = [job for job in jobs if before[job] in ("queued", "running")]
    assert interrupted, "the kill came after every job had ended"
    with killable_server(db, log) as (base, _), http_client(base) as http:
        finished = {job: wait_job(http, job, timeout=180.0) for job in jobs}
        assert http.get("/ready").status_code == 200
    assert {job: body["status"] for job, body in finished.items()} == dict.fromkeys(
        jobs, "succeeded"
    ), {job: body["error"] for job, body in finished.items()}
    after = _check_file(db)
    assert all(after[job] == "succeeded" for job in jobs)
