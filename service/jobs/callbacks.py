"""Job notifications: POST the finished job to its ``callback_url``, signed, from an outbox.

The body is the job resource (as ``GET /segmentations/{id}`` returns it, without its
``callback`` member); the header ``X-Dmpseg-Signature: sha256=<hex>`` is the HMAC-SHA256
of the exact body bytes under ``DMPSEG_CALLBACK_SECRET``. A finished job's callback is
a row of the SQLite outbox (written with the job's end), sent by :class:`CallbackOutbox`
at least once across restarts: retried a bounded number of times with exponential
backoff on connection errors, 429 and 5xx; any other answer ends it. Where it may go is
:mod:`service.jobs.callback_hosts`.
"""

from __future__ import annotations

import asyncio
import contextlib
import hashlib
import hmac
import logging
import time
from urllib.parse import urlsplit, urlunsplit

import httpx

from service.jobs.callback_hosts import CallbackPolicy, CallbackRefusedError
from service.jobs.documents import job_resource
from service.problems import InvalidInputProblem
from service.store import CallbackRecord, Store

logger = logging.getLogger(__name__)

SIGNATURE_HEADER = "X-Dmpseg-Signature"
EVENT_HEADER = "X-Dmpseg-Event"


def sign(secret: str, body: bytes) -> str:
    """The signature header value of ``body``: ``sha256=<hex HMAC-SHA256>``."""
    digest = hmac.new(secret.encode(), body, hashlib.sha256).hexdigest()
    return f"sha256={digest}"


def verify(secret: str, body: bytes, header: str) -> bool:
    """Whether ``header`` is the signature of ``body`` under ``secret`` (constant time)."""
    return hmac.compare_digest(sign(secret, body), header)


def check_callback_url(url: str | None, secret: str) -> str | None:
    """A usable ``callback_url`` (http or https with a host), or a 422 problem."""
    if not url:
        return None
    parts = urlsplit(url)
    try:
        parts.port  # noqa: B018 (raises ValueError for a port out of range)
    except ValueError:
        parts = parts._replace(scheme="")
    if parts.scheme not in ("http", "https") or not parts.hostname:
        raise InvalidInputProblem(
            f"callback_url must be an absolute http(s) URL, not {url!r}",
            slug="invalid-callback-url",
            title="Invalid callback URL",
        )
    if not secret:
        raise InvalidInputProblem(
            "this server has no DMPSEG_CALLBACK_SECRET, so it cannot sign notifications; "
            "omit callback_url or configure the secret",
            slug="callbacks-disabled",
            title="Callbacks disabled",
        )
    return url


async def check_callback_target(url: str | None, policy: CallbackPolicy) -> None:
    """A 422 problem naming ``callback_url`` if its host or an address of it is refused."""
    if not url:
        return
    try:
        await asyncio.to_thread(policy.check, url)
    except CallbackRefusedError as exc:
        raise InvalidInputProblem(
            f"callback_url: {exc}", slug="callback-host-refused", title="Callback host refused"
        ) from None


