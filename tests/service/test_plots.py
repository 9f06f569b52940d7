"""Plots: what the figures draw, valid PNG/SVG over the API and the CLI, the page's files."""

from __future__ import annotations

import struct
import xml.etree.ElementTree as ET
from collections.abc import Callable
from pathlib import Path
from typing import Any

import httpx
import numpy as np
import pytest

from service.api.routes.page import STATIC_DIR
from service.outputs import plots
from service.settings import Settings

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
SVG_NS = "{http://www.w3.org/2000/svg}"


def png_size(data: bytes) -> tuple[int, int]:
    """Width and height from a PNG's IHDR chunk (after checking the signature)."""
    assert data[:8] == PNG_SIGNATURE
    assert data[12:16] == b"IHDR"
    return struct.unpack(">II", data[16:24])


def svg_segment_groups(data: bytes) -> list[str]:
    """Ids of the shaded segment spans in an SVG (matplotlib writes a patch's gid as id)."""
    root = ET.fromstring(data)
    assert root.tag == f"{SVG_NS}svg"
    return [g.get("id") for g in root.iter(f"{SVG_NS}g") if g.get("id", "").startswith("segment-")]


def segment_spans(plot: plots.SegmentationPlot) -> list[Any]:
    """The shaded spans on the time axes."""
    return [p for p in plot.time_axes.patches if (p.get_gid() or "").startswith("segment-")]


def _segments(bounds: list[int], learned: tuple[bool, ...]) -> list[dict[str, Any]]:
    return [
        {
            "start": a,
            "end": b,
            "primitive_id": i % 2,
            "primitive_name": f"p{i % 2}",
            "learned": learned[i],
            "score": -0.5,
        }
        for i, (a, b) in enumerate(zip(bounds, bounds[1:], strict=False))
    ]


def _positions(n: int, dof: int) -> np.ndarray:
    t = np.linspace(0, 3, n)[:, None]
    return np.sin(t * np.arange(1, dof + 1)) * 0.1


@pytest.mark.parametrize(("dof", "n_axes"), [(1, 1), (2, 2), (3, 3), (5, 1)])
def test_segmentation_figure_shades_one_span_per_segment(dof: int, n_axes: int) -> None:
    """One shaded span and one label per segment, a cut line between neighbours, and a
    path panel for 2 DOF (two projections for 3 DOF, none otherwise)."""
    segments = _segments([0, 100, 180, 300], (False, True, False))
    plot = plots.segmentation_figure(
        _positions(300, dof), 0.01, segments, candidates=np.array([50, 100, 180, 250])
    )
    assert len(segment_spans(plot)) == plot.n_spans == 3
    assert plot.n_cuts == 2 and plot.n_candidates == 4
    assert plot.labels == ("p0", "p1 (new)", "p0")
    assert len(plot.figure.axes) == n_axes
    spans = segment_spans(plot)
    assert spans[1].get_facecolor() != spans[0].get_facecolor()  # coloured by primitive
    assert spans[2].get_facecolor() == spans[0].get_facecolor()


def test_uncertain_segments_are_hatched_and_labels_carry_the_confidence() -> None:
    """A label is the primitive's name and confidence ("p0 0.97"); only the uncertain
    segment gets a hatched overlay; a segment without a confidence keeps its bare name."""
    segments = _segments([0, 100, 180, 300], (False, True, False))
    segments[0]["confidence"], segments[1]["confidence"] = 0.97, 0.41
    segments[1]["uncertain"] = True
    plot = plots.segmentation_figure(_positions(300, 2), 0.01, segments)
    assert plot.labels == ("p0 0.97", "p1 (new) 0.41", "p0")
    assert plot.uncertain == (1,)
    hatched = [p for p in plot.time_axes.patches if (p.get_gid() or "").startswith("uncertain-")]
    assert [p.get_gid() for p in hatched] == ["uncertain-1"]
    assert hatched[0].get_hatch() == "///" and not hatched[0].get_fill()
    svg = plots.render(plot.figure, "svg")
    assert svg_segment_groups(svg) == ["segment-0", "segment-1", "segment-2"]


