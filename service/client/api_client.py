"""A small Python client of the dmpseg HTTP API, on httpx.

::

    from service.client import Client

    with Client("http://127.0.0.1:8000", api_key=None) as dmpseg:
        job = dmpseg.wait(dmpseg.segment("trial-01.mcap", library="kitchen-3d")["id"])
        print(dmpseg.segments_csv(job["id"]))

Every request is retried with exponential backoff (bounded) on connection errors, 429
and 5xx. :meth:`Client.segment` never uploads bytes the server already has and never
creates a second job for the same file and options: it looks the file up by SHA-256 and
sends an ``Idempotency-Key`` derived from the SHA-256, the library and the options.
Errors raise :class:`ApiError` with the server's problem document.
"""

from __future__ import annotations

import hashlib
import json
import time
from collections.abc import Callable
from pathlib import Path
from types import TracebackType
from typing import Any

import httpx

RETRY_STATUS = frozenset({429, 500, 502, 503, 504})
FINISHED = frozenset({"succeeded", "failed"})


class ApiError(Exception):
    """A request the server refused (or that never got an answer); carries the problem."""

    def __init__(self, status: int, problem: dict[str, Any]) -> None:
        self.status = status
        self.problem = problem
        self.title = str(problem.get("title", "Error"))
        self.detail = str(problem.get("detail", ""))
        super().__init__(f"{status} {self.title}: {self.detail}")


def file_sha256(path: Path, chunk: int = 1 << 20) -> str:
    """The SHA-256 of a file's bytes, as hex."""
    digest = hashlib.sha256()
    with Path(path).open("rb") as handle:
        while block := handle.read(chunk):
            digest.update(block)
    return digest.hexdigest()


def idempotency_key(sha256: str, library: str, options: dict[str, Any]) -> str:
    """A deterministic ``Idempotency-Key`` for one file, library and set of options."""
    document = {"sha256": sha256, "library": library, "options": options}
    canonical = json.dumps(document, sort_keys=True, separators=(",", ":"))
    return "dmpseg-" + hashlib.sha256(canonical.encode()).hexdigest()[:48]


#: The reader fields of an upload and a job (the server's ``service.ingest.ReadOptions``).
READER_FIELDS = ("topic", "body", "columns", "rate", "max_gap", "split", "time_range")


def segment_options(
    *,
    method: str = "dmp",
    search: str = "global",
    learn: bool | None = None,
    threshold: float | None = None,
    **reader: Any,
) -> dict[str, Any]:
    """The form fields of ``POST /segmentations`` (without ``library``), ``None`` dropped."""
    fields = {"method": method, "search": search, "learn": learn, "threshold": threshold}
    fields.update(reader)
    return {k: v for k, v in fields.items() if v is not None}


def _form(fields: dict[str, Any]) -> dict[str, str]:
    """Form values as strings (booleans as ``true``/``false``, lists comma-joined)."""
    out = {}
    for key, value in fields.items():
        if isinstance(value, bool):
            out[key] = "true" if value else "false"
        elif isinstance(value, list | tuple):
            out[key] = ",".join(str(v) for v in value)
        else:
            out[key] = str(value)
    return out


