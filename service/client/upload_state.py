"""The local side of ``dmpseg upload``: its state files and its progress line."""

from __future__ import annotations

import json
import os
import threading
from pathlib import Path
from typing import Any, TextIO


class StateBook:
    """One small JSON state file per output folder: file name -> sha256, key, job, status.

    It only saves work (finished files are skipped); the server's idempotency keys are
    what guarantee that a restarted run creates no second job.
    """

    def __init__(self, filename: str) -> None:
        self._filename = filename
        self._lock = threading.Lock()
        self._books: dict[Path, dict[str, Any]] = {}

    def _book(self, folder: Path) -> dict[str, Any]:
        if folder not in self._books:
            path = folder / self._filename
            try:
                book = json.loads(path.read_text())
            except (OSError, ValueError):
                book = {}
            self._books[folder] = book if isinstance(book.get("files"), dict) else {"files": {}}
        return self._books[folder]

    def get(self, folder: Path, name: str) -> dict[str, Any]:
        """What the state file of ``folder`` says about the recording ``name``."""
        with self._lock:
            return dict(self._book(folder)["files"].get(name, {}))

    def put(self, folder: Path, name: str, entry: dict[str, Any]) -> None:
        """Record ``entry`` for ``name`` and save the file atomically."""
        with self._lock:
            book = self._book(folder)
            book["files"][name] = entry
            folder.mkdir(parents=True, exist_ok=True)
            path = folder / self._filename
            tmp = path.with_name(path.name + ".tmp")
            tmp.write_text(json.dumps({"version": 1, **book}, indent=2, sort_keys=True))
            os.replace(tmp, path)


class Progress:
    """Files uploaded and jobs finished, as one updating line on a terminal (else lines)."""

    def __init__(self, total: int, stream: TextIO) -> None:
        self.total, self._stream = total, stream
        self._tty = stream.isatty()
        self._lock = threading.Lock()
        self.files = self.jobs = self.failed = 0

    def uploaded(self) -> None:
        """A file's bytes are on the server."""
        self._update("files")

    def created(self, job_id: str) -> None:
        """A job exists for a file."""
        self._show(f"job {job_id} queued")

    def skipped(self) -> None:
        """A file finished by an earlier run."""
        with self._lock:
            self.files += 1
            self.jobs += 1
        self._show("already done")

    def finished(self, *, ok: bool) -> None:
        """A job ended."""
        with self._lock:
            self.jobs += 1
            self.failed += 0 if ok else 1
        self._show("job finished")

    def _update(self, counter: str) -> None:
        with self._lock:
            setattr(self, counter, getattr(self, counter) + 1)
        self._show("uploaded")

    def _line(self) -> str:
        width = 24
        filled = width * self.jobs // max(1, self.total)
        return (
            f"[{'#' * filled}{'.' * (width - filled)}] files {self.files}/{self.total}"
            f" · jobs {self.jobs}/{self.total} done · {self.failed} failed"
        )

    def _show(self, event: str) -> None:
        with self._lock:
            if self._tty:
                self._stream.write("\r" + self._line())
            else:
                self._stream.write(f"{self._line()}  ({event})\n")
            self._stream.flush()

    def close(self) -> None:
        """End the progress line."""
        if self._tty:
            self._stream.write("\n")
            self._stream.flush()