def test_runs_of_several_segments_are_bracketed_with_their_count() -> None:
    """A run of three segments gets a bracket labelled "p0 ×3" above the axes; runs of
    one segment are not marked."""
    segments = _segments([0, 50, 100, 150, 300], (False, False, False, False))
    for seg in segments[:3]:
        seg["primitive_id"], seg["primitive_name"] = 0, "p0"
    runs = [
        {"start": 0, "end": 150, "primitive_name": "p0", "first": 0, "count": 3},
        {"start": 150, "end": 300, "primitive_name": "p1", "first": 3, "count": 1},
    ]
    plot = plots.segmentation_figure(_positions(300, 1), 0.01, segments, runs=runs)
    assert plot.runs == ("p0 ×3",)
    brackets = [line for line in plot.time_axes.lines if line.get_gid() == "run"]
    assert len(brackets) == 1
    assert list(brackets[0].get_xdata()) == pytest.approx([0.0, 0.0, 1.5, 1.5])
    texts = [t.get_text() for t in plot.time_axes.texts]
    assert "p0 ×3" in texts
    assert plots.render(plot.figure, "png")[:8] == PNG_SIGNATURE


def test_png_and_svg_renders_are_valid_and_keep_every_span() -> None:
    """PNG has the PNG signature and the figure's size in pixels; the SVG parses and holds
    one segment group per segment."""
    segments = _segments([0, 60, 140, 200, 260], (False,) * 4)
    plot = plots.segmentation_figure(_positions(260, 2), 0.01, segments)
    width, height = png_size(plots.render(plot.figure, "png"))
    assert (width, height) == (1300, 500)
    svg = plots.render(plot.figure, "svg")
    assert svg_segment_groups(svg) == [f"segment-{i}" for i in range(4)]
    with pytest.raises(ValueError, match="unknown image format"):
        plots.render(plot.figure, "gif")  # type: ignore[arg-type]


def test_primitive_figure_draws_the_rollout_over_its_template(
    make_primitive: Callable[..., Any],
) -> None:
    """The nominal rollout (duration / template_dt + 1 samples) is drawn with the stored
    template; a 2-DOF primitive also gets a path panel."""
    primitive = make_primitive(2)
    plot = plots.primitive_figure(primitive.to_dict())
    assert plot.n_rollout == round(primitive.duration / primitive.template_dt) + 1
    assert plot.n_template == len(primitive.template)
    assert len(plot.figure.axes) == 2
    width, height = png_size(plots.render(plot.figure, "png"))
    assert width > 500 and height > 200


def test_renamed_primitives_take_their_current_name() -> None:
    """Segments whose primitive id is known get its current name; others keep theirs."""
    segments = _segments([0, 10, 20], (True, False))
    out = plots.renamed(segments, {0: "loop"})
    assert [s["primitive_name"] for s in out] == ["loop", "p1"]
    assert plots.segment_label(out[0]) == "loop (new)"


async def _segment(client: httpx.AsyncClient, helpers: Any, data: bytes) -> dict:
    response = await client.post(
        "/segmentations", data={"library": "draw"}, files={"file": ("seq.csv", data)}
    )
    assert response.status_code == 202, response.text
    job = await helpers.wait_for_job(client, response.headers["location"])
    assert job["status"] == "succeeded", job["error"]
    return job


@pytest.mark.anyio
async def test_segmentation_plot_endpoints_return_png_and_svg(
    client: httpx.AsyncClient, drawing_csv: bytes, helpers: Any
) -> None:
    """A finished job's plot.png is a PNG of 1300×500 px and its plot.svg has one shaded
    group per segment of the result."""
    await helpers.import_trained_drawing_library(client)
    job = await _segment(client, helpers, drawing_csv)
    png = await client.get(f"/segmentations/{job['id']}/plot.png")
    assert png.status_code == 200 and png.headers["content-type"] == "image/png"
    assert png_size(png.content) == (1300, 500) and len(png.content) > 20_000
    svg = await client.get(f"/segmentations/{job['id']}/plot.svg")
    assert svg.status_code == 200 and svg.headers["content-type"].startswith("image/svg+xml")
    n_segments = len(job["result"]["segments"])
    assert svg_segment_groups(svg.content) == [f"segment-{i}" for i in range(n_segments)]


@pytest.mark.anyio
async def test_plot_shows_the_current_name_of_a_renamed_learned_primitive(
    client: httpx.AsyncClient, drawing_csv: bytes, helpers: Any
) -> None:
    """After a learned primitive is renamed, its job's plot is drawn again with the new
    name: the PNG (deterministic for the same picture) changes once, then stays."""
    await helpers.import_trained_drawing_library(client, primitives=("line", "semicircle-up"))
    job = await _segment(client, helpers, drawing_csv)
    (learned,) = job["result"]["learned_primitives"]
    url = f"/segmentations/{job['id']}/plot.png"
    before = (await client.get(url)).content
    assert before == (await client.get(url)).content
    patched = await client.patch(f"/libraries/draw/primitives/{learned}", json={"name": "zigzag"})
    assert patched.status_code == 200, patched.text
    after = (await client.get(url)).content
    assert after != before and after == (await client.get(url)).content


