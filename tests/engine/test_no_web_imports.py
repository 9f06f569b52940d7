"""The engine is a plain numpy/scipy library: importing it pulls in no web or I/O stack."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
FORBIDDEN = ("fastapi", "starlette", "uvicorn", "httpx", "pydantic", "mcap")

PROBE = """
import json, sys
import engine
import engine.kinematics, engine.matching.matcher, engine.matching.response
import engine.matching.scoring, engine.primitives.completion, engine.primitives.dmp
import engine.primitives.evidence, engine.primitives.primitive, engine.primitives.rollout
import engine.primitives.training, engine.segmentation.candidates, engine.segmentation.dtw
import engine.segmentation.pipeline, engine.segmentation.replay, engine.segmentation.result
import engine.segmentation.search
print(json.dumps(sorted(sys.modules)))
"""


@pytest.fixture(scope="module")
def loaded() -> list[str]:
    out = subprocess.run(
        [sys.executable, "-c", PROBE], cwd=ROOT, capture_output=True, text=True, check=True
    )
    return json.loads(out.stdout)


@pytest.mark.parametrize("package", FORBIDDEN)
def test_importing_engine_does_not_import(loaded, package):
    """After ``import engine`` (and its modules) the package is absent from sys.modules."""
    hits = [m for m in loaded if m == package or m.startswith(package + ".")]
    assert hits == []


def test_probe_really_imported_the_engine(loaded):
    """The subprocess saw the engine and numpy, so an empty module list cannot pass."""
    assert "engine.segmentation.pipeline" in loaded and "numpy" in loaded
