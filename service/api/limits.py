"""Limits on request bodies: the upload cap, enforced while the body streams in (pure
ASGI middleware), and the number of parts of a multipart form.

A declared ``Content-Length`` beyond the cap is refused before any byte is read; a
chunked or lying body is counted as it arrives and refused as soon as it passes the cap,
before FastAPI finishes parsing the multipart form.
"""

from __future__ import annotations

import json

from starlette.types import ASGIApp, Message, Receive, Scope, Send

from service.problems import PROBLEM_MEDIA_TYPE, make_problem

#: Most demonstration files in one training form, and most other fields in it.
MAX_TRAINING_FILES = 200
MAX_TRAINING_FIELDS = 50
#: Parts of the other multipart forms (``/recordings``, ``/segmentations``), which FastAPI
#: parses itself with Starlette's defaults: more files or more fields answer 400.
MAX_FORM_PARTS = 1000


class _BodyTooLarge(Exception):
    """Raised inside the app's ``receive`` once the cap is passed."""


async def send_problem(
    send: Send, problem: dict, headers: list[tuple[bytes, bytes]] | None = None
) -> None:
    """Send a complete problem+json response on a raw ASGI ``send``."""
    body = json.dumps(problem).encode()
    await send(
        {
            "type": "http.response.start",
            "status": problem["status"],
            "headers": [
                (b"content-type", PROBLEM_MEDIA_TYPE.encode()),
                (b"content-length", str(len(body)).encode()),
                *(headers or []),
            ],
        }
    )
    await send({"type": "http.response.body", "body": body})


class UploadLimitMiddleware:
    """Answer 413 to request bodies larger than ``max_bytes``."""

    def __init__(self, app: ASGIApp, max_bytes: int) -> None:
        self.app = app
        self.max_bytes = max_bytes

    def _problem(self) -> dict:
        mib = self.max_bytes / (1024 * 1024)
        return make_problem(
            413,
            "upload-too-large",
            "Upload too large",
            f"the request body exceeds the limit of {mib:g} MiB",
        )

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        for name, value in scope.get("headers", []):
            if name == b"content-length" and value.isdigit() and int(value) > self.max_bytes:
                await send_problem(send, self._problem(), [(b"connection", b"close")])
                return
        received = 0
        rejected = False
        app_started = False

        async def counting_receive() -> Message:
            nonlocal received, rejected
            if rejected:
                return {"type": "http.disconnect"}
            message = await receive()
            if message["type"] == "http.request":
                received += len(message.get("body", b""))
                if received > self.max_bytes:
                    rejected = True
                    raise _BodyTooLarge
            return message

        async def guarded_send(message: Message) -> None:
            nonlocal app_started
            if rejected:
                return  # the 413 below replaces whatever the app answers
            if message["type"] == "http.response.start":
                app_started = True
            await send(message)

        try:
            await self.app(scope, counting_receive, guarded_send)
        except Exception:
            if not rejected:
                raise
        if rejected and not app_started:
            await send_problem(send, self._problem(), [(b"connection", b"close")])
