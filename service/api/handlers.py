"""Exception handlers: every error leaves as ``application/problem+json``."""

from __future__ import annotations

import logging
from http import HTTPStatus
from typing import Any

from fastapi import FastAPI, Request
from fastapi.encoders import jsonable_encoder
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse
from starlette.exceptions import HTTPException as StarletteHTTPException

from service.problems import (
    PROBLEM_MEDIA_TYPE,
    ApiProblem,
    kebab,
    make_problem,
    problem_from_exception,
)
from service.store import ConflictError, NotFoundError

logger = logging.getLogger(__name__)


def problem_response(
    problem: dict[str, Any], headers: dict[str, str] | None = None
) -> JSONResponse:
    """A problem document as a response with its status and media type."""
    return JSONResponse(
        jsonable_encoder(problem),
        status_code=problem["status"],
        media_type=PROBLEM_MEDIA_TYPE,
        headers=headers,
    )


def _phrase(status: int) -> str:
    try:
        return HTTPStatus(status).phrase
    except ValueError:
        return "Error"


async def _api_problem(request: Request, exc: ApiProblem) -> JSONResponse:
    return problem_response(exc.to_problem(), getattr(exc, "headers", None))


async def _http_exception(request: Request, exc: StarletteHTTPException) -> JSONResponse:
    phrase = _phrase(exc.status_code)
    detail = exc.detail if isinstance(exc.detail, str) else phrase
    if exc.status_code == 400:  # the framework could not parse the body (e.g. too many parts)
        problem = make_problem(400, "malformed-body", "Malformed body", detail)
        return problem_response(problem, exc.headers)
    problem = make_problem(exc.status_code, kebab(phrase.replace(" ", "")), phrase, detail)
    return problem_response(problem, exc.headers)


async def _validation(request: Request, exc: RequestValidationError) -> JSONResponse:
    errors = [
        {"loc": list(e.get("loc", ())), "msg": e.get("msg", ""), "type": e.get("type", "")}
        for e in exc.errors()
    ]
    if any(e["type"] == "json_invalid" for e in errors):
        problem = make_problem(
            400,
            "malformed-body",
            "Malformed body",
            "the request body is not valid JSON",
            errors=errors,
        )
    else:
        detail = (
            "; ".join(f"{'.'.join(str(p) for p in e['loc'])}: {e['msg']}" for e in errors)
            or "invalid request"
        )
        problem = make_problem(422, "validation-error", "Validation error", detail, errors=errors)
    return problem_response(problem)


async def _not_found(request: Request, exc: Exception) -> JSONResponse:
    return problem_response(make_problem(404, "not-found", "Not found", str(exc)))


async def _conflict(request: Request, exc: Exception) -> JSONResponse:
    return problem_response(make_problem(409, "conflict", "Conflict", str(exc)))


async def _value_error(request: Request, exc: Exception) -> JSONResponse:
    """Engine and ingest errors (both ``ValueError``): 415, 413 or 422 by kind."""
    return problem_response(problem_from_exception(exc))


async def _unexpected(request: Request, exc: Exception) -> JSONResponse:
    logger.exception("unhandled error on %s %s", request.method, request.url.path)
    return problem_response(
        make_problem(
            500,
            "internal-error",
            "Internal error",
            "an unexpected error occurred; see the server log",
        )
    )


def install_exception_handlers(app: FastAPI) -> None:
    """Register the problem handlers on ``app``."""
    app.add_exception_handler(ApiProblem, _api_problem)
    app.add_exception_handler(StarletteHTTPException, _http_exception)
    app.add_exception_handler(RequestValidationError, _validation)
    app.add_exception_handler(NotFoundError, _not_found)
    app.add_exception_handler(ConflictError, _conflict)
    from engine import EngineError

    app.add_exception_handler(EngineError, _value_error)
    try:
        from service.ingest import IngestError
    except ImportError:  # the readers are not installed yet
        logger.warning("service.ingest is not available; ingest errors are handled as 422")
    else:
        app.add_exception_handler(IngestError, _value_error)
    app.add_exception_handler(Exception, _unexpected)
