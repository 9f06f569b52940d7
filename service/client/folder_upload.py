"""``dmpseg upload``: send files and folders to a server, wait, file the results beside them.

Resumable and never duplicating: each file's ``Idempotency-Key`` is derived from its
SHA-256, the library and the options, so a restarted run gets the jobs the first run
created; bytes the server already has are not sent again (looked up by SHA-256); a small
state file ``.dmpseg-upload.json`` in each output folder remembers finished files.
"""

from __future__ import annotations

import argparse
import json
import os
import queue
import sys
import threading
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from service.client.api_client import (
    READER_FIELDS,
    ApiError,
    Client,
    file_sha256,
    idempotency_key,
    segment_options,
)
from service.client.upload_state import Progress, StateBook

DEFAULT_PATTERNS = ("*.csv", "*.mcap")
STATE_FILE = ".dmpseg-upload.json"
OUTPUT_SUFFIXES = (".dmpseg.json", ".segments.csv", ".plot.png", ".annotated.mcap", ".tmp")


@dataclass(frozen=True)
class Item:
    """One recording and where its results go: ``out_dir / (stem + suffix)``."""

    path: Path
    out_dir: Path
    stem: str

    def output(self, suffix: str) -> Path:
        return self.out_dir / f"{self.stem}{suffix}"


@dataclass
class Outcome:
    """What happened to one recording."""

    item: Item
    ok: bool
    job_id: str | None = None
    n_segments: int = 0
    note: str = ""
    title: str = ""
    detail: str = ""


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The arguments of ``dmpseg upload``."""
    parser.add_argument("paths", type=Path, nargs="+", help="recordings and folders")
    parser.add_argument(
        "--server", default=os.environ.get("DMPSEG_SERVER", "http://127.0.0.1:8000")
    )
    parser.add_argument("--library", required=True)
    parser.add_argument("--api-key", default=os.environ.get("DMPSEG_API_KEY"))
    parser.add_argument("--method", choices=["dmp", "dtw"], default="dmp")
    parser.add_argument("--search", choices=["greedy", "global"], default="global")
    parser.add_argument("--no-learn", action="store_true", help="do not learn new primitives")
    parser.add_argument("--threshold", type=float)
    parser.add_argument("--out", type=Path, help="write results here (default: beside each file)")
    parser.add_argument(
        "--pattern", action="append", help="file pattern in folders (default: *.csv and *.mcap)"
    )
    parser.add_argument("--concurrency", type=int, default=4, help="files in flight (default 4)")
    parser.add_argument("--topic", help="MCAP topic to read")
    parser.add_argument("--body", help="rigid body or marker to read")
    parser.add_argument("--columns", help="CSV position columns, comma-separated")
    parser.add_argument("--rate", type=float, help="resample to this rate (Hz)")
    add_window_arguments(parser)


def add_window_arguments(parser: argparse.ArgumentParser) -> None:
    """The gap, time range, segment window and confidence flags of ``dmpseg upload``."""
    parser.add_argument("--max-gap", type=float, help="seconds: longer gaps refused or split")
    parser.add_argument("--split", action="store_true", help="split at gaps longer than --max-gap")
    parser.add_argument("--time-range", help="seconds from the first sample: START,END")
    parser.add_argument("--min-duration", type=float, help="shortest piece, seconds")
    parser.add_argument("--max-duration", type=float, help="longest piece, seconds")
    parser.add_argument(
        "--min-confidence", type=float, help="mark segments less sure than this (0-1) uncertain"
    )


def collect(paths: list[Path], patterns: tuple[str, ...]) -> list[tuple[Path, Path | None]]:
    """``(file, root folder or None)`` for the files named and those in folders, by pattern."""
    found: dict[Path, Path | None] = {}
    for path in paths:
        if path.is_dir():
            for pattern in patterns:
                for file in sorted(path.rglob(pattern)):
                    if file.is_file() and not _is_output(file):
                        found.setdefault(file.resolve(), path.resolve())
        elif path.is_file():
            found.setdefault(path.resolve(), None)
        else:
            raise FileNotFoundError(f"no such file or folder: {path}")
    return sorted(found.items())


def _is_output(file: Path) -> bool:
    return file.name == STATE_FILE or file.name.endswith(OUTPUT_SUFFIXES)


def plan(files: list[tuple[Path, Path | None]], out: Path | None) -> list[Item]:
    """Where each file's results go; a shared stem falls back to the full file name."""
    targets = []
    for file, root in files:
        if out is None:
            out_dir = file.parent
        elif root is None:
            out_dir = out.resolve()
        else:
            out_dir = out.resolve() / file.parent.relative_to(root)
        targets.append((file, out_dir))
    stems: dict[tuple[Path, str], int] = {}
    for file, out_dir in targets:
        stems[(out_dir, file.stem)] = stems.get((out_dir, file.stem), 0) + 1
    return [
        Item(file, out_dir, file.stem if stems[(out_dir, file.stem)] == 1 else file.name)
        for file, out_dir in targets
    ]


def _options(args: argparse.Namespace) -> dict[str, Any]:
    """The segmentation and reader options the command line chose."""
    return segment_options(
        method=args.method,
        search=args.search,
        learn=False if args.no_learn else None,
        threshold=args.threshold,
        topic=args.topic,
        body=args.body,
        columns=args.columns,
        rate=args.rate,
        max_gap=args.max_gap,
        split=True if args.split else None,
        time_range=args.time_range,
        min_duration=args.min_duration,
        max_duration=args.max_duration,
        min_confidence=args.min_confidence,
    )


