"""The public names of ``engine`` are locked (after httpx's test_exported_members).

The check runs in a fresh interpreter: under pytest's default import mode this test
directory (``tests/engine`` with an ``__init__.py``) is itself imported as ``engine``.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]

EXPECTED = {
    "Window",
    "segment_window",
    "Demonstrations",
    "Run",
    "EMResult",
    "EngineError",
    "FilterResult",
    "InvalidPrimitiveError",
    "InvalidTrajectoryError",
    "LibraryMismatchError",
    "LinearGaussianModel",
    "Primitive",
    "Recognition",
    "Segment",
    "SegmentOptions",
    "SegmentationResult",
    "SmootherResult",
    "candidate_points",
    "complete_trajectory",
    "cut_profile",
    "dtw_distance",
    "em_fit",
    "kalman_filter",
    "learn_noise",
    "learn_primitive",
    "log_evidence",
    "piece_evidence",
    "prepare_library",
    "recognise",
    "reproduce_segment",
    "rollout",
    "rts_smoother",
    "segment",
    "train_primitive",
    "warm_up",
}

PROBE = """
import json, engine
names = list(engine.__all__)
print(json.dumps({
    "file": engine.__file__,
    "all": names,
    "missing": [n for n in names if not hasattr(engine, n)],
    "public": sorted(n for n in dir(engine) if not n.startswith("_")),
    "modules": {n: getattr(getattr(engine, n), "__module__", "") for n in names},
}))
"""


@pytest.fixture(scope="module")
def exported() -> dict:
    out = subprocess.run(
        [sys.executable, "-c", PROBE], cwd=ROOT, capture_output=True, text=True, check=True
    )
    return json.loads(out.stdout)


def test_all_is_exactly_the_locked_set(exported):
    """engine.__all__ lists exactly the agreed public names, once each."""
    assert Path(exported["file"]).resolve() == ROOT / "engine" / "__init__.py"
    assert sorted(exported["all"]) == sorted(EXPECTED)
    assert len(exported["all"]) == len(set(exported["all"]))


def test_every_exported_name_is_importable(exported):
    """Every name in __all__ is an attribute of the package."""
    assert exported["missing"] == []


def test_exported_names_come_from_engine_modules(exported):
    """Every exported class or function is defined in an engine submodule."""
    assert all(m.startswith("engine.") for m in exported["modules"].values()), exported["modules"]


def test_engine_seen_by_the_test_session_is_the_real_package():
    """Inside pytest, ``import engine`` gives the real package with its public API."""
    import engine

    assert Path(engine.__file__).resolve() == ROOT / "engine" / "__init__.py"
    assert hasattr(engine, "segment")