class Client:
    """The dmpseg API at ``base_url``; use as a context manager or call :meth:`close`.

    Parameters
    ----------
    base_url : str
        E.g. ``http://127.0.0.1:8000``.
    api_key : str, optional
        Sent as ``Authorization: Bearer <key>``.
    retries : int
        Further attempts after a connection error, 429 or 5xx.
    backoff : float
        First delay in seconds; doubled per attempt, capped at ``max_delay``.
    """

    def __init__(
        self,
        base_url: str,
        api_key: str | None = None,
        *,
        timeout: float = 60.0,
        retries: int = 5,
        backoff: float = 0.5,
        max_delay: float = 10.0,
        transport: httpx.BaseTransport | None = None,
    ) -> None:
        headers = {"authorization": f"Bearer {api_key}"} if api_key else {}
        self._http = httpx.Client(
            base_url=base_url.rstrip("/"), headers=headers, timeout=timeout, transport=transport
        )
        self._retries, self._backoff, self._max_delay = retries, backoff, max_delay

    def __enter__(self) -> Client:
        return self

    def __exit__(
        self, kind: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        self.close()

    def close(self) -> None:
        """Close the connection pool."""
        self._http.close()

    # --- transport ---------------------------------------------------------------------

    def request(self, method: str, url: str, **kwargs: Any) -> httpx.Response:
        """One request with bounded retries; :class:`ApiError` for any final non-2xx."""
        for attempt in range(self._retries + 1):
            last = attempt == self._retries
            try:
                response = self._http.request(method, url, **kwargs)
            except httpx.TransportError as exc:
                if last:
                    raise ApiError(
                        0, {"title": "Connection failed", "detail": f"{type(exc).__name__}: {exc}"}
                    ) from exc
                self._sleep(attempt, None)
                continue
            if response.status_code in RETRY_STATUS and not last:
                self._sleep(attempt, response.headers.get("retry-after"))
                continue
            if response.is_error:
                raise ApiError(response.status_code, _problem(response))
            return response
        raise AssertionError("unreachable")

    def _sleep(self, attempt: int, retry_after: str | None) -> None:
        delay = min(self._max_delay, self._backoff * 2**attempt)
        if retry_after and retry_after.isdigit():
            delay = min(self._max_delay, max(delay, float(retry_after)))
        time.sleep(delay)

    # --- recordings --------------------------------------------------------------------

    def health(self) -> dict[str, Any]:
        """``GET /health``."""
        return self.request("GET", "/health").json()

    def find_recording(self, sha256: str) -> dict[str, Any] | None:
        """The stored recording with these bytes, or ``None``."""
        items = self.request("GET", "/recordings", params={"sha256": sha256}).json()["items"]
        return items[0] if items else None

    def upload_recording(self, path: str | Path, **reader: Any) -> dict[str, Any]:
        """The recording of ``path`` on the server, uploading it only if it is not there."""
        path = Path(path)
        found = self.find_recording(file_sha256(path))
        if found is not None:
            return found
        files = {"file": (path.name, path.read_bytes())}  # bytes, so a retry re-sends them all
        return self.request("POST", "/recordings", files=files, data=_form(reader)).json()

    # --- segmentations -----------------------------------------------------------------

    def create_segmentation(
        self,
        recording: str,
        library: str,
        *,
        idempotency_key: str | None = None,
        callback_url: str | None = None,
        **options: Any,
    ) -> dict[str, Any]:
        """Queue a job on an uploaded recording; returns ``{"id", "status"}``."""
        fields = {"recording": recording, "library": library, **segment_options(**options)}
        if callback_url:
            fields["callback_url"] = callback_url
        headers = {"idempotency-key": idempotency_key} if idempotency_key else {}
        return self.request("POST", "/segmentations", data=_form(fields), headers=headers).json()

    def segment(
        self, path: str | Path, library: str, *, callback_url: str | None = None, **options: Any
    ) -> dict[str, Any]:
        """Upload ``path`` (unless stored) and queue one job for it, at most once ever.

        ``options``: ``method``, ``search``, ``learn``, ``threshold``, ``min_duration``,
        ``max_duration``, ``min_confidence`` and the reader fields :data:`READER_FIELDS`.
        Returns
        ``{"id", "status"}``.
        """
        path = Path(path)
        fields = segment_options(**options)
        key = idempotency_key(file_sha256(path), library, {**fields, "callback_url": callback_url})
        reader = {k: fields[k] for k in READER_FIELDS if k in fields}
        recording = self.upload_recording(path, **reader)
        return self.create_segmentation(
            recording["id"], library, idempotency_key=key, callback_url=callback_url, **options
        )

    def job(self, job_id: str) -> dict[str, Any]:
        """``GET /segmentations/{id}``."""
        return self.request("GET", f"/segmentations/{job_id}").json()

    def jobs(self, *, limit: int = 50, offset: int = 0) -> dict[str, Any]:
        """``GET /segmentations``: recent jobs, newest first."""
        params = {"limit": limit, "offset": offset}
        return self.request("GET", "/segmentations", params=params).json()

    def wait(
        self,
        job_id: str,
        *,
        timeout: float = 3600.0,
        interval: float = 0.25,
        on_progress: Callable[[dict[str, Any]], None] | None = None,
    ) -> dict[str, Any]:
        """Poll a job until it succeeded or failed and return it (``TimeoutError`` after
        ``timeout`` seconds)."""
        deadline = time.monotonic() + timeout
        delay = interval
        while True:
            job = self.job(job_id)
            if on_progress is not None:
                on_progress(job)
            if job["status"] in FINISHED:
                return job
            if time.monotonic() > deadline:
                raise TimeoutError(f"segmentation {job_id} did not finish in {timeout} s")
            time.sleep(delay)
            delay = min(2.0, delay * 1.5)

    def segments_csv(self, job_id: str) -> str:
        """``GET /segmentations/{id}/segments.csv``."""
        return self.request("GET", f"/segmentations/{job_id}/segments.csv").text

    def annotated_mcap(self, job_id: str) -> bytes:
        """``GET /segmentations/{id}/annotated.mcap`` (MCAP uploads only)."""
        return self.request("GET", f"/segmentations/{job_id}/annotated.mcap").content

    def plot_png(self, job_id: str) -> bytes | None:
        """``GET /segmentations/{id}/plot.png``, or ``None`` if this server has no plots."""
        try:
            return self.request("GET", f"/segmentations/{job_id}/plot.png").content
        except ApiError as exc:
            if exc.status == 404:
                return None
            raise


def _problem(response: httpx.Response) -> dict[str, Any]:
    """The problem document of an error response (or one made from its status)."""
    try:
        body = response.json()
    except ValueError:
        body = None
    if isinstance(body, dict) and "title" in body:
        return body
    return {"title": response.reason_phrase or "Error", "detail": response.text[:500]}
