"""Job notifications: POST the finished job to its ``callback_url``, signed, in the background.

The body is the job resource (as ``GET /segmentations/{id}`` returns it); the header
``X-Dmpseg-Signature: sha256=<hex>`` is the HMAC-SHA256 of the exact body bytes under
``DMPSEG_CALLBACK_SECRET``. Delivery is retried a bounded number of times with
exponential backoff on connection errors, 429 and 5xx; any other answer ends it.
"""

from __future__ import annotations

import asyncio
import contextlib
import hashlib
import hmac
import logging
from urllib.parse import urlsplit

import httpx

from service.problems import InvalidInputProblem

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


class CallbackSender:
    """Delivers signed notifications as background tasks (never blocking a job)."""

    def __init__(
        self, secret: str, *, attempts: int = 5, base_delay: float = 0.5, timeout: float = 10.0
    ) -> None:
        self._secret = secret
        self._attempts = attempts
        self._base_delay = base_delay
        self._timeout = timeout
        self._tasks: set[asyncio.Task[bool]] = set()

    def send(self, url: str, body: bytes, event: str) -> asyncio.Task[bool]:
        """Start delivering ``body`` to ``url`` in the background; return the task."""
        task = asyncio.create_task(self.deliver(url, body, event), name="dmpseg-callback")
        self._tasks.add(task)
        task.add_done_callback(self._tasks.discard)
        return task

    async def deliver(self, url: str, body: bytes, event: str) -> bool:
        """POST ``body`` until a 2xx answer or the attempts run out; return whether it arrived."""
        headers = {
            "content-type": "application/json",
            SIGNATURE_HEADER: sign(self._secret, body),
            EVENT_HEADER: event,
        }
        async with httpx.AsyncClient(timeout=self._timeout, follow_redirects=False) as client:
            for attempt in range(self._attempts):
                retry = await self._attempt(client, url, body, headers)
                if retry is None:
                    return True
                if not retry or attempt == self._attempts - 1:
                    break
                await asyncio.sleep(self._base_delay * 2**attempt)
        logger.warning("callback to %s for %s not delivered", _redacted(url), event)
        return False

    async def _attempt(
        self, client: httpx.AsyncClient, url: str, body: bytes, headers: dict[str, str]
    ) -> bool | None:
        """One POST: ``None`` if delivered, ``True`` if worth retrying, ``False`` if not."""
        try:
            response = await client.post(url, content=body, headers=headers)
        except httpx.TransportError as exc:
            logger.info("callback to %s failed: %s", _redacted(url), type(exc).__name__)
            return True
        if response.is_success:
            return None
        logger.info("callback to %s answered %d", _redacted(url), response.status_code)
        return response.status_code == 429 or response.status_code >= 500

    async def stop(self) -> None:
        """Cancel deliveries still in flight (the server is stopping)."""
        tasks = list(self._tasks)
        for task in tasks:
            task.cancel()
        for task in tasks:
            with contextlib.suppress(asyncio.CancelledError):
                await task


def _redacted(url: str) -> str:
    """``url`` without its query (which may carry a token), for logs."""
    parts = urlsplit(url)
    return f"{parts.scheme}://{parts.netloc}{parts.path}"
