"""Schemathesis over the service's own OpenAPI schema, in process (ASGI).

Every operation gets a few generated requests, valid and invalid, derandomized so CI is
repeatable. A response must not be a 5xx, its status must be declared, its media type
declared and its body valid against the declared schema.
"""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import pytest
import schemathesis
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from schemathesis.checks import not_a_server_error
from schemathesis.generation import GenerationMode
from schemathesis.python import asgi
from schemathesis.specs.openapi.checks import (
    content_type_conformance,
    response_schema_conformance,
    status_code_conformance,
)

from service.api.app import create_app
from service.settings import Settings
from tests.service.conftest import build_primitive

EXAMPLES_PER_OPERATION = 30
LIBRARY = "draw"
CHECKS = [
    not_a_server_error,
    status_code_conformance,
    content_type_conformance,
    response_schema_conformance,
]


def _operations() -> list[tuple[str, str]]:
    """``(METHOD, path)`` of every operation the app declares (built, never started)."""
    app = create_app(Settings(db=Path("unused.sqlite3"), workers=1, seed_libraries=False))
    paths = app.openapi()["paths"]
    return [(method.upper(), path) for path, item in paths.items() for method in item]


@pytest.fixture(scope="module")
def api_schema(tmp_path_factory: pytest.TempPathFactory) -> Iterator[schemathesis.BaseSchema]:
    """The schema of a running app on a fresh database holding one 2-DOF library."""
    directory = tmp_path_factory.mktemp("fuzz")
    # Without the warm-up: /ready would answer its declared 503 while the worker warms up,
    # which the no-5xx check cannot tell from a fault (the warm-up has tests of its own).
    settings = Settings(db=directory / "db.sqlite3", workers=1, seed_libraries=False, warm_up=False)
    app = create_app(settings)
    schema = schemathesis.openapi.from_asgi("/openapi.json", app)
    with asgi.get_client(app) as client:
        assert client.post("/libraries", json={"name": LIBRARY, "dof": 2}).status_code == 201
        document = {"name": "line", "parameters": build_primitive(2).to_dict()}
        response = client.post(f"/libraries/{LIBRARY}/primitives", json=document)
        assert response.status_code == 201, response.text
    yield schema
    asgi.shutdown_lifespans()


OPERATIONS = _operations()


@pytest.mark.parametrize(("method", "path"), OPERATIONS, ids=[f"{m} {p}" for m, p in OPERATIONS])
def test_operation_conforms_to_its_schema(
    api_schema: schemathesis.BaseSchema, method: str, path: str
) -> None:
    """No generated request, valid or not, gets a 5xx or an undeclared response."""
    operation = api_schema[path][method]
    # Requests on the known library reach past the 404; deleting it would end that.
    known = {"lib": LIBRARY} if "{lib}" in path and method != "DELETE" else {}
    cases = st.one_of(
        operation.as_strategy(GenerationMode.POSITIVE),
        operation.as_strategy(GenerationMode.POSITIVE, path_parameters=known),
        operation.as_strategy(GenerationMode.NEGATIVE),
    )

    @given(case=cases)
    @settings(
        max_examples=EXAMPLES_PER_OPERATION,
        derandomize=True,
        deadline=None,
        database=None,
        suppress_health_check=list(HealthCheck),
    )
    def check(case: schemathesis.Case) -> None:
        case.call_and_validate(checks=CHECKS)

    check()


@pytest.mark.parametrize(
    "path",
    [
        f"/libraries/{LIBRARY}/primitives/{2**70}",
        f"/libraries/{LIBRARY}/primitives?offset={2**70}",
        f"/recordings?offset={2**70}",
        f"/segmentations?offset={2**70}",
    ],
)
def test_integers_beyond_sqlite_are_422_problems(
    api_schema: schemathesis.BaseSchema, path: str
) -> None:
    """An id or offset SQLite cannot store is refused as a 422 problem, not a 500."""
    with asgi.get_client(api_schema.app) as client:
        response = client.get(path)
    assert response.status_code == 422, response.text
    assert response.headers["content-type"] == "application/problem+json"
