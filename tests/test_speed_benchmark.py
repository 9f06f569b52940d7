"""Smoke test of ``benchmarks.speed``: a reduced run writes every number, all positive."""

from __future__ import annotations

import json

from benchmarks import speed


def _positive(value) -> bool:
    return isinstance(value, int | float) and value > 0


def test_quick_run_writes_positive_numbers(tmp_path):
    """One sequence, one repeat, a 20 s memory recording: the JSON has each section's
    numbers, positive (no thresholds: the benchmark reports, it does not judge here)."""
    out = tmp_path / "speed.json"
    speed.main(["--quick", "--json", str(out), "--sequences", "1", "--memory-seconds", "20"])
    report = json.loads(out.read_text())
    for task in ("throughput_2d", "throughput_3d"):
        for mode in ("steady", "cold"):
            timing = report[task][mode]
            assert _positive(timing["samples_per_second"])
            assert _positive(timing["seconds_per_recording"])
    dtw = report["dtw"]
    for key in (
        "dmp_seconds",
        "baseline_seconds",
        "dtaidistance_sequential_seconds",
        "dtaidistance_global_pairs_seconds",
        "ratio_dmp_over_dtaidistance",
        "pairs_sequential",
    ):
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
