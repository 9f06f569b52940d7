"""API keys, the streaming upload cap, and settings from the environment."""

from __future__ import annotations

from collections.abc import AsyncIterator, Callable
from typing import Any

import httpx
import pytest
from pydantic import ValidationError

from service.settings import Settings

pytestmark = pytest.mark.anyio


@pytest.fixture
async def secured(
    make_settings: Callable[..., Settings], helpers: Any
) -> AsyncIterator[httpx.AsyncClient]:
    async with helpers.running_app(make_settings(api_keys=["k-one", "k-two"])) as client:
        yield client


@pytest.fixture
async def capped(
    make_settings: Callable[..., Settings], helpers: Any
) -> AsyncIterator[httpx.AsyncClient]:
    async with helpers.running_app(make_settings(max_upload_mb=0.01)) as client:  # 10 KiB
        yield client


async def test_health_needs_no_key(secured: httpx.AsyncClient) -> None:
    """/health stays open when keys are configured."""
    assert (await secured.get("/health")).status_code == 200


@pytest.mark.parametrize("header", [None, "Bearer wrong", "Basic k-one", "Bearer "])
async def test_missing_or_wrong_key_is_401_problem(
    secured: httpx.AsyncClient, header: str | None
) -> None:
    """Without a valid bearer key every other endpoint answers 401 problem+json."""
    headers = {"authorization": header} if header else {}
    response = await secured.get("/libraries", headers=headers)
    assert response.status_code == 401
    assert response.headers["content-type"] == "application/problem+json"
    assert response.headers["www-authenticate"].startswith("Bearer")
    assert "k-one" not in response.text


@pytest.mark.parametrize("key", ["k-one", "k-two"])
async def test_any_configured_key_is_accepted(secured: httpx.AsyncClient, key: str) -> None:
    """Each configured key opens the API."""
    response = await secured.get("/libraries", headers={"authorization": f"Bearer {key}"})
    assert response.status_code == 200


async def test_declared_oversized_upload_is_413(capped: httpx.AsyncClient) -> None:
    """A Content-Length over the cap answers 413 before the body is read."""
    response = await capped.post("/recordings", files={"file": ("big.csv", b"0" * 20_000)})
    assert response.status_code == 413
    assert response.json()["type"].endswith("/upload-too-large")


async def test_streamed_oversized_upload_is_413(capped: httpx.AsyncClient) -> None:
    """A chunked body without Content-Length is cut off at the cap with 413."""

    async def chunks() -> AsyncIterator[bytes]:
        yield (
            b'--zzz\r\nContent-Disposition: form-data; name="file"; filename="a.csv"\r\n'
            b"Content-Type: text/csv\r\n\r\n"
        )
        for _ in range(40):
            yield b"1,2,3\n" * 170

    response = await capped.post(
        "/recordings",
        content=chunks(),
        headers={"content-type": "multipart/form-data; boundary=zzz"},
    )
    assert response.status_code == 413
    assert response.headers["content-type"] == "application/problem+json"


async def test_small_upload_passes_the_cap(
    capped: httpx.AsyncClient, make_csv: Callable[..., bytes]
) -> None:
    """A body under the cap is handled normally."""
    response = await capped.post("/recordings", files={"file": ("r.csv", make_csv(2, 150))})
    assert response.status_code == 201, response.text


def test_settings_read_prefixed_environment(monkeypatch: pytest.MonkeyPatch, tmp_path) -> None:
    """DMPSEG_* variables set db, workers, the cap and comma-separated keys."""
    monkeypatch.setenv("DMPSEG_DB", str(tmp_path / "x.sqlite3"))
    monkeypatch.setenv("DMPSEG_WORKERS", "3")
    monkeypatch.setenv("DMPSEG_MAX_UPLOAD_MB", "5")
    monkeypatch.setenv("DMPSEG_API_KEYS", "a, b,,c")
    settings = Settings()
    assert settings.db == tmp_path / "x.sqlite3"
    assert (settings.workers, settings.max_upload_bytes) == (3, 5 * 1024 * 1024)
    assert settings.api_keys == ["a", "b", "c"]
    assert "api_keys" not in repr(settings)


def test_invalid_settings_are_refused(monkeypatch: pytest.MonkeyPatch) -> None:
    """Zero workers or a negative cap fail validation at start-up."""
    monkeypatch.setenv("DMPSEG_WORKERS", "0")
    with pytest.raises(ValidationError):
        Settings()
    monkeypatch.delenv("DMPSEG_WORKERS")
    with pytest.raises(ValidationError):
        Settings(max_upload_mb=-1)
