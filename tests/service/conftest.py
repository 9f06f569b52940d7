"""Shared fixtures: a fresh SQLite file per test, the app with its lifespan, primitives."""

from __future__ import annotations

from collections.abc import AsyncIterator, Callable
from pathlib import Path
from typing import Any

import httpx
import numpy as np
import pytest

from engine.primitives.primitive import Primitive
from service.api.app import create_app
from service.settings import Settings


@pytest.fixture
def anyio_backend() -> str:
    return "asyncio"


@pytest.fixture
def make_settings(tmp_path: Path) -> Callable[..., Settings]:
    """Settings on a fresh database in ``tmp_path``; keyword arguments override."""

    def build(**overrides: Any) -> Settings:
        values: dict[str, Any] = {
            "db": tmp_path / "dmpseg.sqlite3",
            "workers": 1,
            "seed_libraries": False,
        }
        values.update(overrides)
        return Settings(**values)

    return build


class RunningApp:
    """An app whose lifespan runs, with an httpx client talking to it in-process."""

    def __init__(self, settings: Settings) -> None:
        self.settings = settings
        self.app = create_app(settings)

    async def __aenter__(self) -> httpx.AsyncClient:
        self._lifespan = self.app.router.lifespan_context(self.app)
        await self._lifespan.__aenter__()
        transport = httpx.ASGITransport(app=self.app)
        self.client = httpx.AsyncClient(transport=transport, base_url="http://127.0.0.1")
        return self.client

    async def __aexit__(self, *exc: object) -> None:
        await self.client.aclose()
        await self._lifespan.__aexit__(None, None, None)


@pytest.fixture
async def client(make_settings: Callable[..., Settings]) -> AsyncIterator[httpx.AsyncClient]:
    """A client on an app with an empty database and one worker."""
    async with RunningApp(make_settings()) as c:
        yield c


def build_primitive(
    dof: int = 2, *, name: str = "line", n_basis: int = 5, seed: int = 0
) -> Primitive:
    """A valid primitive built from its fields (no training)."""
    rng = np.random.default_rng(seed)
    t = np.linspace(0.0, 1.0, 50)[:, None]
    return Primitive(
        name=name,
        weights=rng.normal(size=(n_basis, dof)),
        delta_g=np.ones(dof),
        scaled=np.ones(dof, dtype=bool),
        duration=1.0,
        goal=np.ones(dof),
        start=np.zeros(dof),
        noise=np.full(dof, 1e-3),
        template=np.repeat(t, dof, axis=1),
        template_dt=0.02,
    )


def build_csv(dof: int = 2, n: int = 200, rate: float = 100.0) -> bytes:
    """A small CSV with columns t,x,y[,z] of a smooth movement."""
    names = ["x", "y", "z"][:dof]
    t = np.arange(n) / rate
    rows = ["t," + ",".join(names)]
    for ti in t:
        values = [np.sin(ti * (k + 1)) * 0.1 for k in range(dof)]
        rows.append(f"{ti:.4f}," + ",".join(f"{v:.6f}" for v in values))
    return ("\n".join(rows) + "\n").encode()


@pytest.fixture
def make_primitive() -> Callable[..., Primitive]:
    """``make_primitive(dof, name=...)``: a valid primitive built from its fields."""
    return build_primitive


@pytest.fixture
def make_csv() -> Callable[..., bytes]:
    """``make_csv(dof, n, rate)``: a small CSV recording."""
    return build_csv


def build_sequence_csv(
    names: tuple[str, ...] = ("line", "semicircle-up", "squiggle-h"), seed: int = 1
) -> bytes:
    """A drawing recording (t,x,y at 100 Hz) joining held-out fixture instances end to end."""
    from fixtures.drawing import DT, test_instances

    pieces = test_instances(seed)
    joined = [np.zeros((1, 2))]
    for name in names:
        piece = pieces[name][0]
        joined.append(piece[1:] - piece[0] + joined[-1][-1])
    positions = np.vstack(joined)
    rows = ["t,x,y"] + [f"{i * DT:.4f},{x:.6f},{y:.6f}" for i, (x, y) in enumerate(positions)]
    return ("\n".join(rows) + "\n").encode()


@pytest.fixture
def drawing_csv() -> bytes:
    """A three-segment 2D drawing recording as CSV bytes."""
    return build_sequence_csv()


async def import_trained_drawing_library(
    client: httpx.AsyncClient,
    name: str = "draw",
    primitives: tuple[str, ...] = ("line", "semicircle-up", "squiggle-h"),
) -> dict:
    """Create a 2-DOF library and import primitives trained from the drawing fixture."""
    import engine
    from fixtures.drawing import library_demonstrations

    demonstrations, dt = library_demonstrations(0)
    await client.post("/libraries", json={"name": name, "dof": 2})
    ids = {}
    for primitive_name in primitives:
        trained = engine.train_primitive(demonstrations[primitive_name], dt, name=primitive_name)
        response = await client.post(
            f"/libraries/{name}/primitives",
            json={"name": primitive_name, "parameters": trained.to_dict()},
        )
        ids[primitive_name] = response.json()["id"]
    return ids


async def wait_for_job(client: httpx.AsyncClient, url: str, timeout: float = 90.0) -> dict:
    """Poll a segmentation until it succeeded or failed."""
    import asyncio
    import time

    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        body = (await client.get(url)).json()
        if body["status"] in ("succeeded", "failed"):
            return body
        await asyncio.sleep(0.1)
    raise TimeoutError(f"{url} did not finish in {timeout} s")


async def wait_ready(client: httpx.AsyncClient, timeout: float = 60.0) -> httpx.Response:
    """Poll ``/ready`` until it answers 200 (the workers are warm); its last answer."""
    import asyncio
    import time

    deadline = time.monotonic() + timeout
    while True:
        response = await client.get("/ready")
        if response.status_code == 200 or time.monotonic() > deadline:
            return response
        await asyncio.sleep(0.1)


@pytest.fixture
def helpers() -> Any:
    """Async helpers shared by the API tests."""

    class Helpers:
        running_app = RunningApp
        import_trained_drawing_library = staticmethod(import_trained_drawing_library)
        wait_for_job = staticmethod(wait_for_job)
        wait_ready = staticmethod(wait_ready)

    return Helpers


def build_mcap(positions: np.ndarray, rate: float = 100.0, topic: str = "hand") -> bytes:
    """An MCAP of JSON messages ``{"x", "y", "z"}`` on one topic, one per sample."""
    import io
    import json

    from mcap.writer import Writer

    buffer = io.BytesIO()
    writer = Writer(buffer)
    writer.start(profile="", library="dmpseg service tests")
    schema = writer.register_schema("Hand", "jsonschema", b'{"type": "object"}')
    channel = writer.register_channel(topic, "json", schema)
    t0 = 1_700_000_000_000_000_000
    for i, point in enumerate(positions):
        stamp = t0 + int(round(i * 1e9 / rate))
        payload = dict(zip(("x", "y", "z"), (float(v) for v in point), strict=False))
        writer.add_message(
            channel, log_time=stamp, publish_time=stamp, data=json.dumps(payload).encode()
        )
    writer.finish()
    return buffer.getvalue()


@pytest.fixture
def make_mcap() -> Callable[..., bytes]:
    """``make_mcap(positions (n, 3), rate)``: MCAP bytes of JSON position messages."""
    return build_mcap
