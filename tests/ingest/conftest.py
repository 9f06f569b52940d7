"""Fixtures of the ingest tests: the shared real-data folder and a seeded generator."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from tests.ingest.recordings import shared_data_dir


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(20240601)


def _shared(kind: str) -> Path:
    root = shared_data_dir()
    if root is None or not (root / kind).is_dir():
        pytest.skip(
            f"shared/data/{kind} is absent (set DMPSEG_SHARED_DATA); the real files are not in "
            "the repo because of their licences"
        )
    return root / kind


@pytest.fixture
def mcap_dir() -> Path:
    return _shared("mcap")


@pytest.fixture
def csv_dir() -> Path:
    return _shared("csv")
