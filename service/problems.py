"""Problem details (RFC 9457) as plain data, and how errors map onto them.

This module imports neither FastAPI nor the engine so worker processes can use it: a
worker turns an :class:`engine.errors.EngineError` or a :class:`service.ingest.IngestError`
into a plain ``dict`` with :func:`problem_from_exception` and sends that back.

Hierarchy::

    ApiProblem (Exception)          an HTTP-level failure with its problem document
    ├── NotFoundProblem             404
    ├── ConflictProblem             409
    └── InvalidInputProblem         422
"""

from __future__ import annotations

import re
from typing import Any

PROBLEM_BASE = "https://dmpseg.dev/problems/"
PROBLEM_MEDIA_TYPE = "application/problem+json"

#: HTTP status of ingest errors by class name (anything else that is a ValueError: 422).
_INGEST_STATUS_BY_NAME = {
    "UnknownFormatError": 415,
    "EncodingError": 415,
    "FileTooLargeError": 413,
}

#: Attributes of ingest errors copied into the problem as extension members.
_EXTENSIONS = ("candidates", "gaps")


def problem_type(slug: str) -> str:
    """The ``type`` URI of a problem named ``slug`` (kebab case)."""
    return PROBLEM_BASE + slug


def kebab(name: str) -> str:
    """``"AmbiguousStreamError"`` -> ``"ambiguous-stream"``."""
    stem = name.removesuffix("Error") or name
    return re.sub(r"(?<!^)(?=[A-Z])", "-", stem).lower()


def make_problem(status: int, slug: str, title: str, detail: str, **extra: Any) -> dict[str, Any]:
    """A problem document: ``type``, ``title``, ``status``, ``detail`` plus extensions."""
    return {"type": problem_type(slug), "title": title, "status": status, "detail": detail, **extra}


def status_for_exception(exc: BaseException) -> int:
    """HTTP status for an engine or ingest error (422 unless its class says otherwise)."""
    declared = getattr(exc, "status", None)
    if isinstance(declared, int) and 400 <= declared < 600:
        return declared
    for cls in type(exc).__mro__:
        if cls.__name__ in _INGEST_STATUS_BY_NAME:
            return _INGEST_STATUS_BY_NAME[cls.__name__]
    return 422


def problem_from_exception(exc: BaseException) -> dict[str, Any]:
    """The problem document of an engine/ingest ``ValueError`` (or a bare bug: 500)."""
    name = type(exc).__name__
    if not isinstance(exc, ValueError):
        return make_problem(500, "internal-error", "Internal error", f"{name}: {exc}")
    status = status_for_exception(exc)
    title = re.sub(r"(?<!^)(?=[A-Z])", " ", name.removesuffix("Error")).capitalize()
    extra = {k: _plain(getattr(exc, k)) for k in _EXTENSIONS if hasattr(exc, k)}
    return make_problem(status, kebab(name), title, str(exc), **extra)


def _plain(value: Any) -> Any:
    """Tuples to lists, so extension members are JSON-ready."""
    if isinstance(value, tuple | list):
        return [_plain(v) for v in value]
    return value


class ApiProblem(Exception):
    """An HTTP error carrying its problem document."""

    status = 400
    slug = "bad-request"
    title = "Bad request"

    def __init__(
        self,
        detail: str,
        *,
        slug: str | None = None,
        title: str | None = None,
        status: int | None = None,
        **extra: Any,
    ) -> None:
        super().__init__(detail)
        self.detail = detail
        self.status = status or type(self).status
        self.slug = slug or type(self).slug
        self.title = title or type(self).title
        self.extra = extra

    def to_problem(self) -> dict[str, Any]:
        """The problem document."""
        return make_problem(self.status, self.slug, self.title, self.detail, **self.extra)


class NotFoundProblem(ApiProblem):
    """A named resource does not exist."""

    status = 404
    slug = "not-found"
    title = "Not found"


class ConflictProblem(ApiProblem):
    """The request conflicts with the current state (a name is taken, work is running)."""

    status = 409
    slug = "conflict"
    title = "Conflict"


class InvalidInputProblem(ApiProblem):
    """The request is well-formed but its content cannot be used."""

    status = 422
    slug = "invalid-input"
    title = "Invalid input"


def raise_problem(document: dict[str, Any]) -> None:
    """Raise a problem document (e.g. one a worker returned) as an :class:`ApiProblem`."""
    extra = {k: v for k, v in document.items() if k not in ("type", "title", "status", "detail")}
    slug = str(document.get("type", "")).removeprefix(PROBLEM_BASE) or "bad-request"
    raise ApiProblem(
        str(document.get("detail", "")),
        slug=slug,
        title=str(document.get("title", "Error")),
        status=int(document.get("status", 400)),
        **extra,
    )
