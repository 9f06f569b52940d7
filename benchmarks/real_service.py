"""``benchmarks.real --service``: the real-data protocol once through the HTTP API.

It starts ``dmpseg serve`` on a free loopback port with a fresh temporary database and
``DMPSEG_SEED_LIBRARIES=false`` (one worker, so jobs run one at a time like the
in-process path), then does what a user would:

1. per fold, ``POST /libraries {"name", "dof": 3}``, and one more library per removed
   label for the ``removed`` row;
2. per primitive, ``POST /libraries/{lib}/primitives`` with the training pieces as CSV
   files (``t,x,y,z``; the recordings' own timestamps, not resampled);
3. per held-out recording, ``POST /recordings`` with its CSV, then per row
   ``POST /segmentations`` with the service's defaults (only ``learn=false`` or
   ``method=dtw`` sent), polling ``GET /segmentations/{id}`` until it has finished.

The server stores the primitives a job learns in the library (``learned-N``). They are
deleted after each job, so that every held-out recording meets the library as trained,
as in process. Seconds per demonstration are reported by job time (``started_at`` to
``finished_at``) and by wall time (request to finished job seen, polled every 50 ms).

The training route reads every file of one primitive at the first file's rate: a later
file with another rate is resampled (linearly, on its own timestamps) to it. The notes
returned record each primitive's file rates and the rate it was trained at.
"""

from __future__ import annotations

import contextlib
import os
import subprocess
import tempfile
import time
from collections.abc import Iterator, Sequence
from datetime import datetime
from pathlib import Path
from typing import Any

import numpy as np

from benchmarks.real_data import REPO_ROOT, Recording, Row, Task
from benchmarks.real_metrics import Outcome, Span, scored
from service.client.api_client import FINISHED, ApiError, Client

# The one import of the local-server helper (its module is about to move).
from service.client.local_server import free_port, serve_command, stop, wait_healthy

SERVER_START_TIMEOUT_S = 300.0
POLL_S = 0.05
JOB_TIMEOUT_S = 1800.0


@contextlib.contextmanager
def local_server(directory: Path, workers: int = 1) -> Iterator[str]:
    """``dmpseg serve`` on a free loopback port, empty database in ``directory``."""
    port = free_port()
    env = {**os.environ, "PYTHONPATH": str(REPO_ROOT), "DMPSEG_SEED_LIBRARIES": "false"}
    env["DMPSEG_API_KEYS"] = ""
    command = serve_command(port, directory / "db.sqlite3", workers)
    with (directory / "server.log").open("wb") as log:
        process = subprocess.Popen(command, cwd=REPO_ROOT, env=env, stderr=log)
        base = f"http://127.0.0.1:{port}"
        try:
            wait_healthy(base, process, timeout=SERVER_START_TIMEOUT_S, poll=0.5)
            yield base
        finally:
            stop(process, timeout=30)


def csv_text(
    times: np.ndarray, positions: np.ndarray, columns: Sequence[str] = ("x", "y", "z")
) -> str:
    """A ``t,<columns>`` table (``t,x,y,z`` by default): times in seconds, positions in metres.

    Parameters
    ----------
    times : ndarray, shape (n,)
    positions : ndarray, shape (n, len(columns))
    columns : sequence of str
        The header of the position columns.
    """
    if positions.ndim != 2 or positions.shape[1] != len(columns):
        raise ValueError(f"positions of shape {positions.shape} for columns {tuple(columns)}")
    rows = [
        f"{t:.9f}," + ",".join(f"{v:.10g}" for v in p)
        for t, p in zip(times, positions, strict=True)
    ]
    return ",".join(("t", *columns)) + "\n" + "\n".join(rows) + "\n"


def piece_files(task: Task, fold: int, label: str, folder: Path) -> list[tuple[Path, float]]:
    """Write the training pieces of ``label`` as CSV files; ``(path, rate in Hz)`` each."""
    out = []
    for i in task.training(fold):
        rec = task.recordings[i]
        b = rec.boundaries
        for k, lab in enumerate(rec.labels):
            if lab == label:
                path = folder / f"{rec.name}-{label}-{k}.csv"
                path.write_text(
                    csv_text(rec.times[b[k] : b[k + 1]], rec.positions[b[k] : b[k + 1]])
                )
                out.append((path, 1.0 / rec.dt))
    return out


def upload_primitive(
    client: Client, library: str, name: str, paths: Sequence[Path], **fields: str
) -> dict[str, Any]:
    """Train primitive ``name`` of ``library`` from demonstration CSV files (``fields``:
    more form fields, such as ``dof_groups``); its document."""
    upload = [("demonstrations", (p.name, p.read_bytes(), "text/csv")) for p in paths]
    return client.request(
        "POST", f"/libraries/{library}/primitives", files=upload, data={"name": name, **fields}
    ).json()


