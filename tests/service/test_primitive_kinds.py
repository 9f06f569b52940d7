"""Primitive kinds over HTTP: rhythmic training, the demonstrations summary, rhythmic
rollouts and plots, and documents exported before kinds and demonstrations existed.

The app runs in process with its real worker pool; training and segmentation run there.
"""

from __future__ import annotations

import httpx
import numpy as np
import pytest

from service.outputs import plots
from tests.service.conftest import build_sequence_csv
from tests.service.demonstrations import RADIUS, RATE, circles_csv, line_csvs
from tests.service.test_plots import png_size

pytestmark = pytest.mark.anyio


async def _train(
    client: httpx.AsyncClient, name: str, files: list[tuple[str, bytes]], **fields: str
) -> httpx.Response:
    return await client.post(
        "/libraries/a/primitives",
        data={"name": name, **fields},
        files=[("demonstrations", (f, data, "text/csv")) for f, data in files],
    )


@pytest.fixture
async def library(client: httpx.AsyncClient) -> httpx.AsyncClient:
    """The client with an empty 2-DOF library ``a``."""
    assert (await client.post("/libraries", json={"name": "a", "dof": 2})).status_code == 201
    return client


async def test_a_trained_primitive_shows_its_kind_and_demonstrations(
    library: httpx.AsyncClient,
) -> None:
    """Three line demonstrations: discrete, n 3, their durations' mean/min/max, one unit
    each and a training residual per DOF, in the detail and the list."""
    files = line_csvs(3)
    response = await _train(library, "line", files)
    assert response.status_code == 201, response.text
    body = response.json()
    assert body["kind"] == "discrete" == body["parameters"]["kind"]
    summary = body["demonstrations"]
    assert summary["n"] == 3 and summary["repetitions"] == [1, 1, 1]
    durations = body["parameters"]["demonstrations"]["durations"]
    assert summary["duration"] == pytest.approx(
        {"mean": np.mean(durations), "min": min(durations), "max": max(durations)}
    )
    assert summary["duration"]["min"] <= summary["duration"]["mean"] <= summary["duration"]["max"]
    assert len(summary["residual"]) == 2 and all(r >= 0 for r in summary["residual"])
    # lines from rest to rest: no pause on the way, counted per demonstration
    assert body["parameters"]["demonstrations"]["inner_stops"] == [0, 0, 0]
    assert summary["pauses_inside"] is False
    # from rest to rest: start and end speeds near 0, one per demonstration in the document
    assert len(body["parameters"]["demonstrations"]["end_speeds"]) == 3
    assert summary["start_speed"] < 0.2 and summary["end_speed"] < 0.2
    listed = (await library.get("/libraries/a/primitives")).json()["items"]
    assert listed[0]["kind"] == "discrete" and listed[0]["demonstrations"] == summary


async def test_demonstrations_that_repeat_a_unit_train_a_rhythmic_primitive(
    library: httpx.AsyncClient,
) -> None:
    """Circles of 3, 4 and 5 cycles train a rhythmic primitive by default (period about
    1 s, the cycles counted per demonstration); kind=discrete a discrete one of whole
    demonstrations, kind=units a discrete one of the repeated unit (several per file)."""
    files = [(f"c{k}.csv", circles_csv(k, seed=k)) for k in (3, 4, 5)]
    rhythmic = await _train(library, "circle", files)
    assert rhythmic.status_code == 201, rhythmic.text
    body = rhythmic.json()
    assert body["kind"] == "rhythmic"
    assert body["demonstrations"]["repetitions"] == [3, 4, 5]
    assert body["demonstrations"]["duration"]["mean"] == pytest.approx(1.0, abs=0.05)
    discrete = await _train(library, "circles", files, kind="discrete")
    assert discrete.status_code == 201, discrete.text
    assert discrete.json()["kind"] == "discrete"
    assert discrete.json()["demonstrations"]["repetitions"] == [1, 1, 1]
    units = await _train(library, "circle-unit", files, kind="units")
    assert units.status_code == 201, units.text
    assert units.json()["kind"] == "discrete"
    repetitions = units.json()["demonstrations"]["repetitions"]
    assert len(repetitions) == 3 and min(repetitions) > 1


