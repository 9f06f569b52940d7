"""One new movement, one primitive: jobs that learn the same movement side by side.

In the store with the real engine (two jobs started on the same library version, each
learned B), and end to end: ``dmpseg upload --concurrency 4`` against a real ``dmpseg
serve`` with two workers and the kitchen library (:mod:`fixtures.kitchen`) without B.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import engine
from fixtures import kitchen
from fixtures.make_samples import csv_text
from fixtures.sequences import make_sequence
from service.jobs.learned import learned_matcher
from service.store import Store
from tests.service.live_server import KEY, http_client, running_server
from tests.service.test_e2e_server import ROOT

#: Seeds of ``A B C`` sequences whose B the engine learns as one piece (seed 1 learns
#: B and C as one), so that every pair of them is the same movement to the search.
SEEDS = (0, 2, 3, 4)


def abc_sequence(seed: int):
    """A paper-style ``A B C`` kitchen sequence of held-out instances (60 Hz)."""
    rng = np.random.default_rng([seed, 17])
    tests = kitchen.test_instances(1)
    return make_sequence(
        tests, kitchen.DT, rng, labels=("A", "B", "C"), duration_spread=(0.85, 1.15)
    )


@pytest.fixture(scope="module")
def library_without_b() -> list[engine.Primitive]:
    demos, dt = kitchen.library_demonstrations(0)
    return [engine.train_primitive(v, dt, name=k) for k, v in demos.items() if k != "B"]


def _learned_b(library: list[engine.Primitive], seed: int) -> dict:
    """What a job over sequence ``seed`` returns: its segments and the B it learned."""
    seq = abc_sequence(seed)
    result = engine.segment(seq.positions, seq.dt, library, engine.SegmentOptions())
    assert [s.primitive_name for s in result.segments] == ["A", "new-1", "C"]
    return {
        "segments": [s.to_dict() for s in result.segments],
        "learned": [{"key": p.key, "parameters": p.to_dict()} for p in result.learned],
        "n_samples": result.n_samples,
        "sample_rate": 60.0,
    }


def test_the_second_of_two_side_by_side_jobs_reuses_the_first_ones_primitive(
    tmp_path: Path, library_without_b: list[engine.Primitive]
) -> None:
    """Both jobs started on v1 and learned B: the first adds learned-1, the second
    names learned-1 in its segments (not learned by it) and adds nothing."""
    store = Store(tmp_path / "db.sqlite3")
    store.libraries.create("kitchen", 3)
    for p in library_without_b:
        store.primitives.add("kitchen", p.name, "demonstrations", p.to_dict())
    jobs = []
    for seed in SEEDS[:2]:
        recording = store.recordings.add(str(seed).encode(), "csv", {})
        job = store.jobs.create("kitchen", recording.id, {"segment": {}})
        store.jobs.start(job.id)
        jobs.append(job.id)
    outcomes = [_learned_b(library_without_b, seed) for seed in SEEDS[:2]]
    match = learned_matcher({})
    first = store.jobs.succeed(jobs[0], outcomes[0], match=match)
    second = store.jobs.succeed(jobs[1], outcomes[1], match=match)
    learned = [p for p in store.primitives.all("kitchen") if p.origin == "learned"]
    assert [p.name for p in learned] == ["learned-1"]
    assert first.result["learned_primitives"] == [learned[0].id]
    assert second.result["learned_primitives"] == []
    b_first, b_second = first.result["segments"][1], second.result["segments"][1]
    assert (b_first["primitive_id"], b_first["learned"]) == (learned[0].id, True)
    assert (b_second["primitive_id"], b_second["primitive_name"]) == (learned[0].id, "learned-1")
    assert b_second["learned"] is False
    store.close()


def test_a_different_movement_learned_meanwhile_is_still_added(
    tmp_path: Path, library_without_b: list[engine.Primitive]
) -> None:
    """A learned primitive that is not what was added meanwhile (here: F, the stir,
    added while a job learned B) is written as a new primitive."""
    store = Store(tmp_path / "db.sqlite3")
    store.libraries.create("kitchen", 3)
    for p in library_without_b:
        if p.name != "F":
            store.primitives.add("kitchen", p.name, "demonstrations", p.to_dict())
    recording = store.recordings.add(b"x", "csv", {})
    job = store.jobs.create("kitchen", recording.id, {"segment": {}})
    store.jobs.start(job.id)
    stir = next(p for p in library_without_b if p.name == "F")
    store.primitives.add("kitchen", "F", "demonstrations", stir.to_dict())
    done = store.jobs.succeed(
        job.id, _learned_b(library_without_b, SEEDS[0]), match=learned_matcher({})
    )
    assert len(done.result["learned_primitives"]) == 1
    assert done.result["segments"][1]["learned"] is True
    store.close()


def test_concurrent_uploads_sharing_a_new_movement_add_exactly_one_primitive(
    tmp_path: Path, library_without_b: list[engine.Primitive]
) -> None:
    """Four recordings that each contain B, uploaded with --concurrency 4 to a server
    with two workers and the kitchen library without B: one primitive is added, all four
    results name it, and at least two of the jobs ran side by side."""
    folder = tmp_path / "session"
    folder.mkdir()
    for seed in SEEDS:
        (folder / f"abc-{seed}.csv").write_text(csv_text(abc_sequence(seed), ("x", "y", "z")))
    (tmp_path / "server").mkdir()
    with running_server(tmp_path / "server") as base:
        with http_client(base) as http:
            assert http.post("/libraries", json={"name": "kitchen", "dof": 3}).status_code == 201
            for p in library_without_b:
                document = {"name": p.name, "parameters": p.to_dict()}
                response = http.post("/libraries/kitchen/primitives", json=document)
                assert response.status_code == 201, response.text
            before = {p["id"] for p in http.get("/libraries/kitchen/primitives").json()["items"]}
        upload = subprocess.run(
            [sys.executable, "-m", "service.cli", "upload", str(folder), "--server", base]
            + ["--library", "kitchen", "--api-key", KEY, "--concurrency", "4"],
            cwd=ROOT,
            capture_output=True,
            text=True,
            timeout=180,
        )
        assert upload.returncode == 0, upload.stdout + upload.stderr
        with http_client(base) as http:
            after = http.get("/libraries/kitchen/primitives").json()["items"]
            listed = http.get("/segmentations", params={"limit": 50}).json()["items"]
            jobs = [http.get(f"/segmentations/{j['id']}").json() for j in listed]
    added = [p for p in after if p["id"] not in before]
    assert len(added) == 1 and added[0]["origin"] == "learned", added
    assert len(jobs) == 4 and all(j["status"] == "succeeded" for j in jobs)
    for job in jobs:
        named = [s["primitive_id"] for s in job["result"]["segments"]]
        assert added[0]["id"] in named, job["result"]["segments"]
    versions = [j["library_version"] for j in jobs]
    assert max(versions.count(v) for v in set(versions)) >= 2, versions
