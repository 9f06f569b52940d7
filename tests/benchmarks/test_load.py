"""The load script's bookkeeping: the audit of jobs, the percentiles, the loopback guard.

A full run needs the seeded libraries and whole segmentation jobs (tens of seconds on
two cores), so it is run by hand (README, "Load"); these tests check what decides its
exit status.
"""

from __future__ import annotations

import pytest

from benchmarks.load import audit, job_times, percentiles, problems, require_loopback
from benchmarks.load_startup import pass_summary, recordings


def _job(job_id: str, status: str = "succeeded") -> dict:
    return {"id": job_id, "status": status}


def test_audit_of_a_clean_run_finds_nothing() -> None:
    """Every submitted job listed once and finished: nothing lost, duplicated or open."""
    result = audit(["a", "b"], [_job("b"), _job("a")])
    assert result == ([], [], [], [], 0)


def test_audit_names_lost_duplicated_unfinished_failed_and_other_jobs() -> None:
    """Each way a job can go wrong is reported with its id."""
    listed = [_job("a"), _job("a"), _job("c", "running"), _job("d", "failed"), _job("x")]
    result = audit(["a", "b", "c", "d", "d"], listed)
    assert result.lost == ["b"]
    assert result.duplicated == ["a", "d"]
    assert result.unfinished == ["c"]
    assert result.failed == ["d"]
    assert result.others == 1


def test_problems_fail_the_run_on_errors_and_foreign_jobs_only_on_its_own_server() -> None:
    """Request errors always fail the run; unknown jobs only when the script owns the DB."""
    report = {
        "audit": audit(["a"], [_job("a"), _job("z")])._asdict(),
        "errors": {},
        "jobs": {"submitted": 1},
    }
    assert problems(report, own_server=False) == []
    assert problems(report, own_server=True) == ["jobs nobody submitted: 1"]
    report["errors"] = {"poll: HTTP 500": 2}
    assert problems(report, own_server=False) == ["request errors: 2"]


def test_percentiles_of_one_to_a_hundred_milliseconds() -> None:
    """p50/p95/p99 of 1..100 ms are the inclusive quantiles, in milliseconds."""
    values = [i / 1000 for i in range(1, 101)]
    p = percentiles(values)
    assert p["n"] == 100 and p["max_ms"] == pytest.approx(100.0)
    assert (p["p50_ms"], p["p95_ms"], p["p99_ms"]) == pytest.approx((50.5, 95.05, 99.01))


@pytest.mark.parametrize("url", ["http://127.0.0.1:8000", "http://127.8.0.1", "http://[::1]:80"])
def test_loopback_targets_are_accepted(url: str) -> None:
    """127.0.0.0/8 and ::1 are fine."""
    require_loopback(url)


@pytest.mark.parametrize("url", ["http://10.0.0.5:8000", "http://example.org", "http://8.8.8.8"])
def test_other_targets_are_refused(url: str) -> None:
    """The script never sends load anywhere but this machine."""
    with pytest.raises(SystemExit, match="loopback"):
        require_loopback(url)


def test_job_times_average_the_server_timestamps_per_library() -> None:
    """Queued is created to started, running is started to finished; others are ignored."""
    stamp = "2025-01-01T12:00:{:06.3f}Z".format
    jobs = [
        {
            "id": i,
            "library": "lib",
            "created_at": stamp(c),
            "started_at": stamp(s),
            "finished_at": stamp(f),
        }
        for i, c, s, f in (("a", 0, 1, 4), ("b", 0, 3, 8), ("z", 0, 50, 59))
    ]
    times = job_times(["a", "b"], jobs)
    assert times == {"lib": {"jobs": 2, "mean_queued_s": 2.0, "mean_running_s": 4.0}}


def test_startup_pass_rates_are_samples_over_job_time() -> None:
    """A pass's rates divide each job's samples by its run time; waits are created to started."""
    stamp = "2025-01-01T12:00:{:06.3f}Z".format
    jobs = [
        {
            "status": "succeeded",
            "created_at": stamp(0),
            "started_at": stamp(s),
            "finished_at": stamp(f),
            "result": {"n_samples": n},
        }
        for s, f, n in ((1, 1.5, 1000), (2, 2.1, 2000), (3, 3.25, 500))
    ]
    summary = pass_summary([*jobs, {"status": "failed"}], wall_s=4.0)
    assert (summary["jobs"], summary["succeeded"]) == (4, 3)
    assert summary["median_samples_per_s"] == pytest.approx(2000.0)
    assert summary["slowest_samples_per_s"] == pytest.approx(2000.0)
    assert summary["median_job_s"] == pytest.approx(0.25)
    assert summary["median_queued_s"] == pytest.approx(2.0)
    assert summary["samples_per_wall_s"] == pytest.approx(875.0)


def test_startup_recordings_are_twenty_short_drawing_csvs() -> None:
    """The cold-path pass sends 20 distinct 2D CSV recordings of a few hundred samples."""
    items = recordings()
    assert len(items) == 20 and len({data for _, data, _ in items}) == 20
    assert all(data.startswith(b"t,x,y\n") and 300 <= n <= 1000 for _, data, n in items)