async def test_a_kind_outside_its_choices_is_a_422_naming_the_field(
    library: httpx.AsyncClient,
) -> None:
    """kind=spiral is a validation problem on body.kind."""
    response = await _train(library, "x", line_csvs(2), kind="spiral")
    assert response.status_code == 422
    assert ["body", "kind"] in [e["loc"] for e in response.json()["errors"]]


async def test_kind_rhythmic_on_demonstrations_without_a_unit_is_a_422(
    library: httpx.AsyncClient,
) -> None:
    """Lines repeat nothing: asking for a rhythmic primitive is a 422 saying so."""
    response = await _train(library, "x", line_csvs(3), kind="rhythmic")
    assert response.status_code == 422
    assert response.headers["content-type"] == "application/problem+json"
    assert "repeat no unit" in response.json()["detail"]


async def test_a_rhythmic_rollout_cycles_around_its_centre_at_its_period(
    library: httpx.AsyncClient,
) -> None:
    """By default one period around the nominal centre from the phase nearest the start;
    a goal moves the centre; cycles=2 gives two periods; cycles on a discrete primitive
    is a 422 naming the field."""
    files = [(f"c{k}.csv", circles_csv(k, seed=k)) for k in (3, 4, 5)]
    created = (await _train(library, "circle", files)).json()
    url = f"/libraries/a/primitives/{created['id']}/rollout"
    period = created["parameters"]["duration"]
    centre = np.asarray(created["parameters"]["goal"])
    one = (await library.post(url, json={"rate": RATE})).json()
    positions = np.asarray(one["positions"])
    assert len(positions) == round(period * RATE) + 1
    assert positions.mean(axis=0) == pytest.approx(centre, abs=0.1 * RADIUS)
    radius = np.linalg.norm(positions - centre, axis=1)
    assert radius == pytest.approx(np.full(len(radius), RADIUS), rel=0.15)
    start = np.array([1.0, 2.0 + RADIUS])  # a quarter of a cycle in, around the new centre
    moved = await library.post(
        url, json={"start": start.tolist(), "goal": [1.0, 2.0], "cycles": 2, "rate": RATE}
    )
    assert moved.status_code == 200, moved.text
    twice = np.asarray(moved.json()["positions"])
    assert len(twice) == round(2 * period * RATE) + 1
    assert twice.mean(axis=0) == pytest.approx([1.0, 2.0], abs=0.1 * RADIUS)
    assert twice[0] - [1.0, 2.0] == pytest.approx([0.0, RADIUS], abs=0.2 * RADIUS)
    line = (await _train(library, "line", line_csvs(3))).json()
    refused = await library.post(
        f"/libraries/a/primitives/{line['id']}/rollout", json={"cycles": 2}
    )
    assert refused.status_code == 422
    assert ["body", "cycles"] in [e["loc"] for e in refused.json()["errors"]]


async def test_a_rhythmic_primitive_plot_draws_its_cycles_over_the_template(
    library: httpx.AsyncClient,
) -> None:
    """The figure rolls the cycle out for as long as the template lasts (its 3 cycles);
    the PNG route draws it."""
    files = [(f"c{k}.csv", circles_csv(k, seed=k)) for k in (3, 4, 5)]
    created = (await _train(library, "circle", files)).json()
    figure = plots.primitive_figure(created["parameters"])
    assert figure.n_rollout == figure.n_template
    assert figure.cycles == pytest.approx(3.0, abs=0.2)
    image = await library.get(f"/libraries/a/primitives/{created['id']}/plot.png")
    assert image.status_code == 200 and png_size(image.content)[0] > 100


async def test_a_document_exported_before_kinds_and_demonstrations_still_imports(
    library: httpx.AsyncClient, helpers
) -> None:
    """A fresh export with kind and demonstrations deleted (version 1) imports as a
    discrete primitive without a summary, and it rolls out and segments."""
    ids = await helpers.import_trained_drawing_library(library, "draw")
    exported = (await library.get(f"/libraries/draw/primitives/{ids['line']}")).json()
    old = {k: v for k, v in exported.items() if k not in ("kind", "demonstrations")}
    old["parameters"] = {
        k: v for k, v in exported["parameters"].items() if k not in ("kind", "demonstrations")
    }
    old["parameters"]["version"] = 1
    await library.post("/libraries", json={"name": "old", "dof": 2})
    imported = await library.post("/libraries/old/primitives", json=old)
    assert imported.status_code == 201, imported.text
    body = imported.json()
    assert body["kind"] == "discrete" and body["demonstrations"] is None
    assert "demonstrations" not in body["parameters"]
    rollout = await library.post(f"/libraries/old/primitives/{body['id']}/rollout", json={})
    assert rollout.status_code == 200 and len(rollout.json()["positions"]) > 10
    accepted = await library.post(
        "/segmentations",
        data={"library": "old", "learn": "false"},
        files={"file": ("l.csv", build_sequence_csv(("line",), 2))},
    )
    job = await helpers.wait_for_job(library, accepted.headers["location"])
    assert job["status"] == "succeeded", job["error"]
    assert {s["primitive_id"] for s in job["result"]["segments"]} == {body["id"]}


