"""dmpseg's HTTP service: FastAPI on SQLite and a process pool.

``create_app(settings)`` builds the app; ``service.cli:main`` is the ``dmpseg`` command.
The names below are imported on first use, so worker processes and ``service.ingest``
do not load FastAPI.
"""

from __future__ import annotations

from typing import Any

__all__ = ["VERSION", "Settings", "create_app"]


def __getattr__(name: str) -> Any:
    if name == "create_app":
        from service.api.app import create_app

        return create_app
    if name == "Settings":
        from service.settings import Settings

        return Settings
    if name == "VERSION":
        from service.version import VERSION

        return VERSION
    raise AttributeError(f"module 'service' has no attribute {name!r}")
