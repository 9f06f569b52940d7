"""The callbacks outbox: a server SIGKILLed with callbacks pending sends them after restart."""

from __future__ import annotations

import hashlib
import hmac
import json
import threading
import time
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from pathlib import Path
from typing import Any

from tests.service.conftest import build_sequence_csv
from tests.service.live_server import SECRET, http_client, import_drawing_library, wait_job
from tests.service.test_crash_consistency import kill_group, killable_server

CALLBACK_ENV = {"DMPSEG_CALLBACK_SECRET": SECRET, "DMPSEG_CALLBACK_HOSTS": "127.0.0.1"}


class HoldingReceiver:
    """A loopback receiver that holds every request unanswered until ``accept`` is set,
    then answers 204 and keeps the bodies."""

    def __init__(self) -> None:
        self.accept = threading.Event()
        self.deliveries: list[tuple[dict[str, str], bytes]] = []
        self.held = 0
        receiver = self

        class Handler(BaseHTTPRequestHandler):
            def do_POST(self) -> None:  # noqa: N802 (http.server's naming)
                body = self.rfile.read(int(self.headers["content-length"]))
                if not receiver.accept.is_set():
                    receiver.held += 1
                    receiver.accept.wait(timeout=120)
                    return  # the sender was killed meanwhile: no answer
                receiver.deliveries.append((dict(self.headers), body))
                self.send_response(204)
                self.end_headers()

            def log_message(self, *args: Any) -> None:
                pass

        self.server = ThreadingHTTPServer(("127.0.0.1", 0), Handler)
        self.url = f"http://127.0.0.1:{self.server.server_port}/hook?token=t"
        threading.Thread(target=self.server.serve_forever, daemon=True).start()


def _until(predicate, timeout: float = 120.0, what: str = "condition") -> None:
    deadline = time.monotonic() + timeout
    while not predicate():
        if time.monotonic() > deadline:
            raise TimeoutError(what)
        time.sleep(0.1)


def test_ten_pending_callbacks_survive_a_sigkill_and_arrive_signed(tmp_path: Path) -> None:
    """10 jobs end while the receiver holds their callbacks; SIGKILL; after the restart
    all 10 arrive, each body's HMAC verifies, and each job shows its callback delivered."""
    receiver = HoldingReceiver()
    db, log = tmp_path / "db.sqlite3", tmp_path / "server.log"
    try:
        with killable_server(db, log, **CALLBACK_ENV) as (base, process):
            with http_client(base) as http:
                import_drawing_library(http)
                recording = build_sequence_csv(("line",), 51)
                ids = [
                    http.post(
                        "/segmentations",
                        data={"library": "draw", "callback_url": receiver.url},
                        files={"file": ("s.csv", recording)},
                    ).json()["id"]
                    for _ in range(10)
                ]
                jobs = [wait_job(http, job_id) for job_id in ids]
                assert all(job["status"] == "succeeded" for job in jobs)
                _until(lambda: receiver.held >= 8, what="callbacks held")
                pending = [http.get(f"/segmentations/{i}").json()["callback"] for i in ids]
                assert all(c["status"] == "pending" for c in pending)
            kill_group(process)
        assert receiver.deliveries == []
        receiver.accept.set()
        with killable_server(db, log, **CALLBACK_ENV) as (base, _):
            _until(lambda: len({json.loads(b)["id"] for _, b in receiver.deliveries}) == 10)
            with http_client(base) as http:
                _until(
                    lambda: all(
                        http.get(f"/segmentations/{i}").json()["callback"]["status"] == "delivered"
                        for i in ids
                    ),
                    what="delivered",
                )
                attempts = [http.get(f"/segmentations/{i}").json()["callback"] for i in ids]
    finally:
        receiver.accept.set()
        receiver.server.shutdown()
    assert {json.loads(body)["id"] for _, body in receiver.deliveries} == set(ids)
    for headers, body in receiver.deliveries:
        expected = hmac.new(SECRET.encode(), body, hashlib.sha256).hexdigest()
        assert headers["X-Dmpseg-Signature"] == f"sha256={expected}"
        assert json.loads(body)["status"] == "succeeded"
    assert all(c["attempts"] >= 1 for c in attempts)
