"""Faults over HTTP on the local pool: /ready, a job past its time limit, settings."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import httpx
import pydantic
import pytest

from service.settings import Settings
from tests.service.conftest import build_sequence_csv

pytestmark = pytest.mark.anyio


async def test_ready_reports_the_database_and_live_workers(
    make_settings: Callable[..., Settings], helpers: Any
) -> None:
    """/ready answers 200 with the local executor and its live workers, without a key
    when keys are set (like /health), while other paths need one."""
    async with helpers.running_app(make_settings(workers=2, api_keys="k1")) as client:
        response = await helpers.wait_ready(client)
        assert response.status_code == 200, response.text
        body = response.json()
        assert (body["status"], body["database"], body["executor"]) == ("ready", "ok", "local")
        assert (body["workers"], body["warm"]) == (2, True)
        assert (await client.get("/libraries")).status_code == 401


async def test_ready_is_503_until_the_workers_are_warm_then_200(
    make_settings: Callable[..., Settings], helpers: Any
) -> None:
    """Right after start /ready is a 503 problem with warm false naming the warm-up (the
    workers are loading the kernels); once it has ended it is 200 with warm true."""
    running = helpers.running_app(make_settings(workers=2))
    async with running as client:
        first = await client.get("/ready")
        assert first.status_code == 503, first.text
        assert first.json()["warm"] is False and "warming up" in first.json()["detail"]
        assert (await client.get("/health")).status_code == 200
        ready = await helpers.wait_ready(client)
        assert ready.status_code == 200 and ready.json()["warm"] is True
        assert running.app.state.warmer.first_warm_up_s > 0


async def test_without_warm_up_ready_is_200_at_once(
    make_settings: Callable[..., Settings], helpers: Any
) -> None:
    """DMPSEG_WARM_UP=false: nothing is warmed and /ready is 200 right after start."""
    async with helpers.running_app(make_settings(warm_up=False)) as client:
        response = await client.get("/ready")
        assert response.status_code == 200, response.text
        assert response.json()["warm"] is True


async def test_ready_is_503_naming_a_closed_database(
    make_settings: Callable[..., Settings], helpers: Any
) -> None:
    """With the database closed, /ready is a 503 not-ready problem naming the database;
    /health still answers 200 (it is liveness only)."""
    settings = make_settings()
    running = helpers.running_app(settings)
    async with running as client:
        running.app.state.store.close()
        response = await client.get("/ready")
        assert response.status_code == 503
        assert response.headers["content-type"].startswith("application/problem+json")
        problem = response.json()
        assert problem["type"].endswith("/not-ready") and problem["database"] == "failed"
        assert problem["detail"].startswith("database:")
        assert (await client.get("/health")).status_code == 200


async def test_ready_is_503_naming_the_executor_without_workers(
    make_settings: Callable[..., Settings], helpers: Any
) -> None:
    """With the pool shut down, /ready is a 503 problem naming the executor."""
    running = helpers.running_app(make_settings())
    async with running as client:
        running.app.state.pool.shutdown()
        response = await client.get("/ready")
        assert response.status_code == 503
        problem = response.json()
        assert problem["executor"] == "local" and problem["workers"] == 0
        assert "executor (local)" in problem["detail"] and problem["database"] == "ok"


async def test_job_past_the_time_limit_fails_with_job_timeout_and_the_pool_goes_on(
    make_settings: Callable[..., Settings], drawing_csv: bytes, helpers: Any
) -> None:
    """A segmentation longer than DMPSEG_JOB_TIMEOUT fails with a 504 job-timeout problem;
    the service stays ready and the next piece of work (an upload inspected on the pool)
    succeeds."""
    long_recording = build_sequence_csv(("line", "squiggle-h") * 12)  # seconds, even warm
    async with helpers.running_app(make_settings(job_timeout=0.2)) as client:
        await helpers.import_trained_drawing_library(client)
        response = await client.post(
            "/segmentations",
            data={"library": "draw"},
            files={"file": ("seq.csv", long_recording)},
        )
        job = await helpers.wait_for_job(client, response.headers["location"])
        assert job["status"] == "failed"
        error = job["error"]
        assert error["type"] == "https://dmpseg.dev/problems/job-timeout"
        assert (error["status"], error["timeout"]) == (504, 0.2)
        assert "time limit of 0.2 s" in error["detail"]
        assert (await client.get("/ready")).status_code == 200
        upload = await client.post("/recordings", files={"file": ("seq.csv", drawing_csv)})
        assert upload.status_code in (200, 201), upload.text


@pytest.mark.parametrize(
    ("field", "value"),
    [("job_timeout", 0), ("job_timeout", -5), ("executor", "dask"), ("executor", "http://s:1")],
)
def test_bad_fault_settings_are_refused(field: str, value: object) -> None:
    """A non-positive time limit or an executor that is neither 'local' nor a tcp:// or
    tls:// address is refused when settings are built."""
    with pytest.raises(pydantic.ValidationError, match=field):
        Settings(**{field: value})


def test_fault_settings_read_the_environment(monkeypatch: pytest.MonkeyPatch) -> None:
    """DMPSEG_JOB_TIMEOUT and DMPSEG_EXECUTOR set the time limit and the executor;
    the defaults are 600 s and the local pool."""
    monkeypatch.delenv("DMPSEG_JOB_TIMEOUT", raising=False)
    monkeypatch.delenv("DMPSEG_EXECUTOR", raising=False)
    assert (Settings().job_timeout, Settings().executor) == (600.0, "local")
    monkeypatch.setenv("DMPSEG_JOB_TIMEOUT", "30")
    monkeypatch.setenv("DMPSEG_EXECUTOR", "tcp://scheduler:8786")
    assert (Settings().job_timeout, Settings().executor) == (30.0, "tcp://scheduler:8786")


async def test_ready_is_in_the_openapi_schema(client: httpx.AsyncClient) -> None:
    """/ready is declared with its 503 problem."""
    schema = (await client.get("/openapi.json")).json()
    responses = schema["paths"]["/ready"]["get"]["responses"]
    assert "200" in responses and "application/problem+json" in responses["503"]["content"]
