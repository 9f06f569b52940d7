"""One router per resource."""

from __future__ import annotations

from typing import Any

from service.api.schemas import Problem

_TITLES = {
    400: "Malformed request",
    401: "Missing or invalid API key",
    404: "Not found",
    409: "Conflict",
    413: "Upload too large",
    415: "Unsupported recording format",
    422: "Invalid input",
    500: "Worker crashed or internal error",
    503: "Engine unavailable",
}


def problem_responses(*codes: int) -> dict[int | str, dict[str, Any]]:
    """OpenAPI ``responses`` declaring problem+json bodies for ``codes``."""
    return {code: {"model": Problem, "description": _TITLES.get(code, "Error")} for code in codes}
