"""A job that kills its worker every time fails after 3 attempts; the others run on.

The poison is a test hook (``tests/service/poison/sitecustomize.py``), put on
``PYTHONPATH`` only here: the worker given one chosen recording dies with ``os._exit``
(or first SIGKILLs the server), as an out-of-memory kill or a segfault would end it.
"""

from __future__ import annotations

import asyncio
import hashlib
import os
import signal
import subprocess
import time
from pathlib import Path

import pytest

from service.client.local_server import free_port, serve_command
from tests.service.conftest import build_sequence_csv
from tests.service.live_server import http_client, import_drawing_library, wait_job
from tests.service.test_crash_consistency import killable_server
from tests.service.test_e2e_server import ROOT

pytestmark = pytest.mark.anyio

HOOK = Path(__file__).parent / "poison"


def poison_env(poison: bytes, log: Path) -> dict[str, str]:
    """The environment that makes ``poison`` kill its worker."""
    return {
        "PYTHONPATH": f"{HOOK}{os.pathsep}{ROOT}",
        "DMPSEG_TEST_POISON_SHA256": hashlib.sha256(poison).hexdigest(),
        "DMPSEG_TEST_POISON_LOG": str(log),
    }


def deaths(log: Path) -> int:
    return len(log.read_text().splitlines()) if log.exists() else 0


async def test_poison_job_fails_after_three_worker_deaths_and_is_not_run_again(
    make_settings, helpers, monkeypatch, tmp_path
) -> None:
    """Three deaths, then worker-crashed with attempts 3; the jobs beside it succeed; a
    restart on the same database does not queue it again."""
    poison, log = build_sequence_csv(("line",), 41), tmp_path / "deaths.log"
    for key, value in poison_env(poison, log).items():
        monkeypatch.setenv(key, value)
    settings = make_settings(workers=1)
    async with helpers.running_app(settings) as client:
        await helpers.import_trained_drawing_library(client)
        bad = await client.post(
            "/segmentations", data={"library": "draw"}, files={"file": ("p.csv", poison)}
        )
        good = [
            await client.post(
                "/segmentations",
                data={"library": "draw"},
                files={"file": (f"g{seed}.csv", build_sequence_csv(("line",), seed))},
            )
            for seed in (42, 43)
        ]
        job = await helpers.wait_for_job(client, bad.headers["location"], timeout=120)
        assert job["status"] == "failed" and job["error"]["type"].endswith("/worker-crashed")
        assert job["attempts"] == 3 and job["error"]["attempts"] == 3
        assert deaths(log) == 3
        for accepted in good:
            done = await helpers.wait_for_job(client, accepted.headers["location"])
            assert done["status"] == "succeeded", done["error"]
    async with helpers.running_app(settings) as client:
        await asyncio.sleep(1.0)
        again = (await client.get(bad.headers["location"])).json()
        assert again["status"] == "failed" and again["attempts"] == 3
    assert deaths(log) == 3


def test_a_job_that_kills_the_server_fails_at_the_fourth_start(tmp_path: Path) -> None:
    """The server SIGKILLed by the job three times: at the next start the job fails as
    worker-crashed instead of running again, and the server segments another job."""
    poison, log = build_sequence_csv(("line",), 44), tmp_path / "deaths.log"
    env = {**poison_env(poison, log), "DMPSEG_TEST_POISON_KILLS_SERVER": "1"}
    db = tmp_path / "db.sqlite3"
    with killable_server(db, tmp_path / "server.log", workers=1, **env) as (base, process):
        with http_client(base) as http:
            import_drawing_library(http)
            accepted = http.post(
                "/segmentations", data={"library": "draw"}, files={"file": ("p.csv", poison)}
            )
            job_id = accepted.json()["id"]
        process.wait(timeout=120)  # the job's worker kills the server
        assert process.returncode == -signal.SIGKILL
    for _ in range(2):  # started again, it runs the job at once and is killed again
        environment = {**os.environ, "DMPSEG_SEED_LIBRARIES": "false", **env}
        command = serve_command(free_port(), db, 1)
        with (tmp_path / "server.log").open("ab") as stderr:
            again = subprocess.Popen(command, cwd=ROOT, env=environment, stderr=stderr)
            assert again.wait(timeout=120) == -signal.SIGKILL
    assert deaths(log) == 3
    with killable_server(db, tmp_path / "server.log", workers=1, **env) as (base, _):
        with http_client(base) as http:
            job = http.get(f"/segmentations/{job_id}").json()
            assert job["status"] == "failed" and job["error"]["type"].endswith("/worker-crashed")
            assert job["attempts"] == 3
            other = http.post(
                "/segmentations",
                data={"library": "draw"},
                files={"file": ("g.csv", build_sequence_csv(("line",), 45))},
            )
            assert wait_job(http, other.json()["id"])["status"] == "succeeded"
        time.sleep(0.5)
    assert deaths(log) == 3
