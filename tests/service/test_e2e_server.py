"""End to end: `dmpseg serve` as a subprocess on a free loopback port, spoken to over HTTP."""

from __future__ import annotations

import os
import subprocess
import time
from collections.abc import Callable, Iterator
from pathlib import Path

import httpx
import numpy as np
import pytest

from service.client.local_server import free_port, serve_command, stop, wait_healthy

ROOT = Path(__file__).resolve().parents[2]
KEY = "e2e-secret-key"


@pytest.fixture(scope="module")
def server(tmp_path_factory: pytest.TempPathFactory) -> Iterator[str]:
    """A running `dmpseg serve` with an API key, a 1 MiB upload cap and two workers."""
    directory = tmp_path_factory.mktemp("e2e")
    db, log_path = directory / "dmpseg.sqlite3", directory / "server.log"
    port = free_port()
    env = {
        **os.environ,
        "DMPSEG_API_KEYS": KEY,
        "DMPSEG_MAX_UPLOAD_MB": "1",
        "DMPSEG_SEED_LIBRARIES": "false",
        "PYTHONPATH": str(ROOT),
    }
    log_file = log_path.open("wb")
    process = subprocess.Popen(
        serve_command(port, db, 2),
        cwd=ROOT,
        env=env,
        stdout=subprocess.DEVNULL,
        stderr=log_file,
    )
    base = f"http://127.0.0.1:{port}"
    try:
        wait_healthy(base, process)
        yield base
    finally:
        stop(process)
        log_file.close()
    assert KEY not in log_path.read_text()


@pytest.fixture
def http(server: str) -> Iterator[httpx.Client]:
    """A client carrying the API key."""
    with httpx.Client(
        base_url=server, headers={"authorization": f"Bearer {KEY}"}, timeout=60.0
    ) as client:
        yield client


def _poll(http: httpx.Client, url: str, timeout: float = 120.0) -> dict:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        body = http.get(url).json()
        if body["status"] in ("succeeded", "failed"):
            return body
        time.sleep(0.2)
    raise TimeoutError(url)


def _arm_positions(n: int, shift: float = 0.0) -> np.ndarray:
    s = np.linspace(0.0, 1.0, n)[:, None]
    smooth = 10 * s**3 - 15 * s**4 + 6 * s**5
    return smooth * np.array([[0.3, -0.2, 0.1]]) + shift


def test_health_is_open_and_everything_else_needs_the_key(server: str) -> None:
    """Over real HTTP: /health answers without a key, /libraries gives 401 problem+json."""
    assert httpx.get(f"{server}/health").json()["status"] == "ok"
    response = httpx.get(f"{server}/libraries")
    assert response.status_code == 401
    assert response.headers["content-type"] == "application/problem+json"
    wrong = httpx.get(f"{server}/libraries", headers={"authorization": "Bearer nope"})
    assert wrong.status_code == 401


def test_csv_and_mcap_uploads_are_inspected(
    http: httpx.Client, make_csv: Callable[..., bytes], make_mcap: Callable[..., bytes]
) -> None:
    """A CSV and an MCAP recording are stored and described by format and streams."""
    csv = http.post("/recordings", files={"file": ("r.csv", make_csv(2, 250))})
    assert csv.status_code == 201, csv.text
    assert csv.json()["format"] == "csv" and csv.json()["streams"][0]["dof"] == 2
    mcap = http.post("/recordings", files={"file": ("r.mcap", make_mcap(_arm_positions(150)))})
    assert mcap.status_code == 201, mcap.text
    body = mcap.json()
    assert body["format"] == "mcap"
    assert body["streams"][0]["dof"] == 3
    assert http.get(f"/recordings/{body['id']}").json() == body


def test_bad_inputs_are_problems_not_500s(http: httpx.Client) -> None:
    """Garbage is 415, an oversized upload 413, unknown ids 404, bad fields 422."""
    garbage = http.post("/recordings", files={"file": ("x.bin", os.urandom(4096))})
    assert garbage.status_code == 415, garbage.text
    big = http.post("/recordings", files={"file": ("big.csv", b"1,2\n" * 300_000)})
    assert big.status_code == 413
    assert big.headers["content-type"] == "application/problem+json"
    assert http.get("/segmentations/unknown").status_code == 404
    assert http.post("/libraries", json={"name": "x", "dof": "two"}).status_code == 422
    assert http.post("/segmentations", data={"library": "x"}).status_code in (404, 422)


def test_train_list_segment_csv_and_mcap(
    http: httpx.Client, drawing_csv: bytes, make_mcap: Callable[..., bytes]
) -> None:
    """Train primitives from MCAP and CSV demonstrations, list them, segment both formats,
    poll until done and read segments that cover each recording."""
    from fixtures.drawing import DT, library_demonstrations

    assert http.post("/libraries", json={"name": "arm-3d", "dof": 3}).status_code == 201
    demos = [
        ("demonstrations", (f"d{i}.mcap", make_mcap(_arm_positions(90 + 10 * i, i * 0.01))))
        for i in range(3)
    ]
    trained = http.post("/libraries/arm-3d/primitives", data={"name": "reach"}, files=demos)
    assert trained.status_code == 201, trained.text

    assert http.post("/libraries", json={"name": "draw", "dof": 2}).status_code == 201
    demonstrations, _ = library_demonstrations(0)
    for name in ("line", "semicircle-up", "squiggle-h"):
        files = []
        for i, demo in enumerate(demonstrations[name][:5]):
            rows = "t,x,y\n" + "".join(
                f"{k * DT:.4f},{x:.6f},{y:.6f}\n" for k, (x, y) in enumerate(demo)
            )
            files.append(("demonstrations", (f"{name}-{i}.csv", rows.encode())))
        response = http.post("/libraries/draw/primitives", data={"name": name}, files=files)
        assert response.status_code == 201, response.text
    listed = http.get("/libraries/draw/primitives").json()
    assert listed["total"] == 3
    assert {p["origin"] for p in listed["items"]} == {"demonstrations"}

    sequence = np.vstack([_arm_positions(120), _arm_positions(120)[::-1][1:]])
    for library, filename, data in (
        ("draw", "seq.csv", drawing_csv),
        ("arm-3d", "seq.mcap", make_mcap(sequence)),
    ):
        accepted = http.post(
            "/segmentations", data={"library": library}, files={"file": (filename, data)}
        )
        assert accepted.status_code == 202, accepted.text
        job = _poll(http, accepted.headers["location"])
        assert job["status"] == "succeeded", job["error"]
        segments = job["result"]["segments"]
        assert segments[0]["start"] == 0
        assert segments[-1]["end"] == job["result"]["n_samples"]
    assert http.get("/segmentations").json()["total"] >= 2
