"""Errors of the store, mapped to 404 and 409 by the HTTP layer."""

from __future__ import annotations


class StoreError(Exception):
    """Base class of store failures caused by the request."""


class NotFoundError(StoreError, LookupError):
    """No row has that name or id."""


class ConflictError(StoreError):
    """The change clashes with existing rows (a taken name, active jobs)."""
