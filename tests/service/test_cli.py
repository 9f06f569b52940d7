"""The `dmpseg` command line on a database file, without a server."""

from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path

import pytest

from engine.primitives.primitive import Primitive
from service.cli import build_parser, main
from service.store import Store
from tests.service.conftest import build_sequence_csv


def test_library_create_export_import_delete_round_trip(
    tmp_path: Path, make_primitive: Callable[..., Primitive], capsys: pytest.CaptureFixture
) -> None:
    """A library exported to JSON imports under a new name with identical parameters."""
    db = str(tmp_path / "db.sqlite3")
    assert main(["library", "create", "draw", "--dof", "2", "--db", db]) == 0
    store = Store(Path(db))
    store.primitives.add("draw", "circle", "demonstrations", make_primitive(2).to_dict())
    store.close()
    out = tmp_path / "draw.json"
    assert main(["library", "export", "draw", "-o", str(out), "--db", db]) == 0
    assert main(["library", "import", str(out), "--name", "copy", "--db", db]) == 0
    capsys.readouterr()
    assert main(["library", "list", "--json", "--db", db]) == 0
    listed = {lib["name"]: lib for lib in json.loads(capsys.readouterr().out)}
    assert listed["copy"]["n_primitives"] == 1 and listed["copy"]["dof"] == 2
    store = Store(Path(db))
    original, copied = store.primitives.all("draw")[0], store.primitives.all("copy")[0]
    assert {**copied.parameters, "origin": "x"} == {**original.parameters, "origin": "x"}
    assert copied.origin == "imported"
    store.close()
    assert main(["library", "delete", "copy", "--db", db]) == 0


def test_errors_exit_with_status_1_and_a_message(
    tmp_path: Path, capsys: pytest.CaptureFixture
) -> None:
    """A duplicate library or an unknown one is reported on stderr with exit status 1."""
    db = str(tmp_path / "db.sqlite3")
    assert main(["library", "create", "a", "--dof", "2", "--db", db]) == 0
    assert main(["library", "create", "a", "--dof", "2", "--db", db]) == 1
    recording = tmp_path / "r.csv"
    recording.write_text("t,x,y\n0,0,0\n")
    assert main(["segment", str(recording), "--library", "zz", "--db", db]) == 1
    assert "no library named 'zz'" in capsys.readouterr().err


def test_serve_options_parse() -> None:
    """`dmpseg serve` takes host, port, db and workers."""
    args = build_parser().parse_args(
        ["serve", "--host", "0.0.0.0", "--port", "9000", "--db", "x.db", "--workers", "3"]
    )
    assert (args.host, args.port, args.db, args.workers) == ("0.0.0.0", 9000, "x.db", 3)


def test_segment_stores_a_job_and_prints_json(
    tmp_path: Path,
    make_csv: Callable[..., bytes],
    drawing_csv: bytes,
    capsys: pytest.CaptureFixture,
) -> None:
    """Train from a CSV, then segment a recording: JSON segments cover every sample."""
    db = str(tmp_path / "db.sqlite3")
    demo = tmp_path / "demo.csv"
    demo.write_bytes(make_csv(2, 150))
    seq = tmp_path / "seq.csv"
    seq.write_bytes(drawing_csv)
    assert main(["library", "create", "draw", "--dof", "2", "--db", db]) == 0
    assert main(["library", "train", "draw", "--primitive", "wave", str(demo), "--db", db]) == 0
    capsys.readouterr()
    assert main(["segment", str(seq), "--library", "draw", "--json", "--db", db]) == 0
    result = json.loads(capsys.readouterr().out)
    assert result["segments"][0]["start"] == 0
    assert result["segments"][-1]["end"] == result["n_samples"]
    store = Store(Path(db))
    assert store.jobs.get(result["id"]).status == "succeeded"
    store.close()


def test_segment_split_and_window_flags_reach_the_job(
    tmp_path: Path, drawing_csv: bytes, capsys: pytest.CaptureFixture
) -> None:
    """--split --max-gap gives two parts; --min/--max-duration are stored in the job."""
    from tests.service.test_reader_fields import gapped_csv

    db = str(tmp_path / "db.sqlite3")
    seq = tmp_path / "gap.csv"
    seq.write_bytes(gapped_csv(1.0))
    assert main(["library", "create", "draw", "--dof", "2", "--db", db]) == 0
    capsys.readouterr()
    argv = ["segment", str(seq), "--library", "draw", "--json", "--db", db, "--split"]
    argv += ["--max-gap", "0.5", "--min-duration", "0.4", "--max-duration", "2.5"]
    assert main(argv) == 0
    result = json.loads(capsys.readouterr().out)
    assert len(result["parts"]) == 2 and len(result["gaps"]) == 1
    store = Store(Path(db))
    options = store.jobs.get(result["id"]).options
    store.close()
    assert options["segment"]["min_duration"] == 0.4
    assert options["segment"]["max_duration"] == 2.5
    assert options["reader"]["split"] is True and options["reader"]["max_gap"] == 0.5


