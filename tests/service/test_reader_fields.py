"""Reader fields (max_gap, split, time_range) and the segment window over HTTP."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from tests.service.conftest import build_sequence_csv

TURTLEBOT = Path(__file__).resolve().parents[3] / "shared/data/mcap/evo_nav2_turtlebot.mcap"
pytestmark = pytest.mark.anyio

needs_turtlebot = pytest.mark.skipif(
    not TURTLEBOT.exists(), reason=f"the shared TurtleBot MCAP is absent ({TURTLEBOT.name})"
)


def gapped_csv(hole_s: float = 1.0) -> bytes:
    """The drawing sequence with the clock jumping ``hole_s`` seconds in its middle."""
    rows = build_sequence_csv().decode().splitlines()
    header, data = rows[0], rows[1:]
    half = len(data) // 2
    out = [header]
    for i, row in enumerate(data):
        t, x, y = row.split(",")
        shift = hole_s if i >= half else 0.0
        out.append(f"{float(t) + shift:.4f},{x},{y}")
    return ("\n".join(out) + "\n").encode()


def assert_names_field(response, field: str) -> None:
    assert response.status_code == 422, response.text
    body = response.json()
    assert response.headers["content-type"].startswith("application/problem+json")
    assert field in body["detail"]


@needs_turtlebot
async def test_turtlebot_gap_problem_names_the_http_fields(client) -> None:
    """The /odom dropout is refused with a detail naming max_gap and split=true."""
    response = await client.post(
        "/recordings",
        data={"topic": "/odom"},
        files={"file": ("bot.mcap", TURTLEBOT.read_bytes())},
    )
    assert response.status_code == 422
    problem = response.json()
    assert problem["type"].endswith("/gap-too-long")
    assert "set max_gap (seconds) above 1.76" in problem["detail"]
    assert "split=true" in problem["detail"]


@needs_turtlebot
async def test_turtlebot_with_max_gap_2_reads_about_2690_samples(client) -> None:
    """max_gap=2 fills the dropout: one stream of about 2,690 samples."""
    response = await client.post(
        "/recordings",
        data={"topic": "/odom", "max_gap": "2"},
        files={"file": ("bot.mcap", TURTLEBOT.read_bytes())},
    )
    assert response.status_code == 201, response.text
    selected = response.json()["selected"]
    assert selected["parts"] == 1
    assert abs(selected["n_samples"] - 2690) < 30


@needs_turtlebot
async def test_turtlebot_split_segments_both_parts_and_no_segment_spans_the_gap(
    client, helpers
) -> None:
    """split=true: two parts, one gap, segments in both parts and none across the gap."""
    await client.post("/libraries", json={"name": "odom", "dof": 3})
    response = await client.post(
        "/segmentations",
        data={"library": "odom", "topic": "/odom", "split": "true"},
        files={"file": ("bot.mcap", TURTLEBOT.read_bytes())},
    )
    assert response.status_code == 202, response.text
    job = await helpers.wait_for_job(client, response.headers["location"], timeout=300)
    assert job["status"] == "succeeded", job["error"]
    result = job["result"]
    parts, gaps = result["parts"], result["gaps"]
    assert len(parts) == 2 and len(gaps) == 1
    assert 1.7 < gaps[0]["t_end"] - gaps[0]["t_start"] < 1.9
    assert_segments_inside_parts(result)


def assert_segments_inside_parts(result: dict) -> None:
    """Every segment lies in one part, and each part is covered by its segments."""
    parts, segments = result["parts"], result["segments"]
    for part in parts:
        inside = [s for s in segments if part["start"] <= s["start"] < part["end"]]
        assert inside, f"no segment in part {part}"
        assert all(s["end"] <= part["end"] for s in inside)
        assert inside[0]["start"] == part["start"] and inside[-1]["end"] == part["end"]
    for gap in result["gaps"]:
        assert not any(s["t_start"] < gap["t_start"] < gap["t_end"] < s["t_end"] for s in segments)
    assert sum(p["end"] - p["start"] for p in parts) == sum(s["end"] - s["start"] for s in segments)


async def test_split_csv_segments_each_part_in_the_whole_time_base(client, helpers) -> None:
    """A CSV with a 1 s hole, split: parts and gap in the result, segments per part, a plot."""
    await helpers.import_trained_drawing_library(client)
    response = await client.post(
        "/segmentations",
        data={"library": "draw", "split": "true", "max_gap": "0.5"},
        files={"file": ("gap.csv", gapped_csv(1.0))},
    )
    assert response.status_code == 202, response.text
    job = await helpers.wait_for_job(client, response.headers["location"])
    assert job["status"] == "succeeded", job["error"]
    result = job["result"]
    assert len(result["parts"]) == 2
    gap = result["gaps"][0]
    assert gap["t_end"] - gap["t_start"] == pytest.approx(1.01, abs=0.02)
    second = result["parts"][1]
    assert second["t_start"] == pytest.approx(second["start"] / result["sample_rate"])
    assert_segments_inside_parts(result)
    plot = await client.get(f"/segmentations/{job['id']}/plot.png")
    assert plot.status_code == 200 and plot.content.startswith(b"\x89PNG")


async def test_a_part_shorter_than_the_shortest_segment_is_left_out_with_a_warning(
    client, helpers
) -> None:
    """A 0.1 s piece after a second gap is listed as a part, covered by no segment, and
    named in the warnings; the other parts are segmented."""
    await helpers.import_trained_drawing_library(client)
    rows = gapped_csv(1.0).decode().splitlines()
    last = float(rows[-1].split(",")[0])
    x, y = rows[-1].split(",")[1:]
    tail = [f"{last + 1.0 + i / 100:.4f},{x},{y}" for i in range(11)]
    data = ("\n".join(rows + tail) + "\n").encode()
    response = await client.post(
        "/segmentations",
        data={"library": "draw", "split": "true", "max_gap": "0.5"},
        files={"file": ("gaps.csv", data)},
    )
    job = await helpers.wait_for_job(client, response.headers["location"])
    assert job["status"] == "succeeded", job["error"]
    result = job["result"]
    assert len(result["parts"]) == 3 and len(result["gaps"]) == 2
    short = result["parts"][2]
    assert not any(short["start"] <= s["start"] < short["end"] for s in result["segments"])
    assert any("part 3 of 3" in w and "not segmented" in w for w in result["warnings"])


async def test_gap_refused_without_split_names_the_fields(client) -> None:
    """Without split the CSV hole is a 422 gap-too-long naming max_gap and split."""
    response = await client.post(
        "/recordings", data={"max_gap": "0.5"}, files={"file": ("gap.csv", gapped_csv(1.0))}
    )
    assert response.status_code == 422
    assert "set max_gap (seconds) above 1.0" in response.json()["detail"]


async def test_time_range_keeps_only_the_chosen_seconds(client) -> None:
    """time_range=0.5,1.5 reads the 101 samples of that second at 100 Hz."""
    response = await client.post(
        "/recordings",
        data={"time_range": "0.5,1.5"},
        files={"file": ("s.csv", build_sequence_csv())},
    )
    assert response.status_code == 201, response.text
    assert abs(response.json()["selected"]["n_samples"] - 101) <= 1


@pytest.mark.parametrize(
    ("fields", "named"),
    [
        ({"time_range": "5"}, "time_range"),
        ({"time_range": "3,1"}, "time_range"),
        ({"time_range": "a,b"}, "time_range"),
        ({"max_gap": "-1"}, "max_gap"),
        ({"max_gap": "nan"}, "max_gap"),
        ({"split": "perhaps"}, "split"),
        ({"min_duration": "0"}, "min_duration"),
        ({"max_duration": "-2"}, "max_duration"),
        ({"min_duration": "2", "max_duration": "1"}, "max_duration"),
    ],
)
async def test_bad_fields_are_422_naming_the_field(client, fields, named) -> None:
    """Each bad reader or window field answers a 422 problem that names it."""
    await client.post("/libraries", json={"name": "two", "dof": 2})
    response = await client.post(
        "/segmentations",
        data={"library": "two", **fields},
        files={"file": ("s.csv", build_sequence_csv())},
    )
    assert_names_field(response, named)


async def test_bad_training_time_range_is_422_naming_the_field(client) -> None:
    """Primitive training refuses a bad time_range by name."""
    await client.post("/libraries", json={"name": "two", "dof": 2})
    response = await client.post(
        "/libraries/two/primitives",
        data={"name": "p", "time_range": "4,2"},
        files={"demonstrations": ("d.csv", build_sequence_csv(("line",)))},
    )
    assert_names_field(response, "time_range")


async def test_training_reads_only_the_time_range(client) -> None:
    """A primitive trained with time_range=0,1 lasts about that second."""
    await client.post("/libraries", json={"name": "two", "dof": 2})
    response = await client.post(
        "/libraries/two/primitives",
        data={"name": "p", "time_range": "0,1"},
        files={"demonstrations": ("d.csv", build_sequence_csv())},
    )
    assert response.status_code == 201, response.text
    assert response.json()["parameters"]["duration"] == pytest.approx(1.0, abs=0.02)


async def test_window_is_stored_in_the_job_and_bounds_the_segments(make_settings, helpers) -> None:
    """min/max_duration reach the engine (pieces within 0.3-0.9 s) and the job's options."""
    app = helpers.running_app(make_settings())
    async with app as client:
        await helpers.import_trained_drawing_library(client)
        response = await client.post(
            "/segmentations",
            data={
                "library": "draw",
                "min_duration": "0.3",
                "max_duration": "0.9",
                "learn": "false",
            },
            files={"file": ("s.csv", build_sequence_csv())},
        )
        job = await helpers.wait_for_job(client, response.headers["location"])
        assert job["status"] == "succeeded", job["error"]
        lengths = np.array([s["t_end"] - s["t_start"] for s in job["result"]["segments"]])
        assert lengths.max() <= 0.9 * 1.2
        options = app.app.state.store.jobs.get(job["id"]).options["segment"]
        assert options["min_duration"] == 0.3 and options["max_duration"] == 0.9
        plain = await client.post(
            "/segmentations",
            data={"library": "draw", "learn": "false"},
            files={"file": ("s.csv", build_sequence_csv())},
        )
        stored = app.app.state.store.jobs.get(plain.json()["id"]).options["segment"]
        assert "min_duration" not in stored and "max_duration" not in stored


async def test_window_is_part_of_the_idempotency_content(client, helpers) -> None:
    """The same key with another max_duration is a 409, with the same one a replay."""
    await client.post("/libraries", json={"name": "two", "dof": 2})
    data = build_sequence_csv()

    async def send(max_duration: str):
        return await client.post(
            "/segmentations",
            data={"library": "two", "max_duration": max_duration},
            files={"file": ("s.csv", data)},
            headers={"Idempotency-Key": "window-key"},
        )

    assert (await send("2")).status_code == 202
    assert (await send("2")).status_code == 200
    assert (await send("2.5")).status_code == 409
