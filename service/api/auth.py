"""Bearer-key authentication (pure ASGI middleware) when ``DMPSEG_API_KEYS`` is set.

Every path but the probes ``/health`` and ``/ready`` needs ``Authorization: Bearer
<key>``, the documentation (``/docs``, ``/redoc``, ``/openapi.json``) included. The one
exception is the page (``/`` and ``/static/...``: HTML, a script and a stylesheet that
hold no data): a browser cannot send a header when it navigates, so the page loads
without a key and asks for one, unless ``open_page`` is off (``DMPSEG_OPEN_PAGE=false``),
which makes every path but the probes strict. Keys are compared with
:func:`hmac.compare_digest` and never logged. The check runs before the body is read.
"""

from __future__ import annotations

import hmac

from fastapi.security import HTTPBearer
from starlette.types import ASGIApp, Receive, Scope, Send

from service.api.limits import send_problem
from service.problems import make_problem

#: Declares the scheme in OpenAPI; enforcement is :class:`ApiKeyMiddleware`.
bearer_scheme = HTTPBearer(auto_error=False, description="An API key from DMPSEG_API_KEYS")

#: Probes a load balancer or orchestrator calls without credentials.
PROBE_PATHS = frozenset({"/health", "/ready"})
#: The page and its own files (no data): open unless ``open_page`` is off.
PAGE_PATHS = frozenset({"/"})
PAGE_PREFIXES = ("/static/",)


def key_is_valid(presented: str, keys: list[str]) -> bool:
    """Whether ``presented`` equals one of ``keys``, comparing every key in constant time."""
    presented_bytes = presented.encode()
    matches = [hmac.compare_digest(presented_bytes, key.encode()) for key in keys]
    return any(matches)


def is_open(path: str, *, open_page: bool = True) -> bool:
    """Whether ``path`` is served without a key: the probes, and the page if ``open_page``."""
    if path in PROBE_PATHS:
        return True
    return open_page and (path in PAGE_PATHS or path.startswith(PAGE_PREFIXES))


class ApiKeyMiddleware:
    """Answer 401 unless the request carries one of ``keys`` as a bearer token."""

    def __init__(self, app: ASGIApp, keys: list[str], *, open_page: bool = True) -> None:
        self.app = app
        self.keys = list(keys)
        self.open_page = open_page

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        path = scope.get("path", "")
        if scope["type"] != "http" or not self.keys or is_open(path, open_page=self.open_page):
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
