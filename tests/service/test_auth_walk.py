"""With API keys set, a walk over every route of the app: only the probes answer without one.

The walk reads ``app.routes`` (API routes, the documentation routes, the page and the
``/static`` mount), fills path parameters with a dummy value and calls every method
without a key. The page (``/``, ``/static/``) is the documented exception while
``open_page`` is on; with it off, the walk is strict everywhere but ``/health``/``/ready``.
"""

from __future__ import annotations

import re
from collections.abc import AsyncIterator, Callable, Iterator
from typing import Any

import httpx
import pytest
from starlette.routing import Mount, Route

from service.api.auth import PROBE_PATHS
from service.settings import Settings

pytestmark = pytest.mark.anyio

KEY = "walk-key"
DOCS = {"/docs", "/docs/oauth2-redirect", "/redoc", "/openapi.json"}
PAGE = {"/", "/static/app.js"}


def _routes(app: Any) -> Iterator[tuple[str, set[str] | None, Any]]:
    """``(path, methods, route)`` of every route, included routers flattened."""
    try:  # FastAPI keeps included routers as such; this is how its OpenAPI walks them
        from fastapi.routing import iter_route_contexts
    except ImportError:  # older FastAPI copies the routes into app.routes
        for route in app.routes:
            yield route.path, getattr(route, "methods", None), route
        return
    for context in iter_route_contexts(app.routes):
        yield context.path, context.methods, context.original_route


def walk(app: Any) -> Iterator[tuple[str, str]]:
    """``(method, concrete path)`` for every method of every route and mount of ``app``."""
    for path, methods, route in _routes(app):
        if isinstance(route, Mount):
            yield "GET", path + "/app.js"
        elif isinstance(route, Route):
            concrete = re.sub(r"\{[^}]+\}", "1", path)
            for method in sorted(methods or {"GET"}):
                yield method, concrete


@pytest.fixture(params=[True, False], ids=["open-page", "strict"])
def open_page(request: pytest.FixtureRequest) -> bool:
    return request.param


@pytest.fixture
async def secured(
    make_settings: Callable[..., Settings], helpers: Any, open_page: bool
) -> AsyncIterator[tuple[Any, httpx.AsyncClient]]:
    # No warm-up: /ready answers 200 at once (it is 503 while the workers warm up).
    settings = make_settings(api_keys=[KEY], open_page=open_page, warm_up=False)
    running = helpers.running_app(settings)
    async with running as client:
        yield running.app, client


async def test_every_route_but_the_probes_needs_the_key(
    secured: tuple[Any, httpx.AsyncClient], open_page: bool
) -> None:
    """No key: 401 problem+json everywhere except /health, /ready (and the page if open)."""
    app, client = secured
    requests = sorted(set(walk(app)))
    walked = {path for _, path in requests}
    assert DOCS | PAGE | {"/health", "/libraries", "/segmentations/1"} <= walked
    exempt = {p for p in walked if p in PROBE_PATHS or (open_page and p in PAGE)}
    assert "/health" in exempt and ("/" in exempt) == open_page
    for method, path in requests:
        response = await client.request(method, path)
        if path in exempt:
            assert response.status_code == 200, (method, path, response.status_code)
            continue
        assert response.status_code == 401, (method, path, response.status_code)
        assert response.headers["content-type"] == "application/problem+json"
        assert response.headers["www-authenticate"].startswith("Bearer")


async def test_with_the_key_no_route_answers_401(secured: tuple[Any, httpx.AsyncClient]) -> None:
    """The same walk with the key is never refused, so the 401s above come from the key."""
    app, client = secured
    headers = {"authorization": f"Bearer {KEY}"}
    for method, path in sorted(set(walk(app))):
        response = await client.request(method, path, headers=headers)
        assert response.status_code != 401, (method, path)


async def test_docs_need_the_key_and_show_with_it(secured: tuple[Any, httpx.AsyncClient]) -> None:
    """The schema and the documentation pages are served with a key, not without."""
    _, client = secured
    assert (await client.get("/openapi.json")).status_code == 401
    headers = {"authorization": f"Bearer {KEY}"}
    schema = await client.get("/openapi.json", headers=headers)
    assert schema.status_code == 200 and "/segmentations" in schema.json()["paths"]
    assert (await client.get("/docs", headers=headers)).status_code == 200