def _write(path: Path, data: bytes) -> None:
    """Write ``data`` atomically (a killed run never leaves half a file)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_bytes(data)
    os.replace(tmp, path)


class Uploader:
    """Processes items: upload if needed, one job each, wait, write the results."""

    def __init__(
        self,
        client: Client,
        library: str,
        options: dict[str, Any],
        state: StateBook,
        progress: Progress,
    ) -> None:
        self.client, self.library, self.options = client, library, options
        self.state, self.progress = state, progress

    def process(self, item: Item) -> Outcome:
        """One recording, from its bytes to its results on disk."""
        try:
            return self._process(item)
        except ApiError as exc:
            return Outcome(item, False, title=exc.title, detail=exc.detail)
        except (OSError, TimeoutError) as exc:
            return Outcome(item, False, title=type(exc).__name__, detail=str(exc))

    def _process(self, item: Item) -> Outcome:
        sha = file_sha256(item.path)
        key = idempotency_key(sha, self.library, {**self.options, "callback_url": None})
        entry = self.state.get(item.out_dir, item.path.name)
        if entry.get("key") == key and entry.get("status") == "succeeded" and self._done(item):
            self.progress.skipped()
            return Outcome(item, True, entry.get("job"), entry.get("segments", 0), "already done")
        job_id = self._create(item, sha, key)
        self.state.put(item.out_dir, item.path.name, {"sha256": sha, "key": key, "job": job_id})
        job = self.client.wait(job_id)
        _write(item.output(".dmpseg.json"), json.dumps(job, indent=2).encode())
        if job["status"] != "succeeded":
            self.progress.finished(ok=False)
            error = job.get("error") or {}
            return Outcome(
                item,
                False,
                job_id,
                title=error.get("title", "Job failed"),
                detail=error.get("detail", ""),
            )
        return self._results(item, job, key, sha)

    def _create(self, item: Item, sha: str, key: str) -> str:
        """The job for this file and options: found by its key, else created once."""
        recording = self.client.find_recording(sha)
        if recording is None:
            reader = {k: self.options[k] for k in READER_FIELDS if k in self.options}
            recording = self.client.upload_recording(item.path, **reader)
        self.progress.uploaded()
        accepted = self.client.create_segmentation(
            recording["id"], self.library, idempotency_key=key, **self.options
        )
        self.progress.created(accepted["id"])
        return accepted["id"]

    def _results(self, item: Item, job: dict[str, Any], key: str, sha: str) -> Outcome:
        """Write the CSV and the plot of a succeeded job; mark it done."""
        _write(item.output(".segments.csv"), self.client.segments_csv(job["id"]).encode())
        plot = self.client.plot_png(job["id"])
        note = ""
        if plot is None:
            note = "no plot (the server has no plot.png)"
        else:
            _write(item.output(".plot.png"), plot)
        n_segments = len((job.get("result") or {}).get("segments", []))
        self.state.put(
            item.out_dir,
            item.path.name,
            {
                "sha256": sha,
                "key": key,
                "job": job["id"],
                "status": "succeeded",
                "segments": n_segments,
            },
        )
        self.progress.finished(ok=True)
        return Outcome(item, True, job["id"], n_segments, note)

    @staticmethod
    def _done(item: Item) -> bool:
        return all(item.output(s).is_file() for s in (".dmpseg.json", ".segments.csv"))


def run_items(uploader: Uploader, items: list[Item], concurrency: int) -> list[Outcome]:
    """Process ``items`` on ``concurrency`` daemon threads (Ctrl-C stops at once)."""
    todo: queue.Queue[Item] = queue.Queue()
    for item in items:
        todo.put(item)
    outcomes: list[Outcome] = []
    lock = threading.Lock()

    def work() -> None:
        while True:
            try:
                item = todo.get_nowait()
            except queue.Empty:
                return
            outcome = uploader.process(item)
            with lock:
                outcomes.append(outcome)

    threads = [threading.Thread(target=work, daemon=True) for _ in range(max(1, concurrency))]
    for thread in threads:
        thread.start()
    for thread in threads:
        while thread.is_alive():
            thread.join(timeout=0.2)
    return sorted(outcomes, key=lambda o: str(o.item.path))


def summary(outcomes: list[Outcome]) -> str:
    """The final report: one line per recording, then the counts."""
    lines = []
    for o in outcomes:
        if o.ok:
            note = f" ({o.note})" if o.note else ""
            lines.append(f"ok      {o.item.path}  job {o.job_id}, {o.n_segments} segments{note}")
        else:
            job = f" job {o.job_id}:" if o.job_id else ""
            lines.append(f"FAILED  {o.item.path} {job} {o.title}: {o.detail}".rstrip(": "))
    failed = sum(not o.ok for o in outcomes)
    lines.append(f"{len(outcomes) - failed} succeeded, {failed} failed")
    return "\n".join(lines)


def run(args: argparse.Namespace) -> int:
    """``dmpseg upload``: exit 0 only if every recording succeeded."""
    patterns = tuple(args.pattern) if args.pattern else DEFAULT_PATTERNS
    items = plan(collect(list(args.paths), patterns), args.out)
    if not items:
        print("dmpseg upload: no recordings found", file=sys.stderr)
        return 1
    progress = Progress(len(items), sys.stderr)
    with Client(args.server, api_key=args.api_key) as client:
        uploader = Uploader(client, args.library, _options(args), StateBook(STATE_FILE), progress)
        try:
            outcomes = run_items(uploader, items, args.concurrency)
        except KeyboardInterrupt:
            progress.close()
            print("\ninterrupted; run the same command again to finish", file=sys.stderr)
            return 130
    progress.close()
    print(summary(outcomes))
    return 0 if all(o.ok for o in outcomes) else 1
