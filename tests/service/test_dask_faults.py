"""A lost Dask scheduler, against a real ``dask scheduler`` / ``dask worker`` pair.

The scheduler and its worker are subprocesses on a fixed loopback port, killed with
SIGKILL and started again on the same port: jobs in flight are queued again (not
failed), the service resumes without a restart, every job ends succeeded exactly once,
and ``dmpseg serve`` stops within 10 s with the scheduler gone.
"""

from __future__ import annotations

import asyncio
import os
import re
import signal
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import httpx
import pytest

from service.client.local_server import free_port, serve_command, wait_healthy
from service.jobs.dask_executor import DaskExecutor
from service.jobs.progress import ProgressHub
from tests.service.conftest import build_sequence_csv
from tests.service.test_dask_executor import report_progress
from tests.service.test_e2e_server import ROOT
from tests.service.test_pool import square

DASK = str(Path(sys.executable).with_name("dask"))
#: Longest a dmpseg serve may take to stop (a container's stop grace is 10 s).
STOP_LIMIT_S = 10.0


class Cluster:
    """A ``dask scheduler`` and one ``dask worker`` (two threads) on ``127.0.0.1:port``."""

    def __init__(self, directory: Path) -> None:
        self.directory = directory
        self.port = free_port()
        self.address = f"tcp://127.0.0.1:{self.port}"
        self.scheduler: subprocess.Popen | None = None
        self.worker: subprocess.Popen | None = None

    def _spawn(self, name: str, *args: str) -> subprocess.Popen:
        log = (self.directory / f"{name}.log").open("ab")
        env = {**os.environ, "PYTHONPATH": str(ROOT), "OMP_NUM_THREADS": "1"}
        return subprocess.Popen(
            [DASK, *args], stdout=log, stderr=subprocess.STDOUT, env=env, start_new_session=True
        )

    def start(self) -> None:
        """Start the scheduler, then the worker once the port answers."""
        self.scheduler = self._spawn(
            "scheduler", "scheduler", "--host", "127.0.0.1", "--port", str(self.port)
        )
        deadline = time.monotonic() + 30
        while not _port_open(self.port):
            assert time.monotonic() < deadline, "the scheduler did not start"
            time.sleep(0.1)
        self.worker = self._spawn(
            "worker", "worker", self.address, "--nthreads", "2", "--no-dashboard"
        )

    def kill(self) -> None:
        """SIGKILL the scheduler's and the worker's process groups (a worker's nanny too)."""
        for process in (self.scheduler, self.worker):
            if process is not None and process.poll() is None:
                os.killpg(process.pid, signal.SIGKILL)
                process.wait()
        self.scheduler = self.worker = None


def _port_open(port: int) -> bool:
    import socket

    with socket.socket() as sock:
        sock.settimeout(0.2)
        return sock.connect_ex(("127.0.0.1", port)) == 0


@pytest.fixture
def cluster(tmp_path: Path) -> Iterator[Cluster]:
    c = Cluster(tmp_path)
    c.start()
    yield c
    c.kill()


def _wait(predicate, timeout: float, what: str, poll: float = 0.2):
    deadline = time.monotonic() + timeout
    while True:
        value = predicate()
        if value:
            return value
        assert time.monotonic() < deadline, f"timed out waiting for {what}"
        time.sleep(poll)


def _import_drawing_library(http: httpx.Client) -> None:
    import engine
    from fixtures.drawing import library_demonstrations

    demonstrations, dt = library_demonstrations(0)
    assert http.post("/libraries", json={"name": "draw", "dof": 2}).status_code == 201
    for name in ("line", "semicircle-up", "squiggle-h"):
        trained = engine.train_primitive(demonstrations[name], dt, name=name)
        document = {"name": name, "parameters": trained.to_dict()}
        assert http.post("/libraries/draw/primitives", json=document).status_code == 201