async def test_a_recording_with_circles_segments_into_rhythmic_segments_and_plots(
    library: httpx.AsyncClient, helpers
) -> None:
    """A line then four circles, against line and a rhythmic circle primitive: the circles
    are circle segments with an amplitude per DOF and a period near 1 s, one run of them
    covers the circles, and the plot and segments.csv are served."""
    from fixtures.drawing import test_instances

    ids = await helpers.import_trained_drawing_library(library, "draw", ("line",))
    files = [(f"c{k}.csv", circles_csv(k, seed=k)) for k in (3, 4, 5)]
    response = await library.post(
        "/libraries/draw/primitives",
        data={"name": "circle"},
        files=[("demonstrations", (f, data, "text/csv")) for f, data in files],
    )
    circle = response.json()
    assert circle["kind"] == "rhythmic", response.text
    line = test_instances(1)["line"][0]
    rows = circles_csv(4, seed=9).decode().splitlines()[1:]
    loops = np.array([[float(v) for v in r.split(",")[1:]] for r in rows])
    positions = np.vstack([line - line[0], loops[1:] - loops[0] + line[-1] - line[0]])
    csv_rows = ["t,x,y"] + [f"{i / RATE:.4f},{x:.6f},{y:.6f}" for i, (x, y) in enumerate(positions)]
    accepted = await library.post(
        "/segmentations",
        data={"library": "draw", "learn": "false"},
        files={"file": ("loops.csv", ("\n".join(csv_rows) + "\n").encode())},
    )
    job = await helpers.wait_for_job(library, accepted.headers["location"], timeout=180)
    assert job["status"] == "succeeded", job["error"]
    result = job["result"]
    segments = result["segments"]
    assert segments[0]["primitive_id"] == ids["line"]
    loops_segments = [s for s in segments if s["primitive_id"] == circle["id"]]
    assert loops_segments and segments[-1]["primitive_id"] == circle["id"]
    for seg in loops_segments:
        assert len(seg["amplitude"]) == 2
        assert 1 / seg["tau"] == pytest.approx(1.0, rel=0.2)
    (run,) = [r for r in result["runs"] if r["primitive_id"] == circle["id"]]
    assert run["count"] == len(loops_segments) and run["end"] == result["n_samples"]
    plot = await library.get(f"/segmentations/{job['id']}/plot.png")
    assert plot.status_code == 200 and png_size(plot.content)[0] > 100
    table = await library.get(f"/segmentations/{job['id']}/segments.csv")
    assert table.status_code == 200 and len(table.text.splitlines()) == len(segments) + 1


async def test_dof_groups_train_a_primitive_whose_groups_keep_their_own_phase(
    library: httpx.AsyncClient,
) -> None:
    """dof_groups=0;1 is stored in the parameters; groups that leave a DOF out, and text
    that is not DOF indexes, are 422 problems naming the problem."""
    response = await _train(library, "line", line_csvs(3), dof_groups="0;1", kind="discrete")
    assert response.status_code == 201, response.text
    assert response.json()["parameters"]["dof_groups"] == [[0], [1]]
    partial = await _train(library, "x", line_csvs(3), dof_groups="0", kind="discrete")
    assert partial.status_code == 422
    assert partial.headers["content-type"] == "application/problem+json"
    assert "dof_groups" in partial.json()["detail"]
    malformed = await _train(library, "y", line_csvs(3), dof_groups="left;right")
    assert malformed.status_code == 422
    assert ["body", "dof_groups"] in [e["loc"] for e in malformed.json()["errors"]]