def test_bad_window_and_time_range_flags_name_the_option(
    tmp_path: Path, drawing_csv: bytes, capsys: pytest.CaptureFixture
) -> None:
    """A time range or window the CLI cannot use exits 1 naming the option."""
    db = str(tmp_path / "db.sqlite3")
    seq = tmp_path / "seq.csv"
    seq.write_bytes(drawing_csv)
    assert main(["library", "create", "draw", "--dof", "2", "--db", db]) == 0
    base = ["segment", str(seq), "--library", "draw", "--db", db]
    assert main([*base, "--time-range", "3,1"]) == 1
    assert "time_range" in capsys.readouterr().err
    assert main([*base, "--min-duration", "2", "--max-duration", "1"]) == 1
    assert "max_duration" in capsys.readouterr().err
    train = ["library", "train", "draw", "--primitive", "p", str(seq), "--db", db]
    assert main([*train, "--time-range", "x"]) == 1
    assert "time_range" in capsys.readouterr().err


def test_segment_min_confidence_marks_uncertain_segments_and_is_stored(
    tmp_path: Path, capsys: pytest.CaptureFixture
) -> None:
    """--min-confidence 1 marks every segment below certainty uncertain, is kept in the
    job's options, and the table names the runner-up of each uncertain segment."""
    from tests.service.demonstrations import line_csvs

    db = str(tmp_path / "db.sqlite3")
    demos = []
    for name, data in line_csvs(3):
        (tmp_path / name).write_bytes(data)
        demos.append(str(tmp_path / name))
    seq = tmp_path / "seq.csv"
    seq.write_bytes(build_sequence_csv(("line", "line"), 3))
    assert main(["library", "create", "draw", "--dof", "2", "--db", db]) == 0
    assert main(["library", "train", "draw", "--primitive", "line", *demos, "--db", db]) == 0
    capsys.readouterr()
    base = ["segment", str(seq), "--library", "draw", "--db", db, "--no-learn"]
    assert main([*base, "--json", "--min-confidence", "1"]) == 0
    result = json.loads(capsys.readouterr().out)
    segments = result["segments"]
    assert [s["uncertain"] for s in segments] == [s["confidence"] < 1 for s in segments]
    assert any(s["uncertain"] for s in segments)
    store = Store(Path(db))
    assert store.jobs.get(result["id"]).options["segment"]["min_confidence"] == 1.0
    store.close()
    assert main([*base, "--min-confidence", "1"]) == 0
    table = capsys.readouterr().out
    assert "conf" in table.splitlines()[0]
    assert "(uncertain; runner-up " in table


def test_a_min_confidence_outside_0_to_1_names_the_option(
    tmp_path: Path, drawing_csv: bytes, capsys: pytest.CaptureFixture
) -> None:
    """--min-confidence 1.5 exits 1 naming min_confidence, before any job is stored."""
    db = str(tmp_path / "db.sqlite3")
    seq = tmp_path / "seq.csv"
    seq.write_bytes(drawing_csv)
    assert main(["library", "create", "draw", "--dof", "2", "--db", db]) == 0
    argv = ["segment", str(seq), "--library", "draw", "--db", db, "--min-confidence", "1.5"]
    assert main(argv) == 1
    assert "min_confidence" in capsys.readouterr().err
    store = Store(Path(db))
    assert store.jobs.list()[1] == 0
    store.close()


def test_library_train_kind_chooses_rhythmic_or_discrete(
    tmp_path: Path, capsys: pytest.CaptureFixture
) -> None:
    """Circles train a rhythmic primitive by default and a discrete one with --kind
    discrete; --kind rhythmic on lines exits 1 saying they repeat no unit."""
    from tests.service.demonstrations import circles_csv, line_csvs

    db = str(tmp_path / "db.sqlite3")
    circles = []
    for k in (3, 4, 5):
        circles.append(tmp_path / f"c{k}.csv")
        circles[-1].write_bytes(circles_csv(k, seed=k))
    lines = []
    for name, data in line_csvs(3):
        lines.append(tmp_path / name)
        lines[-1].write_bytes(data)
    assert main(["library", "create", "draw", "--dof", "2", "--db", db]) == 0
    train = ["library", "train", "draw", "--db", db]
    assert main([*train, "--primitive", "loop", *map(str, circles)]) == 0
    assert "(rhythmic)" in capsys.readouterr().out
    assert main([*train, "--primitive", "loops", "--kind", "discrete", *map(str, circles)]) == 0
    assert "(discrete)" in capsys.readouterr().out
    assert main([*train, "--primitive", "wave", "--kind", "rhythmic", *map(str, lines)]) == 1
    assert "repeat no unit" in capsys.readouterr().err
    store = Store(Path(db))
    kinds = {p.name: p.parameters["kind"] for p in store.primitives.all("draw")}
    store.close()
    assert kinds == {"loop": "rhythmic", "loops": "discrete"}
