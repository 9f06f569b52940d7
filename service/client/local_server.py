"""`dmpseg serve` as a subprocess on a free loopback port, for tests and benchmarks.

The pieces every caller needs — a free port, the command line, waiting until
``GET /health`` answers, and stopping — so that each caller only chooses its
environment, its logs and how it ends the process.
"""

from __future__ import annotations

import socket
import subprocess
import sys
import time
from pathlib import Path

import httpx


def free_port() -> int:
    """A TCP port on 127.0.0.1 that nothing listens on at the moment."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as sock:
        sock.bind(("127.0.0.1", 0))
        return int(sock.getsockname()[1])


def serve_command(port: int, db: Path, workers: int, *, log_level: str = "warning") -> list[str]:
    """The argv of `dmpseg serve` on ``127.0.0.1:port`` with the SQLite file ``db``."""
    return [
        sys.executable,
        "-m",
        "service.cli",
        "serve",
        "--host",
        "127.0.0.1",
        "--port",
        str(port),
        "--db",
        str(db),
        "--workers",
        str(workers),
        "--log-level",
        log_level,
    ]


def wait_healthy(
    base: str, process: subprocess.Popen, *, timeout: float = 60.0, poll: float = 0.2
) -> None:
    """Return once ``GET {base}/health`` answers 200.

    Raises
    ------
    RuntimeError
        The process exited first.
    TimeoutError
        It did not answer within ``timeout`` seconds.
    """
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if process.poll() is not None:
            raise RuntimeError(f"dmpseg serve exited with {process.returncode}")
        try:
            if httpx.get(f"{base}/health", timeout=1.0).status_code == 200:
                return
        except httpx.TransportError:
            pass
        time.sleep(poll)
    raise TimeoutError("dmpseg serve did not become healthy")


def stop(process: subprocess.Popen, *, timeout: float = 20.0) -> None:
    """Ask the server to stop (SIGTERM); kill it if it has not within ``timeout`` s."""
    process.terminate()
    try:
        process.wait(timeout=timeout)
    except subprocess.TimeoutExpired:
        process.kill()
        process.wait()
