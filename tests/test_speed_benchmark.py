"""Smoke test of ``benchmarks.speed``: a reduced run writes every number, all positive."""

from __future__ import annotations

import json

import numpy as np
import pytest

import engine
from benchmarks import speed
from benchmarks.speed_dtw import dtaidistance_backend
from fixtures import drawing


def _positive(value) -> bool:
    return isinstance(value, int | float) and value > 0


@pytest.fixture(scope="module")
def report(tmp_path_factory) -> dict:
    """One sequence, one repeat, a 20 s memory recording (``--quick``), as written to JSON."""
    out = tmp_path_factory.mktemp("speed") / "speed.json"
    speed.main(["--quick", "--json", str(out), "--sequences", "1", "--memory-seconds", "20"])
    return json.loads(out.read_text())


def test_quick_run_writes_positive_numbers(report):
    """Throughput, the DTW baseline, scaling and memory are all there and positive (the
    benchmark reports, it does not judge here)."""
    for task in ("throughput_2d", "throughput_3d"):
        for mode in ("steady", "cold"):
            timing = report[task][mode]
            assert _positive(timing["samples_per_second"])
            assert _positive(timing["seconds_per_recording"])
    dtw = report["dtw"]
    for key in ("dmp_seconds", "baseline_seconds", "pairs_sequential"):
        assert _positive(dtw[key]), key
    scaling = report["scaling"]
    assert scaling["library"]["primitives"] == list(speed.LIBRARY_SIZES)
    assert scaling["length"]["times"] == list(speed.LENGTH_FACTORS)
    assert scaling["window"]["seconds"] == list(speed.WINDOWS)
    for table in scaling.values():
        sec = table["steady"]["seconds_per_recording"]
        assert len(sec) == len(table["steady"]["time_ratio"]) and all(map(_positive, sec))
    for key, learn in (("memory", False), ("memory_learning", True)):
        memory = report[key]
        assert memory["samples"] == 2000 and memory["n_dof"] == 3 and memory["learn"] is learn
        assert _positive(memory["peak_rss_mb"]) and _positive(memory["wall_seconds"])
        assert memory["segments"] > 0 and memory["primitives_learned"] >= 0


def test_quick_run_times_dtaidistance_when_installed(report):
    """With dtaidistance's C library the DTW section has its timings and ratio."""
    backend, reason = dtaidistance_backend()
    if backend is None:
        pytest.skip(reason)
    dtw = report["dtw"]
    for key in (
        "dtaidistance_sequential_seconds",
        "dtaidistance_global_pairs_seconds",
        "ratio_dmp_over_dtaidistance",
    ):
        assert _positive(dtw[key]), key


def _sizes() -> list[int]:
    return [
        memo.cache_info().currsize if hasattr(memo, "cache_info") else len(memo)
        for memo in speed.engine_memos()
    ]


def test_cold_runs_start_without_any_engine_memo():
    """After a segmentation every memo holds something; clearing them empties every one."""
    demos, dt = drawing.library_demonstrations(0)
    library = [
        engine.train_primitive(demos[name], dt, name=name) for name in ("line", "squiggle-h")
    ]
    y = np.vstack([demos["line"][0], demos["line"][0][-1] + demos["squiggle-h"][0][1:]])
    engine.segment(y, dt, library, engine.SegmentOptions(learn=False))
    assert all(n > 0 for n in _sizes()), _sizes()
    speed.clear_engine_memos()
    assert _sizes() == [0] * len(speed.engine_memos())
