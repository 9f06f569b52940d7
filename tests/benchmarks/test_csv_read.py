"""benchmarks.csv_read on a small file: it reads through the compiled path and reports."""

from __future__ import annotations

from benchmarks import csv_read


def test_a_small_run_reports_speeds_and_memory() -> None:
    """1.5 MB, one cold and one warm child: every row read, positive speeds and peaks."""
    summary = csv_read.main(["--mb", "1.5", "--repeats", "1"])
    assert 1.5 <= summary["file_mb"] < 2.0
    assert summary["samples"] == summary["rows"]
    assert summary["cold_mb_per_s"] > 0 and summary["warm_mb_per_s"] > 0
    assert summary["cold_peak_rss_mb"] * 1024 * 1024 > summary["file_mb"] * 1e6
