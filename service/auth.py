"""Bearer-key authentication (pure ASGI middleware) when ``DMPSEG_API_KEYS`` is set.

Every path but ``/health``, ``/ready`` and the page (``/`` and ``/static/...``, which must load
without a key so it can ask for one) needs ``Authorization: Bearer <key>``; keys are
compared with :func:`hmac.compare_digest` and never logged. The check runs before the
body is read.
"""

from __future__ import annotations

import hmac

from fastapi.security import HTTPBearer
from starlette.types import ASGIApp, Receive, Scope, Send

from service.limits import send_problem
from service.problems import make_problem

#: Declares the scheme in OpenAPI; enforcement is :class:`ApiKeyMiddleware`.
bearer_scheme = HTTPBearer(auto_error=False, description="An API key from DMPSEG_API_KEYS")

OPEN_PATHS = frozenset({"/health", "/ready", "/"})
#: The page's own files: it must load without a key so it can ask for one.
OPEN_PREFIXES = ("/static/",)


def key_is_valid(presented: str, keys: list[str]) -> bool:
    """Whether ``presented`` equals one of ``keys``, comparing every key in constant time."""
    presented_bytes = presented.encode()
    matches = [hmac.compare_digest(presented_bytes, key.encode()) for key in keys]
    return any(matches)


def _is_open(path: str) -> bool:
    """Whether ``path`` is served without a key (health and readiness, the page and its files)."""
    return path in OPEN_PATHS or path.startswith(OPEN_PREFIXES)


class ApiKeyMiddleware:
    """Answer 401 unless the request carries one of ``keys`` as a bearer token."""

    def __init__(self, app: ASGIApp, keys: list[str]) -> None:
        self.app = app
        self.keys = list(keys)

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http" or not self.keys or _is_open(scope["path"]):
            await self.app(scope, receive, send)
            return
        header = b""
        for name, value in scope.get("headers", []):
            if name == b"authorization":
                header = value
        scheme, _, token = header.decode("latin-1").partition(" ")
        if scheme.lower() == "bearer" and token and key_is_valid(token.strip(), self.keys):
            await self.app(scope, receive, send)
            return
        detail = "missing bearer token" if not header else "the bearer token is not a valid API key"
        problem = make_problem(401, "unauthorized", "Unauthorized", detail)
        await send_problem(send, problem, [(b"www-authenticate", b'Bearer realm="dmpseg"')])
