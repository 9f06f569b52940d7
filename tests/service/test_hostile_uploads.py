"""Hostile uploads against a real `dmpseg serve` on loopback, where bodies really stream.

Each one must get a 4xx problem within :data:`QUICK_S`, the server's memory (its own and
its worker's peak resident size) must grow by less than :data:`MEMORY_BOUND_MB`, and the
server must keep answering afterwards.
"""

from __future__ import annotations

import io
import select
import socket
import struct
import subprocess
import time
from collections.abc import Iterator
from pathlib import Path
from urllib.parse import urlsplit

import httpx
import numpy as np
import pytest

from service.api.limits import MAX_FORM_PARTS, MAX_TRAINING_FILES
from tests.service.conftest import build_csv, build_mcap
from tests.service.live_server import KEY, http_client, running_server_process

CAP_MB = 32
QUICK_S = 5.0
MEMORY_BOUND_MB = 200
AUTH = f"Bearer {KEY}"


class Server:
    """The running server: its URL, its process and a client carrying the key."""

    def __init__(self, base: str, process: subprocess.Popen) -> None:
        self.base = base
        self.process = process
        self.http = http_client(base)
        parts = urlsplit(base)
        self.address = (parts.hostname or "127.0.0.1", parts.port or 80)

    def peak_rss_mb(self) -> float:
        """Sum of the peak resident size (VmHWM) of the server and its worker processes."""
        return sum(_status_kb(pid, "VmHWM") for pid in _process_tree(self.process.pid)) / 1024


def _process_tree(pid: int) -> list[int]:
    """``pid`` and all its descendants, from /proc."""
    pids, queue = [], [pid]
    while queue:
        current = queue.pop()
        pids.append(current)
        try:
            text = Path(f"/proc/{current}/task/{current}/children").read_text()
        except OSError:
            continue
        queue.extend(int(child) for child in text.split())
    return pids


def _status_kb(pid: int, field: str) -> int:
    """A ``kB`` field of /proc/<pid>/status (0 once the process is gone)."""
    try:
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            if line.startswith(field + ":"):
                return int(line.split()[1])
    except OSError:
        pass
    return 0


@pytest.fixture(scope="module")
def server(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Server]:
    """`dmpseg serve` with a 32 MiB cap and one worker, warmed up by a normal upload."""
    directory = tmp_path_factory.mktemp("hostile")
    env = {"DMPSEG_MAX_UPLOAD_MB": str(CAP_MB)}
    with running_server_process(directory, workers=1, **env) as (base, process):
        running = Server(base, process)
        response = running.http.post("/recordings", files={"file": ("w.csv", build_csv(2, 150))})
        assert response.status_code == 201, response.text
        yield running
        running.http.close()


@pytest.fixture
def watch(server: Server) -> Iterator[None]:
    """After the test: memory within the bound, /health and a real upload still work."""
    before = server.peak_rss_mb()
    yield
    grown = server.peak_rss_mb() - before
    assert grown < MEMORY_BOUND_MB, f"peak resident size grew by {grown:.0f} MB"
    assert httpx.get(f"{server.base}/health", timeout=5.0).status_code == 200
    fresh = build_csv(2, 120 + int(time.monotonic() * 1000) % 500)
    response = server.http.post("/recordings", files={"file": ("ok.csv", fresh)})
    assert response.status_code in (200, 201), response.text


def _problem(response: httpx.Response, status: int, slug: str) -> dict:
    assert response.status_code == status, response.text
    assert response.headers["content-type"] == "application/problem+json"
    body = response.json()
    assert body["type"].endswith(f"/{slug}"), body
    return body


