"""``GET /health``: liveness, open without an API key."""

from __future__ import annotations

from fastapi import APIRouter

from service.schemas import Health
from service.version import VERSION

router = APIRouter(tags=["health"])


@router.get("/health", response_model=Health, summary="Liveness and version")
def health() -> Health:
    """The service is up."""
    return Health(status="ok", version=VERSION)