def test_a_killed_and_restarted_scheduler_loses_no_job_and_stopping_takes_seconds(
    cluster: Cluster, tmp_path: Path
) -> None:
    """8 jobs, scheduler and worker SIGKILLed while one runs: /ready is 503 and no job
    fails; both started again on the same port: /ready is 200 again and every job
    succeeds exactly once, without restarting dmpseg serve. Then, with the scheduler
    killed again, dmpseg serve stops within 10 s of SIGTERM."""
    port = free_port()
    env = {
        **os.environ,
        "DMPSEG_EXECUTOR": cluster.address,
        "DMPSEG_SEED_LIBRARIES": "false",
        "PYTHONPATH": str(ROOT),
    }
    log_path = tmp_path / "server.log"
    with log_path.open("wb") as log:
        server = subprocess.Popen(
            serve_command(port, tmp_path / "db.sqlite3", 2, log_level="info"),
            cwd=ROOT,
            env=env,
            stdout=subprocess.DEVNULL,
            stderr=log,
        )
        base = f"http://127.0.0.1:{port}"
        try:
            wait_healthy(base, server)
            with httpx.Client(base_url=base, timeout=30.0) as http:
                _wait(lambda: http.get("/ready").status_code == 200, 60, "the first /ready")
                _import_drawing_library(http)
                jobs = []
                for seed in range(8):
                    recording = build_sequence_csv(("line", "squiggle-h") * 8, seed)
                    response = http.post(
                        "/segmentations",
                        data={"library": "draw", "learn": "false"},
                        files={"file": (f"seq-{seed}.csv", recording)},
                    )
                    assert response.status_code == 202, response.text
                    jobs.append(response.json()["id"])

                def statuses() -> list[str]:
                    return [http.get(f"/segmentations/{j}").json()["status"] for j in jobs]

                _wait(lambda: "running" in statuses(), 30, "a running job", poll=0.05)
                cluster.kill()
                outage = _wait(
                    lambda: (r := http.get("/ready")).status_code == 503 and r, 15, "a 503"
                )
                assert "Dask scheduler" in outage.json()["detail"]
                time.sleep(1.0)
                assert "failed" not in statuses()
                cluster.start()
                _wait(lambda: set(statuses()) == {"succeeded"}, 120, "every job to succeed")
                assert _wait(lambda: http.get("/ready").status_code == 200, 30, "/ready again")
                listed = http.get("/segmentations", params={"limit": 100}).json()
                assert listed["total"] == 8

            cluster.kill()
            time.sleep(0.5)
            stopping = time.monotonic()
            server.terminate()
            server.wait(timeout=30)
            stopped_in = time.monotonic() - stopping
        finally:
            if server.poll() is None:
                server.kill()
                server.wait()
    text = log_path.read_text()
    for job in jobs:
        assert len(re.findall(f"job {job}: succeeded", text)) == 1, job
        assert f"job {job}: failed" not in text
    assert "queued again" in text
    assert stopped_in <= STOP_LIMIT_S, f"dmpseg serve took {stopped_in:.1f} s to stop"


@pytest.mark.anyio
async def test_a_client_that_gave_up_reconnecting_is_replaced_when_the_scheduler_returns(
    cluster: Cluster,
) -> None:
    """With the scheduler gone past the client's reconnect timeout the client closes;
    once the scheduler is back, readiness builds a new client: calls and progress work
    again. Calls made meanwhile raise ExecutorLostError, and shutdown takes seconds."""
    from service.jobs.executor import ExecutorLostError

    executor = await asyncio.to_thread(DaskExecutor, cluster.address, connect_timeout=2.0)
    hub = ProgressHub()
    hub.start(executor.progress_channel())
    try:
        deadline = time.monotonic() + 60
        while (await executor.ready()).workers < 1:
            assert time.monotonic() < deadline
            await asyncio.sleep(0.2)
        assert await executor.run(square, 4) == 16
        cluster.kill()
        deadline = time.monotonic() + 30
        while executor._client.status != "closed":
            assert time.monotonic() < deadline, executor._client.status
            await asyncio.sleep(0.2)
        assert not (await executor.ready()).ready
        with pytest.raises(ExecutorLostError, match="was lost"):
            await executor.run(square, 5)
        cluster.start()
        deadline = time.monotonic() + 60
        while not (await executor.ready()).ready:
            assert time.monotonic() < deadline, "no new client after the scheduler came back"
            await asyncio.sleep(0.3)
        assert await executor.run(square, 6) == 36
        reporter = hub.reporter("job-after")
        assert await executor.run(report_progress, reporter, 0.5) == "reported"
        deadline = time.monotonic() + 15
        while hub.get("job-after") != 0.5:
            assert time.monotonic() < deadline, "progress did not arrive after reconnecting"
            await asyncio.sleep(0.1)
    finally:
        cluster.kill()
        started = time.monotonic()
        hub.stop()
        executor.shutdown()
        assert time.monotonic() - started <= STOP_LIMIT_S
