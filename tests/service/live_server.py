"""A real `dmpseg serve` subprocess for the upload, idempotency, results and callback tests.

Reuses the port and health helpers of ``test_e2e_server``; adds a trained drawing library
and a folder of small, distinct fixture recordings (CSV and MCAP).
"""

from __future__ import annotations

import contextlib
import os
import subprocess
import time
from collections.abc import Iterator
from pathlib import Path

import httpx
import numpy as np

from service.client.local_server import free_port, serve_command, stop, wait_healthy
from tests.service.conftest import build_mcap, build_sequence_csv
from tests.service.test_e2e_server import ROOT

KEY = "upload-test-key"
SECRET = "callback-test-secret"
LIBRARY = "draw"


@contextlib.contextmanager
def running_server(directory: Path, **env: str) -> Iterator[str]:
    """`dmpseg serve` on a free loopback port with an API key and a callback secret."""
    with running_server_process(directory, **env) as (base, _):
        yield base


@contextlib.contextmanager
def running_server_process(
    directory: Path, *, workers: int = 2, **env: str
) -> Iterator[tuple[str, subprocess.Popen]]:
    """Like :func:`running_server`, also yielding the process (to watch its memory)."""
    port = free_port()
    environment = {
        **os.environ,
        "DMPSEG_API_KEYS": KEY,
        "DMPSEG_CALLBACK_SECRET": SECRET,
        "DMPSEG_CALLBACK_HOSTS": "127.0.0.1",  # the test receivers listen on loopback
        "DMPSEG_SEED_LIBRARIES": "false",
        "PYTHONPATH": str(ROOT),
        **env,
    }
    command = serve_command(port, directory / "db.sqlite3", workers)
    with (directory / "server.log").open("wb") as log:
        process = subprocess.Popen(command, cwd=ROOT, env=environment, stderr=log)
        base = f"http://127.0.0.1:{port}"
        try:
            wait_healthy(base, process)
            yield base, process
        finally:
            stop(process)


def http_client(base: str) -> httpx.Client:
    """A client carrying the API key."""
    return httpx.Client(base_url=base, headers={"authorization": f"Bearer {KEY}"}, timeout=60.0)


def import_drawing_library(http: httpx.Client, name: str = LIBRARY) -> None:
    """Create a 2-DOF library of three primitives trained from the drawing fixture."""
    import engine
    from fixtures.drawing import library_demonstrations

    demonstrations, dt = library_demonstrations(0)
    assert http.post("/libraries", json={"name": name, "dof": 2}).status_code == 201
    for primitive in ("line", "semicircle-up", "squiggle-h"):
        trained = engine.train_primitive(demonstrations[primitive], dt, name=primitive)
        document = {"name": primitive, "parameters": trained.to_dict()}
        response = http.post(f"/libraries/{name}/primitives", json=document)
        assert response.status_code == 201, response.text


def sequence_positions(seed: int, names: tuple[str, ...]) -> np.ndarray:
    """The positions of a drawing sequence (as in ``build_sequence_csv``)."""
    rows = build_sequence_csv(names, seed).decode().splitlines()[1:]
    return np.array([[float(v) for v in row.split(",")[1:]] for row in rows])


def drawing_mcap(seed: int = 3, names: tuple[str, ...] = ("line", "squiggle-h")) -> bytes:
    """A 2-DOF drawing sequence as an MCAP of JSON ``{"x", "y"}`` messages at 100 Hz."""
    return build_mcap(sequence_positions(seed, names))


def write_recordings(folder: Path) -> list[Path]:
    """Four distinct small recordings, one in a subfolder: three CSV and one MCAP."""
    (folder / "day2").mkdir(parents=True)
    files = {
        folder / "trial-1.csv": build_sequence_csv(("line", "semicircle-up"), 1),
        folder / "trial-2.csv": build_sequence_csv(("squiggle-h", "line"), 2),
        folder / "day2" / "trial-3.csv": build_sequence_csv(("semicircle-up", "line"), 4),
        folder / "day2" / "trial-4.mcap": drawing_mcap(),
    }
    for path, data in files.items():
        path.write_bytes(data)
    return sorted(files)


def wait_job(http: httpx.Client, job_id: str, timeout: float = 120.0) -> dict:
    """Poll a job until it succeeded or failed."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        job = http.get(f"/segmentations/{job_id}").json()
        if job["status"] in ("succeeded", "failed"):
            return job
        time.sleep(0.1)
    raise TimeoutError(job_id)
