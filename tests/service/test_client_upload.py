"""`dmpseg upload` and service.client against a real server: resume, no duplicates, retries."""

from __future__ import annotations

import hashlib
import json
import os
import signal
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import httpx
import pytest

from service.client import ApiError, Client
from tests.service.conftest import build_sequence_csv
from tests.service.live_server import (
    KEY,
    LIBRARY,
    http_client,
    import_drawing_library,
    running_server,
    write_recordings,
)
from tests.service.test_e2e_server import ROOT


@pytest.fixture(scope="module")
def server(tmp_path_factory: pytest.TempPathFactory) -> Iterator[str]:
    """A fresh server holding the drawing library."""
    with running_server(tmp_path_factory.mktemp("upload")) as base:
        with http_client(base) as http:
            import_drawing_library(http)
        yield base


def _command(server: str, *args: str) -> list[str]:
    return [
        sys.executable,
        "-m",
        "service.cli",
        "upload",
        *args,
        "--server",
        server,
        "--library",
        LIBRARY,
        "--api-key",
        KEY,
    ]


def _env() -> dict[str, str]:
    return {**os.environ, "PYTHONPATH": str(ROOT)}


def _jobs(server: str) -> list[dict]:
    with http_client(server) as http:
        return http.get("/segmentations", params={"limit": 500}).json()["items"]


def _sha_of_recording(server: str, recording_id: str) -> str:
    with http_client(server) as http:
        return http.get(f"/recordings/{recording_id}").json()["sha256"]


