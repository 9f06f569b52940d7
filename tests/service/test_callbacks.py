"""callback_url: the finished job is POSTed to a loopback server, signed with the secret."""

from __future__ import annotations

import hashlib
import hmac
import json
import threading
import time
from collections.abc import Callable, Iterator
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from typing import Any

import httpx
import pytest

from service.jobs.callbacks import sign, verify
from service.settings import Settings
from tests.service.conftest import build_sequence_csv
from tests.service.live_server import (
    LIBRARY,
    SECRET,
    http_client,
    import_drawing_library,
    running_server,
    wait_job,
)


class Receiver:
    """A tiny HTTP server on 127.0.0.1 that answers 503 first, then 204, and keeps bodies."""

    def __init__(self) -> None:
        self.deliveries: list[tuple[dict[str, str], bytes]] = []
        self.attempts = 0
        receiver = self

        class Handler(BaseHTTPRequestHandler):
            def do_POST(self) -> None:  # noqa: N802 (http.server's naming)
                body = self.rfile.read(int(self.headers["content-length"]))
                receiver.attempts += 1
                if receiver.attempts == 1:
                    self.send_response(503)
                else:
                    receiver.deliveries.append((dict(self.headers), body))
                    self.send_response(204)
                self.end_headers()

            def log_message(self, *args: Any) -> None:
                pass

        self.server = ThreadingHTTPServer(("127.0.0.1", 0), Handler)
        self.url = f"http://127.0.0.1:{self.server.server_port}/hook?token=t"
        threading.Thread(target=self.server.serve_forever, daemon=True).start()

    def wait(self, timeout: float = 60.0) -> tuple[dict[str, str], bytes]:
        deadline = time.monotonic() + timeout
        while not self.deliveries and time.monotonic() < deadline:
            time.sleep(0.05)
        assert self.deliveries, "no callback arrived"
        return self.deliveries[0]


@pytest.fixture(scope="module")
def http(tmp_path_factory: pytest.TempPathFactory) -> Iterator[httpx.Client]:
    """A client of a fresh server holding the drawing library."""
    with running_server(tmp_path_factory.mktemp("callbacks")) as base, http_client(base) as c:
        import_drawing_library(c)
        yield c


def test_finished_job_is_posted_signed_after_a_retry(http: httpx.Client) -> None:
    """The receiver gets the job resource, its HMAC verifies, and a 503 was retried."""
    receiver = Receiver()
    try:
        accepted = http.post(
            "/segmentations",
            data={"library": LIBRARY, "callback_url": receiver.url},
            files={"file": ("s.csv", build_sequence_csv(("line",), 15))},
        )
        assert accepted.status_code == 202, accepted.text
        headers, body = receiver.wait()
    finally:
        receiver.server.shutdown()
    expected = hmac.new(SECRET.encode(), body, hashlib.sha256).hexdigest()
    assert headers["X-Dmpseg-Signature"] == f"sha256={expected}"
    assert headers["X-Dmpseg-Event"] == "segmentation.succeeded"
    sent = json.loads(body)
    job = wait_job(http, accepted.json()["id"])
    assert sent == {k: v for k, v in job.items() if k != "callback"}
    assert sent["status"] == "succeeded" and sent["result"]["segments"]
    assert receiver.attempts == 2
    job = _wait_delivered(http, job["id"])
    assert job["callback"] == {
        "url": receiver.url.split("?")[0],
        "status": "delivered",
        "attempts": 2,
        "last_error": "HTTP 503",
    }


def _wait_delivered(http: httpx.Client, job_id: str, timeout: float = 30.0) -> dict:
    """The job once its callback is no longer pending."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        job = http.get(f"/segmentations/{job_id}").json()
        if job["callback"]["status"] != "pending":
            return job
        time.sleep(0.1)
    raise TimeoutError(job_id)


def test_callback_url_must_be_http_or_https(http: httpx.Client) -> None:
    """A file: or relative URL is a 422 problem and no job is queued."""
    before = http.get("/segmentations").json()["total"]
    for url in ("file:///etc/passwd", "/relative", "ftp://host/x"):
        response = http.post(
            "/segmentations",
            data={"library": LIBRARY, "callback_url": url},
            files={"file": ("s.csv", build_sequence_csv(("line",), 16))},
        )
        assert response.status_code == 422
        assert response.json()["type"].endswith("/invalid-callback-url")
    assert http.get("/segmentations").json()["total"] == before


@pytest.mark.anyio
async def test_without_a_secret_callbacks_are_refused(
    make_settings: Callable[..., Settings], helpers: Any
) -> None:
    """A server with no DMPSEG_CALLBACK_SECRET refuses callback_url instead of sending unsigned."""
    async with helpers.running_app(make_settings()) as client:
        await client.post("/libraries", json={"name": "a", "dof": 2})
        response = await client.post(
            "/segmentations",
            data={"library": "a", "callback_url": "http://127.0.0.1:9/x"},
            files={"file": ("s.csv", build_sequence_csv(("line",), 17))},
        )
    assert response.status_code == 422
    assert response.json()["type"].endswith("/callbacks-disabled")


def test_signature_verifies_only_the_exact_body() -> None:
    """verify() accepts the signature of the body and rejects a changed body or key."""
    body = b'{"id": "x"}'
    header = sign("k", body)
    assert verify("k", body, header)
    assert not verify("k", body + b" ", header)
    assert not verify("other", body, header)
