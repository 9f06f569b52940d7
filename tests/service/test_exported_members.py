"""The public names of the service packages are locked."""

from __future__ import annotations

import service
import service.store


def test_service_exports() -> None:
    """`service` exports the app factory, the settings and the version, and they resolve."""
    assert sorted(service.__all__) == ["Settings", "VERSION", "create_app"]
    assert all(getattr(service, name) is not None for name in service.__all__)


def test_store_exports() -> None:
    """`service.store` exports the store, its records and its errors."""
    assert sorted(service.store.__all__) == sorted(
        [
            "SCHEMA_VERSION",
            "CallbackRecord",
            "ConflictError",
            "Database",
            "JobRecord",
            "LibraryRecord",
            "NotFoundError",
            "PrimitiveRecord",
            "RecordingRecord",
            "Store",
            "StoreError",
            "utc_now",
        ]
    )
