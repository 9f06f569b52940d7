"""The page at `/` in a real headless Chromium, against a real `dmpseg serve` subprocess.

Uses Debian's ``chromium`` (``/usr/bin/chromium``) through the ``playwright`` package;
Playwright's own browser download is not used. Without either, the tests are skipped
with the reason. The server runs with an API key, so the page has to ask for it.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import httpx
import pytest

from service.client.local_server import free_port, serve_command, stop, wait_healthy
from tests.service.test_e2e_server import ROOT
from tests.service.test_plots import png_size

KEY = "page-secret-key"
CHROMIUM_ARGS = [
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--no-first-run",
    "--disable-quic",
]
SAMPLES = ROOT / "fixtures" / "samples"
JOB_TIMEOUT_MS = 120_000


def _chromium() -> str:
    """The browser binary, or skip the module saying what is missing."""
    path = os.environ.get("DMPSEG_CHROMIUM") or shutil.which("chromium") or "/usr/bin/chromium"
    if not Path(path).is_file():
        pytest.skip(f"no Chromium at {path} (apt-get install chromium; .ci/run does this)")
    return path


@pytest.fixture(scope="module")
def server(tmp_path_factory: pytest.TempPathFactory) -> Iterator[str]:
    """`dmpseg serve` on a free loopback port, fresh DB, seeded libraries, an API key."""
    directory = tmp_path_factory.mktemp("page")
    port = free_port()
    env = {**os.environ, "DMPSEG_API_KEYS": KEY, "PYTHONPATH": str(ROOT)}
    env.pop("DMPSEG_SEED_LIBRARIES", None)
    process = subprocess.Popen(
        serve_command(port, directory / "db.sqlite3", 2),
        cwd=ROOT,
        env=env,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    base = f"http://127.0.0.1:{port}"
    try:
        wait_healthy(base, process, timeout=120.0)
        yield base
    finally:
        stop(process)


@pytest.fixture(scope="module")
def browser() -> Iterator[Any]:
    """Headless Chromium driven by Playwright (skipped when either is missing)."""
    sync_api = pytest.importorskip("playwright.sync_api", reason="playwright is not installed")
    executable = _chromium()
    with sync_api.sync_playwright() as playwright:
        launched = playwright.chromium.launch(
            executable_path=executable, args=CHROMIUM_ARGS, headless=True
        )
        yield launched
        launched.close()


@pytest.fixture
def api(server: str) -> Iterator[httpx.Client]:
    """A client with the key, to set up and check state beside the page."""
    with httpx.Client(base_url=server, headers={"authorization": f"Bearer {KEY}"}) as client:
        yield client


@pytest.fixture
def page(browser: Any, server: str) -> Iterator[Any]:
    """A fresh page (empty local storage) on `/`, past the key prompt; fails on JS errors."""
    context = browser.new_context(viewport={"width": 1400, "height": 1000})
    page = context.new_page()
    errors: list[str] = []
    page.on("pageerror", lambda exc: errors.append(str(exc)))
    page.goto(server + "/")
    page.wait_for_selector("#key-panel:not([hidden])")
    assert page.locator("#app").is_hidden()
    page.fill("#api-key", KEY)
    page.click("#key-form button[type=submit]")
    page.wait_for_selector("body[data-ready=true]")
    yield page
    context.close()
    assert errors == []


def _select_library(page: Any, name: str, n_primitives: int) -> None:
    """Choose a library and wait until each of its primitives shows a loaded thumbnail."""
    page.select_option("#library", name)
    page.wait_for_function(
        """n => {
          const imgs = [...document.querySelectorAll('#primitives .card img')];
          return imgs.length === n && imgs.every(i => i.complete && i.naturalWidth > 0);
        }""",
        arg=n_primitives,
    )


def _delete_primitive(page: Any, name: str) -> None:
    """Delete a primitive from its card, accepting the confirmation."""
    before = page.locator("#primitives .card").count()
    page.once("dialog", lambda dialog: dialog.accept())
    card = page.locator("#primitives .card").filter(has=page.locator(".name", has_text=name))
    card.get_by_role("button", name="delete").click()
    page.wait_for_function(
        "n => document.querySelectorAll('#primitives .card').length === n", arg=before - 1
    )


def _demonstration_files(directory: Path, name: str, count: int = 3) -> list[Path]:
    """A few demonstrations of a drawing primitive as t,x,y CSV files."""
    from fixtures.drawing import DT, library_demonstrations

    demonstrations, _ = library_demonstrations(0)
    paths = []
    for i, demo in enumerate(demonstrations[name][:count]):
        rows = ["t,x,y"] + [f"{k * DT:.4f},{x:.6f},{y:.6f}" for k, (x, y) in enumerate(demo)]
        path = directory / f"{name}-{i}.csv"
        path.write_text("\n".join(rows) + "\n")
        paths.append(path)
    return paths


def _two_topic_mcap(path: Path) -> Path:
    """An MCAP with two 3-DOF JSON position topics, so the reader needs a choice."""
    import json as json_module

    from mcap.writer import Writer

    with path.open("wb") as stream:
        writer = Writer(stream)
        writer.start(profile="", library="dmpseg page test")
        schema = writer.register_schema("Point", "jsonschema", b'{"type": "object"}')
        channels = [writer.register_channel(t, "json", schema) for t in ("/left", "/right")]
        for i in range(200):
            stamp = 1_700_000_000_000_000_000 + i * 10_000_000
            for k, channel in enumerate(channels):
                point = {"x": 0.001 * i, "y": 0.1 * k, "z": 0.0005 * i}
                data = json_module.dumps(point).encode()
                writer.add_message(channel, log_time=stamp, publish_time=stamp, data=data)
        writer.finish()
    return path


def test_library_view_adds_and_deletes_primitives_and_shows_problems(
    page: Any, api: httpx.Client, tmp_path: Path
) -> None:
    """In a new library: a bad upload shows the problem's title and detail; a file with
    two topics asks which one, and the job's failure (wrong DOF) is shown as its problem;
    a primitive trained from demonstration files appears with a thumbnail; deleting
    removes it."""
    assert api.post("/libraries", json={"name": "scratch", "dof": 2}).status_code == 201
    page.reload()
    page.wait_for_selector("body[data-ready=true]")  # the key is remembered
    _select_library(page, "scratch", 0)

    page.set_input_files(
        "#recording-file",
        files=[
            {
                "name": "noise.bin",
                "mimeType": "application/octet-stream",
                "buffer": os.urandom(2048),
            }
        ],
    )
    page.wait_for_selector("#error:not([hidden])")
    assert page.inner_text("#error-title").strip()
    assert page.inner_text("#error-detail").strip()
    assert "Traceback" not in page.inner_text("#error")

    page.set_input_files("#recording-file", str(_two_topic_mcap(tmp_path / "two.mcap")))
    page.wait_for_selector("#stream-row:not([hidden])")
    assert page.locator("#stream option").all_inner_texts()[0].startswith("/left")
    page.select_option("#stream", "/right")
    page.click("#segment-button")  # a 3-DOF stream against a 2-DOF library: the job fails
    page.wait_for_function("() => /freedom/.test(document.getElementById('error').textContent)")
    assert page.inner_text("#error-title").strip()

    page.fill("#primitive-name", "line")
    page.set_input_files(
        "#demonstrations", [str(p) for p in _demonstration_files(tmp_path, "line")]
    )
    page.click("#add-primitive button[type=submit]")
    _select_library(page, "scratch", 1)
    assert page.inner_text("#primitives .card .name") == "line"
    assert [p["name"] for p in api.get("/libraries/scratch/primitives").json()["items"]] == ["line"]

    _delete_primitive(page, "line")
    assert api.get("/libraries/scratch/primitives").json()["total"] == 0


def test_upload_segment_rename_and_screenshot(page: Any, api: httpx.Client, tmp_path: Path) -> None:
    """With one primitive deleted from drawing-2d, the bundled sample segments with
    learning on: the table lists the true primitives and one learned one where the deleted
    one was (learned at its first occurrence, recognised at its second, after two other
    movements); renaming it shows the new name in the table and the library; the
    screenshot is a real PNG."""
    truth = json.loads((SAMPLES / "drawing_sequence.truth.json").read_text())
    missing = "squiggle-long"
    total = api.get("/libraries/drawing-2d/primitives").json()["total"]
    _select_library(page, "drawing-2d", total)
    _delete_primitive(page, missing)

    page.set_input_files("#recording-file", str(SAMPLES / "drawing_sequence.csv"))
    page.wait_for_selector("#segment-button:not([disabled])")
    assert page.locator("#stream-row").is_hidden()  # one stream: nothing to pick
    assert page.is_checked("#learn")
    page.click("#segment-button")
    page.wait_for_selector("#segments tbody tr", timeout=JOB_TIMEOUT_MS)
    page.wait_for_function(
        "() => { const img = document.getElementById('plot');"
        " return img.complete && img.naturalWidth > 0; }"
    )
    names = [cell.strip() for cell in page.locator("#segments td.primitive").all_inner_texts()]
    learned = {n for n in names if n.endswith(" (new)")}
    assert len(learned) == 1, names
    (learned_label,) = learned
    assert names == [learned_label if t == missing else t for t in truth["labels"]]

    rendered = page.get_attribute("#plot", "data-rendered")
    rename = page.locator("#learned input.rename")
    assert rename.count() == 1 and rename.input_value() == learned_label.removesuffix(" (new)")
    rename.fill("zigzag")
    page.locator("#learned button[type=submit]").click()
    page.wait_for_function(
        "() => [...document.querySelectorAll('#segments td.primitive')]"
        ".some(td => td.textContent === 'zigzag (new)')"
    )
    page.wait_for_function(  # the plot is fetched again, with the new name
        "n => document.getElementById('plot').dataset.rendered !== n", arg=rendered
    )
    assert page.locator("#primitives .card .name", has_text="zigzag").count() == 1
    listed = api.get("/libraries/drawing-2d/primitives").json()["items"]
    assert "zigzag" in {p["name"] for p in listed}
    assert page.locator("#error").is_hidden()

    shot = tmp_path / "page.png"
    page.screenshot(path=str(shot), full_page=True)
    width, height = png_size(shot.read_bytes())
    assert width == 1400 and height > 1000
    assert shot.stat().st_size > 50_000


def test_reading_fields_split_a_gap_and_bound_the_pieces(
    page: Any, api: httpx.Client, tmp_path: Path
) -> None:
    """With max gap, split and a longest piece set on the page, a recording with a 1 s
    hole segments in two parts (shown under the result) and the job kept the window."""
    from tests.service.test_reader_fields import gapped_csv

    total = api.get("/libraries/drawing-2d/primitives").json()["total"]
    _select_library(page, "drawing-2d", total)
    recording = tmp_path / "gap.csv"
    recording.write_bytes(gapped_csv(1.0))
    page.click("#reading summary")
    page.fill("#max-gap", "0.5")
    page.check("#split")
    page.fill("#max-duration", "2.5")
    page.set_input_files("#recording-file", str(recording))
    page.wait_for_selector("#segment-button:not([disabled])")
    page.click("#segment-button")
    page.wait_for_selector("#parts:not([hidden])", timeout=JOB_TIMEOUT_MS)
    assert page.inner_text("#parts").startswith("2 parts")
    job_id = api.get("/segmentations", params={"limit": 1}).json()["items"][0]["id"]
    result = api.get(f"/segmentations/{job_id}").json()["result"]
    assert len(result["gaps"]) == 1
    assert max(s["t_end"] - s["t_start"] for s in result["segments"]) <= 2.5 * 1.2


def test_confidence_uncertain_segments_runs_and_primitive_kinds_are_shown(
    page: Any, api: httpx.Client
) -> None:
    """With min confidence 1 on the page, the bundled sample's table shows each segment's
    confidence and runner-up and flags the uncertain ones as the job does; the runs are
    listed; the cards show each primitive's kind and training residual."""
    total = api.get("/libraries/drawing-2d/primitives").json()["total"]
    _select_library(page, "drawing-2d", total)
    cards = page.locator("#primitives .card .kind").all_inner_texts()
    assert cards and all(text.endswith("discrete") for text in cards)
    details = page.locator("#primitives .card .demonstrations").all_inner_texts()
    assert all("residual" in text for text in details)
    page.fill("#min-confidence", "1")
    page.set_input_files("#recording-file", str(SAMPLES / "drawing_sequence.csv"))
    page.wait_for_selector("#segment-button:not([disabled])")
    page.click("#segment-button")
    page.wait_for_selector("#segments tbody tr", timeout=JOB_TIMEOUT_MS)
    job_id = api.get("/segmentations", params={"limit": 1}).json()["items"][0]["id"]
    result = api.get(f"/segmentations/{job_id}").json()["result"]
    segments = result["segments"]
    shown = page.locator("#segments td.confidence").all_inner_texts()
    assert shown == [f"{s['confidence']:.2f}" for s in segments]
    flags = page.locator("#segments td.flag").all_inner_texts()
    assert flags == ["uncertain" if s["uncertain"] else "" for s in segments]
    assert any(s["uncertain"] for s in segments)
    assert page.locator("#segments tr.uncertain").count() == sum(s["uncertain"] for s in segments)
    runner_ups = page.locator("#segments td.runner-up").all_inner_texts()
    assert runner_ups == [s["runner_up_name"] for s in segments]
    assert page.locator("#runs li").count() == len(result["runs"])
    first = result["runs"][0]
    assert page.inner_text("#runs li").startswith(f"{first['primitive_name']} ×{first['count']}")