def _raw_exchange(
    address: tuple[str, int], head: bytes, chunks: Iterator[bytes], timeout: float = QUICK_S
) -> tuple[int, bytes, float]:
    """Send ``head`` then ``chunks`` until the server answers; its status, bytes and delay.

    Stops sending as soon as the response starts arriving (as a client honouring an early
    answer would) or the server closes the connection.
    """
    started = time.monotonic()
    with socket.create_connection(address, timeout=timeout) as sock:
        sock.sendall(head)
        for chunk in chunks:
            if select.select([sock], [], [], 0)[0]:
                break
            try:
                sock.sendall(chunk)
            except (BrokenPipeError, ConnectionResetError):
                break
            if time.monotonic() - started > timeout:
                break
        answer = b""
        try:
            while b"\r\n\r\n" not in answer:
                data = sock.recv(65536)
                if not data:
                    break
                answer += data
        except ConnectionResetError:
            pass
    elapsed = time.monotonic() - started
    status = int(answer.split(b" ", 2)[1]) if answer.startswith(b"HTTP/") else 0
    return status, answer, elapsed


def _multipart_head(path: str, **headers: str) -> bytes:
    lines = [f"POST {path} HTTP/1.1", "Host: 127.0.0.1", f"Authorization: {AUTH}"]
    lines.append("Content-Type: multipart/form-data; boundary=zzz")
    lines += [f"{k.replace('_', '-')}: {v}" for k, v in headers.items()]
    return ("\r\n".join(lines) + "\r\n\r\n").encode()


FILE_PART = (
    b'--zzz\r\nContent-Disposition: form-data; name="file"; filename="big.csv"\r\n'
    b"Content-Type: text/csv\r\n\r\n"
)


def test_declared_length_over_the_cap_is_413_before_the_body(server: Server, watch: None) -> None:
    """A Content-Length over the cap answers 413 without the client sending a byte of it."""
    head = _multipart_head("/recordings", Content_Length=str((CAP_MB + 1) * 2**20))
    status, answer, elapsed = _raw_exchange(server.address, head, iter(()))
    assert status == 413, answer
    assert b"application/problem+json" in answer
    assert elapsed < QUICK_S


