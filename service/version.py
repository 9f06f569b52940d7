"""The installed dmpseg version."""

from __future__ import annotations

from importlib.metadata import PackageNotFoundError, version


def _version() -> str:
    try:
        return version("dmpseg")
    except PackageNotFoundError:  # running from a source tree that is not installed
        return "0.1.0"


VERSION = _version()