class CallbackOutbox:
    """Delivers the callbacks of the outbox table at least once, across restarts.

    A background task takes due rows, sends each (at most ``concurrency`` at once) and
    records the attempt: ``delivered`` on a 2xx answer; retried with exponential
    backoff (``base_delay * 2**n`` seconds, at most ``max_delay``) on connection errors,
    429 and 5xx, up to ``attempts`` in all; ``failed`` at once on any other answer or
    when the host is refused. The attempt is counted before the POST, so a server
    killed mid-attempt sends the callback again when it starts (at least once).
    """

    def __init__(
        self,
        store: Store,
        secret: str,
        policy: CallbackPolicy,
        *,
        attempts: int = 5,
        base_delay: float = 0.5,
        max_delay: float = 60.0,
        timeout: float = 10.0,
        concurrency: int = 8,
    ) -> None:
        self._store = store
        self._secret = secret
        self.policy = policy
        self._attempts = attempts
        self._base_delay = base_delay
        self._max_delay = max_delay
        self._timeout = timeout
        self._slots = asyncio.Semaphore(concurrency)
        self._wake = asyncio.Event()
        self._in_flight: dict[str, asyncio.Task[None]] = {}
        self._loop_task: asyncio.Task[None] | None = None

    def start(self) -> None:
        """Start sending (pending callbacks left by an earlier run go first)."""
        self._loop_task = asyncio.create_task(self._run(), name="dmpseg-callback-outbox")

    def wake(self) -> None:
        """A job ended: look at the outbox now."""
        self._wake.set()

    async def stop(self) -> None:
        """Stop sending; attempts in flight are cancelled and stay pending in the table."""
        tasks = [t for t in (self._loop_task, *self._in_flight.values()) if t is not None]
        for task in tasks:
            task.cancel()
        for task in tasks:
            with contextlib.suppress(asyncio.CancelledError):
                await task
        self._loop_task = None

    async def _run(self) -> None:
        while True:
            try:
                due = await asyncio.to_thread(self._store.callbacks.due, time.time())
                for record in due:
                    if record.job_id not in self._in_flight:
                        task = asyncio.create_task(self._send(record), name="dmpseg-callback")
                        self._in_flight[record.job_id] = task
                        task.add_done_callback(lambda _, key=record.job_id: self._forget(key))
                next_due = await asyncio.to_thread(self._store.callbacks.next_due)
            except asyncio.CancelledError:
                raise
            except Exception:  # keep the outbox alive whatever one row does
                logger.exception("callback outbox pass failed")
                next_due = None
            wait = 1.0 if next_due is None else min(1.0, max(0.0, next_due - time.time()))
            self._wake.clear()
            with contextlib.suppress(TimeoutError):
                await asyncio.wait_for(self._wake.wait(), timeout=max(wait, 0.05))

    def _forget(self, job_id: str) -> None:
        self._in_flight.pop(job_id, None)
        self._wake.set()

    async def _send(self, record: CallbackRecord) -> None:
        async with self._slots:
            body = record.body if record.body is not None else await self._body(record.job_id)
            attempt = await asyncio.to_thread(
                self._store.callbacks.begin_attempt, record.job_id, body
            )
            error, retry = await self._post(record.url, body, record.event)
            if error is None:
                status, retry_at = "delivered", None
            elif retry and attempt < self._attempts:
                delay = min(self._max_delay, self._base_delay * 2 ** (attempt - 1))
                status, retry_at = "pending", time.time() + delay
            else:
                status, retry_at = "failed", None
                logger.warning(
                    "callback to %s for %s not delivered: %s",
                    _redacted(record.url),
                    record.event,
                    error,
                )
            await asyncio.to_thread(
                self._store.callbacks.finish_attempt,
                record.job_id,
                status=status,
                error=error,
                retry_at=retry_at,
            )

    async def _body(self, job_id: str) -> bytes:
        """The job resource as ``GET /segmentations/{id}`` shows it, without ``callback``."""
        job = await asyncio.to_thread(self._store.jobs.get, job_id)
        return job_resource(job).model_dump_json(exclude={"callback"}).encode()

    async def _post(self, url: str, body: bytes, event: str) -> tuple[str | None, bool]:
        """One POST to the checked address: ``(None, _)`` if delivered, else the error and
        whether it is worth retrying."""
        if not self._secret:  # queued under a secret this server no longer has
            return "not sent: the server has no DMPSEG_CALLBACK_SECRET to sign with", False
        try:
            target = await asyncio.to_thread(self.policy.check, url)
        except CallbackRefusedError as exc:
            return f"refused: {exc}", False
        parts = urlsplit(url)
        address = f"[{target.address}]" if ":" in target.address else target.address
        pinned = urlunsplit(
            (parts.scheme, f"{address}:{target.port}", parts.path or "/", parts.query, "")
        )
        headers = {
            "content-type": "application/json",
            "host": parts.netloc.rsplit("@", 1)[-1],
            SIGNATURE_HEADER: sign(self._secret, body),
            EVENT_HEADER: event,
        }
        extensions = {"sni_hostname": target.host} if parts.scheme == "https" else {}
        try:
            async with httpx.AsyncClient(timeout=self._timeout, follow_redirects=False) as client:
                response = await client.post(
                    pinned, content=body, headers=headers, extensions=extensions
                )
        except httpx.TransportError as exc:
            return f"{type(exc).__name__}: {exc}"[:300], True
        if response.is_success:
            return None, False
        retry = response.status_code == 429 or response.status_code >= 500
        return f"HTTP {response.status_code}", retry


def _redacted(url: str) -> str:
    """``url`` without its query (which may carry a token), for logs."""
    parts = urlsplit(url)
    return f"{parts.scheme}://{parts.netloc}{parts.path}"