@pytest.mark.anyio
async def test_plots_of_unknown_or_failed_jobs_are_problems(
    client: httpx.AsyncClient, make_csv: Callable[..., bytes], helpers: Any
) -> None:
    """An unknown job is 404 and a failed one 409, both as problem+json."""
    missing = await client.get("/segmentations/nope/plot.png")
    assert missing.status_code == 404
    assert missing.headers["content-type"] == "application/problem+json"
    await client.post("/libraries", json={"name": "a", "dof": 2})
    uploaded = await client.post("/recordings", files={"file": ("r.csv", make_csv(2))})
    response = await client.post(
        "/segmentations",
        data={"library": "a", "recording": uploaded.json()["id"], "columns": "x,q"},
    )
    job = await helpers.wait_for_job(client, response.headers["location"])
    assert job["status"] == "failed"
    conflict = await client.get(f"/segmentations/{job['id']}/plot.svg")
    assert conflict.status_code == 409
    assert conflict.json()["type"].endswith("/segmentation-not-finished")
    assert conflict.json()["title"] and conflict.json()["detail"]


@pytest.mark.anyio
async def test_primitive_plot_is_a_png_and_unknown_ids_are_404(
    client: httpx.AsyncClient, make_primitive: Callable[..., Any]
) -> None:
    """An imported primitive's plot.png is a PNG; a missing primitive or library is 404."""
    await client.post("/libraries", json={"name": "a", "dof": 2})
    created = await client.post(
        "/libraries/a/primitives", json={"name": "p", "parameters": make_primitive(2).to_dict()}
    )
    assert created.status_code == 201, created.text
    image = await client.get(f"/libraries/a/primitives/{created.json()['id']}/plot.png")
    assert image.status_code == 200 and image.headers["content-type"] == "image/png"
    width, height = png_size(image.content)
    assert width >= 600 and height >= 250
    assert (await client.get("/libraries/a/primitives/999/plot.png")).status_code == 404
    assert (await client.get("/libraries/zz/primitives/1/plot.png")).status_code == 404


@pytest.mark.anyio
async def test_page_loads_without_a_key_but_its_api_calls_need_one(
    make_settings: Callable[..., Settings], helpers: Any
) -> None:
    """With keys set, / and /static/* answer without a key; the API and plots still 401."""
    async with helpers.running_app(make_settings(api_keys=["k"])) as client:
        page = await client.get("/")
        assert page.status_code == 200 and page.headers["content-type"].startswith("text/html")
        assert '<script src="/static/app.js"' in page.text
        for name in ("app.js", "style.css"):
            assert (await client.get(f"/static/{name}")).status_code == 200
        assert (await client.get("/static/../libraries")).status_code in (401, 404)
        assert (await client.get("/libraries")).status_code == 401
        assert (await client.get("/segmentations/x/plot.png")).status_code == 401
        keyed = await client.get("/segmentations/x/plot.png", headers={"authorization": "Bearer k"})
        assert keyed.status_code == 404


def test_page_fetches_nothing_from_the_internet() -> None:
    """The page's files reference no external URL (no CDN, no web fonts)."""
    for path in STATIC_DIR.iterdir():
        text = path.read_text()
        assert "http://" not in text and "https://" not in text, path.name


def test_cli_segment_writes_the_plot(tmp_path: Path, drawing_csv: bytes) -> None:
    """`dmpseg segment --plot out.png` writes a PNG, `--plot out.svg` an SVG."""
    from service.cli import main

    recording = tmp_path / "seq.csv"
    recording.write_bytes(drawing_csv)
    db = str(tmp_path / "cli.sqlite3")
    assert main(["library", "create", "draw", "--dof", "2", "--db", db]) == 0
    for suffix in ("png", "svg"):
        out = tmp_path / "plots" / f"out.{suffix}"
        code = main(
            ["segment", str(recording), "--library", "draw", "--db", db, "--plot", str(out)]
        )
        assert code == 0
        data = out.read_bytes()
        if suffix == "png":
            assert png_size(data) == (1300, 500)
        else:
            assert svg_segment_groups(data)