def test_killed_upload_resumes_with_exactly_one_job_per_recording(
    server: str, tmp_path: Path
) -> None:
    """Kill the client after its first job, run it again: one job and one result per file."""
    files = write_recordings(tmp_path / "session")
    before = len(_jobs(server))
    first = subprocess.Popen(
        _command(server, str(tmp_path / "session"), "--concurrency", "1"),
        cwd=ROOT,
        env=_env(),
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    deadline = time.monotonic() + 60
    while len(_jobs(server)) == before and time.monotonic() < deadline:
        time.sleep(0.05)
    first.send_signal(signal.SIGKILL)
    first.wait()
    created_by_first = len(_jobs(server)) - before
    assert 1 <= created_by_first < len(files)

    again = subprocess.run(
        _command(server, str(tmp_path / "session"), "--concurrency", "2"),
        cwd=ROOT,
        env=_env(),
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert again.returncode == 0, again.stdout + again.stderr
    assert f"{len(files)} succeeded, 0 failed" in again.stdout

    jobs_after = _jobs(server)
    assert len(jobs_after) - before == len(files)
    jobs = jobs_after[: len(files)]  # newest first: the ones this test made
    by_sha = {_sha_of_recording(server, j["recording"]): j for j in jobs}
    assert len(by_sha) == len(files)
    for path in files:
        job = by_sha[hashlib.sha256(path.read_bytes()).hexdigest()]
        written = json.loads(path.with_suffix(".dmpseg.json").read_text())
        assert written["id"] == job["id"] and written["status"] == "succeeded"
        rows = path.with_suffix(".segments.csv").read_text().splitlines()
        assert rows[0].startswith("start,end,t_start,t_end") and len(rows) >= 2
    outputs = sorted(p.name for p in (tmp_path / "session").rglob("*.dmpseg.json"))
    assert len(outputs) == len(files)

    third = subprocess.run(
        _command(server, str(tmp_path / "session")),
        cwd=ROOT,
        env=_env(),
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert third.returncode == 0 and third.stdout.count("already done") == len(files)
    assert len(_jobs(server)) - before == len(files)


def test_results_go_to_out_and_failures_are_summarised(server: str, tmp_path: Path) -> None:
    """With --out results keep the folder layout; an unreadable file fails with its problem."""
    (tmp_path / "in" / "sub").mkdir(parents=True)
    good = tmp_path / "in" / "sub" / "good.csv"
    good.write_bytes(build_sequence_csv(("line",), 21))
    (tmp_path / "in" / "junk.csv").write_bytes(bytes(range(256)) * 8)
    done = subprocess.run(
        _command(server, str(tmp_path / "in"), "--out", str(tmp_path / "out")),
        cwd=ROOT,
        env=_env(),
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert done.returncode == 1
    assert "1 succeeded, 1 failed" in done.stdout
    failed = next(line for line in done.stdout.splitlines() if line.startswith("FAILED"))
    assert "junk.csv" in failed and "Encoding: binary content" in failed
    assert (tmp_path / "out" / "sub" / "good.segments.csv").is_file()
    assert (tmp_path / "out" / "sub" / "good.dmpseg.json").is_file()
    assert not (tmp_path / "in" / "sub" / "good.segments.csv").exists()


def test_python_client_segments_a_file_once_and_never_reuploads(
    server: str, tmp_path: Path
) -> None:
    """The README example works; a second segment() sends no bytes and makes no job."""
    path = tmp_path / "trial.csv"
    path.write_bytes(build_sequence_csv(("semicircle-up",), 22))
    sent: list[str] = []

    class Counting(httpx.HTTPTransport):
        def handle_request(self, request: httpx.Request) -> httpx.Response:
            sent.append(f"{request.method} {request.url.path}")
            return super().handle_request(request)

    with Client(server, api_key=KEY, transport=Counting()) as dmpseg:
        job = dmpseg.wait(dmpseg.segment(path, library=LIBRARY)["id"])
        assert job["status"] == "succeeded"
        assert dmpseg.segments_csv(job["id"]).startswith("start,end")
        assert sent.count("POST /recordings") == 1
        again = dmpseg.segment(path, library=LIBRARY)
    assert again["id"] == job["id"]
    assert sent.count("POST /recordings") == 1
    with pytest.raises(ApiError) as refused, Client(server, api_key=KEY) as dmpseg:
        dmpseg.segment(path, library="no-such-library")
    assert refused.value.status == 404 and "no-such-library" in refused.value.detail


def test_client_retries_429_and_5xx_then_gives_up_with_the_problem() -> None:
    """Transient answers are retried with backoff; a lasting 503 ends as an ApiError."""
    answers = iter([503, 429, 200])
    calls: list[int] = []

    def flaky(request: httpx.Request) -> httpx.Response:
        status = next(answers)
        calls.append(status)
        return httpx.Response(status, json={"status": "ok", "version": "x"})

    with Client("http://test", transport=httpx.MockTransport(flaky), backoff=0.01) as client:
        assert client.health()["status"] == "ok"
    assert calls == [503, 429, 200]

    def down(request: httpx.Request) -> httpx.Response:
        problem = {"title": "Engine unavailable", "detail": "not ready", "status": 503}
        return httpx.Response(503, json=problem)

    transport = httpx.MockTransport(down)
    client = Client("http://test", transport=transport, retries=2, backoff=0.01)
    with client, pytest.raises(ApiError) as error:
        client.health()
    assert (error.value.status, error.value.title) == (503, "Engine unavailable")


def test_client_retries_connection_errors_then_reports_them() -> None:
    """A refused connection is retried a bounded number of times, then raised as an ApiError."""
    attempts: list[int] = []

    def refused(request: httpx.Request) -> httpx.Response:
        attempts.append(1)
        raise httpx.ConnectError("refused", request=request)

    transport = httpx.MockTransport(refused)
    client = Client("http://test", transport=transport, retries=3, backoff=0.01)
    with client, pytest.raises(ApiError) as error:
        client.health()
    assert len(attempts) == 4 and error.value.title == "Connection failed"


def test_upload_flags_split_the_gap_and_set_the_window(server: str, tmp_path: Path) -> None:
    """--split --max-gap --time-range --max-duration reach the job: two parts, the window kept."""
    from tests.service.test_reader_fields import gapped_csv

    folder = tmp_path / "gaps"
    folder.mkdir()
    (folder / "gap.csv").write_bytes(gapped_csv(1.0))
    flags = ["--split", "--max-gap", "0.5", "--time-range", "0,60", "--max-duration", "2.5"]
    done = subprocess.run(
        _command(server, str(folder), *flags), cwd=ROOT, env=_env(), capture_output=True
    )
    assert done.returncode == 0, done.stderr.decode()
    job = json.loads((folder / "gap.dmpseg.json").read_text())
    assert len(job["result"]["parts"]) == 2 and len(job["result"]["gaps"]) == 1
    lengths = [s["t_end"] - s["t_start"] for s in job["result"]["segments"]]
    assert max(lengths) <= 2.5 * 1.2


def test_upload_min_confidence_reaches_the_job_and_a_bad_one_is_reported(
    server: str, tmp_path: Path
) -> None:
    """--min-confidence 1 marks the segments below certainty uncertain in the written job
    and the uncertain column of the CSV; 1.5 fails the file with the problem naming it."""
    folder = tmp_path / "sure"
    folder.mkdir()
    (folder / "seq.csv").write_bytes(build_sequence_csv(("line", "squiggle-h"), 12))
    done = subprocess.run(
        _command(server, str(folder), "--min-confidence", "1"),
        cwd=ROOT,
        env=_env(),
        capture_output=True,
    )
    assert done.returncode == 0, done.stderr.decode()
    segments = json.loads((folder / "seq.dmpseg.json").read_text())["result"]["segments"]
    assert [s["uncertain"] for s in segments] == [s["confidence"] < 1 for s in segments]
    rows = (folder / "seq.segments.csv").read_text().splitlines()
    column = rows[0].split(",").index("uncertain")
    assert [r.split(",")[column] for r in rows[1:]] == [
        "true" if s["uncertain"] else "false" for s in segments
    ]
    bad = subprocess.run(
        _command(server, str(folder), "--min-confidence", "1.5"),
        cwd=ROOT,
        env=_env(),
        capture_output=True,
    )
    assert bad.returncode == 1
    assert "min_confidence" in bad.stdout.decode()