def test_chunked_body_over_the_cap_is_cut_off_with_413(server: Server, watch: None) -> None:
    """A chunked body (no Content-Length) three times the cap is refused at the cap."""
    block = b"1,2,3\n" * 10_000

    def chunks() -> Iterator[bytes]:
        yield b"%x\r\n%s\r\n" % (len(FILE_PART), FILE_PART)
        for _ in range(3 * CAP_MB * 2**20 // len(block)):
            yield b"%x\r\n%s\r\n" % (len(block), block)
        yield b"0\r\n\r\n"

    head = _multipart_head("/recordings", Transfer_Encoding="chunked")
    status, answer, elapsed = _raw_exchange(server.address, head, chunks(), timeout=30.0)
    assert status == 413, answer[:300]
    assert elapsed < QUICK_S


def _many_fields(n: int) -> bytes:
    parts = [
        b'--zzz\r\nContent-Disposition: form-data; name="f%d"\r\n\r\nx\r\n' % i for i in range(n)
    ]
    return b"".join(parts) + b"--zzz--\r\n"


def _many_files(n: int, name: str) -> bytes:
    part = (
        b'--zzz\r\nContent-Disposition: form-data; name="%s"; filename="d%%d.csv"\r\n'
        b"Content-Type: text/csv\r\n\r\n1,2\r\n" % name.encode()
    )
    return b"".join(part % i for i in range(n)) + b"--zzz--\r\n"


@pytest.mark.parametrize(
    ("path", "body"),
    [
        ("/segmentations", _many_fields(5 * MAX_FORM_PARTS)),
        ("/recordings", _many_files(5 * MAX_FORM_PARTS, "file")),
        ("/libraries/any/primitives", _many_files(5 * MAX_TRAINING_FILES, "demonstrations")),
    ],
    ids=["5000-fields", "5000-files", "1000-demonstrations"],
)
def test_multipart_with_thousands_of_parts_is_a_400_problem(
    server: Server, watch: None, path: str, body: bytes
) -> None:
    """Thousands of parts stop the parser at its limit with a malformed-body problem."""
    if path.startswith("/libraries/"):
        server.http.post("/libraries", json={"name": "any", "dof": 2})
    started = time.monotonic()
    response = server.http.post(
        path, content=body, headers={"content-type": "multipart/form-data; boundary=zzz"}
    )
    assert time.monotonic() - started < QUICK_S
    problem = _problem(response, 400, "malformed-body")
    assert "Too many" in problem["detail"]


@pytest.mark.parametrize(
    "filename", ["../../etc/passwd", "/etc/passwd", "..\\..\\boot.ini", "a/../../b\r\nX: y.csv"]
)
def test_a_path_as_file_name_is_never_used_as_a_path(
    server: Server, watch: None, filename: str, tmp_path: Path
) -> None:
    """A file name that is a path is stored as text; no file appears outside the database."""
    data_dir = Path(server.process.args[server.process.args.index("--db") + 1]).parent
    listing = sorted(p.name for p in data_dir.iterdir())
    passwd = Path("/etc/passwd").read_bytes()
    recording = build_csv(2, 100 + len(filename))
    response = server.http.post("/recordings", files={"file": (filename, recording)})
    assert response.status_code == 201, response.text
    stored = server.http.get(f"/recordings/{response.json()['id']}").json()
    assert stored["size"] == len(recording)
    assert Path("/etc/passwd").read_bytes() == passwd
    assert sorted(p.name for p in data_dir.iterdir()) == listing


def test_a_path_as_demonstration_name_is_only_quoted(server: Server, watch: None) -> None:
    """A training upload named ``../../etc/passwd`` that cannot be read names it in the detail."""
    server.http.post("/libraries", json={"name": "paths", "dof": 2})
    files = [("demonstrations", ("../../etc/passwd", build_csv(3, 150)))]
    response = server.http.post("/libraries/paths/primitives", data={"name": "p"}, files=files)
    problem = _problem(response, 422, "library-mismatch")
    assert "'../../etc/passwd'" in problem["detail"]


def test_a_csv_with_a_million_columns_is_a_quick_422(server: Server, watch: None) -> None:
    """A million columns (14 MB, under the cap) is refused from the line width."""
    row = ",".join(["0"] * 1_000_000)
    data = ("\n".join(f"{k / 100}," + row for k in range(6)) + "\n").encode()
    started = time.monotonic()
    response = server.http.post("/recordings", files={"file": ("wide.csv", data)})
    assert time.monotonic() - started < QUICK_S
    problem = _problem(response, 422, "too-many-columns")
    assert "1000001 cells" in problem["detail"]


def _chunk_claiming(size: int) -> bytes:
    """A small zstd-chunked MCAP whose chunk declares ``size`` bytes uncompressed."""
    from mcap.writer import CompressionType, Writer

    buffer = io.BytesIO()
    writer = Writer(buffer, compression=CompressionType.ZSTD)
    writer.start("", "dmpseg tests")
    schema = writer.register_schema("Hand", "jsonschema", b"{}")
    channel = writer.register_channel("hand", "json", schema)
    for i in range(200):
        writer.add_message(channel, i * 10_000_000, b'{"x": 0, "y": 0, "z": 0}', i * 10_000_000)
    writer.finish()
    data = bytearray(buffer.getvalue())
    at = 8
    while data[at] != 0x06:  # walk the records to the first chunk
        at += 9 + struct.unpack_from("<Q", data, at + 1)[0]
    data[at + 25 : at + 33] = struct.pack("<Q", size)
    return bytes(data)


def _record_claiming(size: int) -> bytes:
    """An MCAP whose first message record declares ``size`` bytes after a valid prefix."""
    valid = build_mcap(np.zeros((20, 3)))
    header_end = 8 + 9 + struct.unpack_from("<Q", valid, 9)[0]
    return valid[:header_end] + bytes([0x05]) + struct.pack("<Q", size) + bytes(256)


@pytest.mark.parametrize(
    ("data", "slug"),
    [(_record_claiming(2**62), "truncated-file"), (_chunk_claiming(2**40), "malformed-file")],
    ids=["record-of-4-EiB", "chunk-of-1-TiB"],
)
def test_mcap_declaring_more_than_memory_is_a_quick_422(
    server: Server, watch: None, data: bytes, slug: str
) -> None:
    """Sizes in MCAP headers are checked before anything of that size is allocated."""
    started = time.monotonic()
    response = server.http.post("/recordings", files={"file": ("bomb.mcap", data)})
    assert time.monotonic() - started < QUICK_S
    _problem(response, 422, slug)