def build_library(
    client: Client, name: str, task: Task, fold: int, labels: Sequence[str], folder: Path
) -> list[dict[str, Any]]:
    """Create library ``name`` and train one primitive per label by upload; notes per label."""
    client.request("POST", "/libraries", json={"name": name, "dof": 3})
    notes = []
    for label in labels:
        files = piece_files(task, fold, label, folder)
        doc = upload_primitive(client, name, label, [p for p, _ in files])
        params = doc["parameters"]
        notes.append(
            {
                "library": name,
                "primitive": label,
                "file_rates_hz": [round(r, 3) for _, r in files],
                "trained_at_hz": round(1.0 / float(params["template_dt"]), 3),
                "duration_s": float(params["duration"]),
            }
        )
    return notes


def _seconds(job: dict[str, Any]) -> float | None:
    if not (job.get("started_at") and job.get("finished_at")):
        return None
    start = datetime.fromisoformat(job["started_at"])
    return (datetime.fromisoformat(job["finished_at"]) - start).total_seconds()


def segment_once(
    client: Client, recording_id: str, library: str, row: Row
) -> tuple[dict[str, Any], float]:
    """One job with the row's form fields, polled to its end; ``(job, wall seconds)``."""
    t0 = time.perf_counter()
    job_id = client.create_segmentation(recording_id, library, **row.service_fields)["id"]
    deadline = time.monotonic() + JOB_TIMEOUT_S
    while (job := client.job(job_id))["status"] not in FINISHED:
        if time.monotonic() > deadline:
            raise TimeoutError(f"segmentation {job_id} did not finish in {JOB_TIMEOUT_S} s")
        time.sleep(POLL_S)
    wall = time.perf_counter() - t0
    for pid in (job.get("result") or {}).get("learned_primitives", []):
        client.request("DELETE", f"/libraries/{library}/primitives/{pid}")
    return job, wall


def spans_of_job(job: dict[str, Any]) -> tuple[list[Span], float]:
    """A finished job's segments as spans in seconds, and its sample rate (Hz).

    Library primitives are labelled by name, learned ones by their name ``learned-N``
    (unique in the library).
    """
    result = job["result"]
    rate = float(result["sample_rate"])
    spans = [
        Span(s["start"] / rate, s["end"] / rate, s["primitive_name"], bool(s["learned"]))
        for s in result["segments"]
    ]
    return spans, rate


def _outcome(task: Task, row: Row, fold: int, rec: Recording, removed, job, wall) -> Outcome:
    if job["status"] == "succeeded":
        predicted, rate, error = *spans_of_job(job), None
    else:
        problem = job.get("error") or {}
        predicted, rate = [], 1.0 / rec.dt
        error = f"job {job['status']}: {problem.get('title', '')}: {problem.get('detail', '')}"
    return scored(
        rec.phases(),
        predicted,
        removed=removed,
        task=task.name,
        path="service",
        row=row.key,
        fold=fold,
        recording=rec.name,
        seconds=_seconds(job),
        wall_seconds=wall,
        sample_rate=rate,
        error=error,
    )


def run_service(
    client: Client, task: Task, rows: Sequence[Row], folds: Sequence[int], folder: Path
) -> tuple[list[Outcome], list[dict[str, Any]]]:
    """The protocol of one task through the API; outcomes and the training notes."""
    outcomes, notes = [], []
    labels = task.phase_names
    for fold in folds:
        libraries = {None: f"{task.name}-fold{fold}"}
        if any(r.remove for r in rows):
            libraries.update({lab: f"{task.name}-fold{fold}-without-{lab}" for lab in labels})
        for removed, name in libraries.items():
            kept = [lab for lab in labels if lab != removed]
            notes.extend(build_library(client, name, task, fold, kept, folder))
        for i in task.folds[fold]:
            rec = task.recordings[i]
            path = folder / f"{rec.name}.csv"
            path.write_text(csv_text(rec.times, rec.positions))
            recording_id = client.upload_recording(path)["id"]
            for row in rows:
                for removed in labels if row.remove else [None]:
                    job, wall = segment_once(client, recording_id, libraries[removed], row)
                    outcomes.append(_outcome(task, row, fold, rec, removed, job, wall))
    return outcomes, notes


def run_service_tasks(
    tasks: Sequence[Task], rows: Sequence[Row], folds: Sequence[int] | None
) -> tuple[dict[str, list[Outcome]], dict[str, Any]]:
    """Start a server, run every task through it, stop it.

    Returns
    -------
    outcomes : dict of str to list of Outcome
        Per task name.
    notes : dict
        ``training``: per primitive, its file rates and the rate it was trained at;
        ``server``: how the server was started.
    """
    out: dict[str, list[Outcome]] = {}
    training: list[dict[str, Any]] = []
    with tempfile.TemporaryDirectory(prefix="dmpseg-real-") as tmp:
        directory = Path(tmp)
        with local_server(directory) as base, Client(base, timeout=120.0) as client:
            for task in tasks:
                chosen = folds if folds is not None else range(len(task.folds))
                try:
                    out[task.name], notes = run_service(client, task, rows, chosen, directory)
                except ApiError as exc:
                    raise SystemExit(f"the service refused a request: {exc}") from exc
                training.extend(notes)
    server = {"workers": 1, "seed_libraries": False, "database": "fresh, temporary"}
    return out, {"server": server, "training": training}
