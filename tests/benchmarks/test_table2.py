"""``benchmarks.table2`` over seeds: every seed's rows, the pooled rows, the paper's column."""

from __future__ import annotations

import contextlib
import io
import json

import pytest

from benchmarks import table2

PAPER_COMPLETE = "19/20 98/100 98/100"


@pytest.fixture(scope="module")
def run(tmp_path_factory) -> tuple[list[table2.Row], dict, str]:
    """Two seeds, one sequence each, learning off, on and incomplete (global search)."""
    out = tmp_path_factory.mktemp("table2") / "table2.json"
    argv = [
        "--seeds", "0-1", "--sequences", "1", "--searches", "global", "--jobs", "1",
        "--conditions", "complete,complete-learn,incomplete", "--json", str(out),
    ]  # fmt: skip
    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        rows = table2.main(argv)
    return rows, json.loads(out.read_text()), buf.getvalue()


def test_pooled_rows_are_the_sums_of_the_seeds(run):
    """Each pooled count equals the sum of its row over seeds 0 and 1."""
    rows, report, _ = run
    assert report["seeds"] == [0, 1]
    per_seed = {
        e["seed"]: {(r["variant"], r["condition"]): r for r in e["rows"]}
        for e in report["per_seed"]
    }
    for pooled, row in zip(report["pooled"], rows, strict=True):
        key = (pooled["variant"], pooled["condition"])
        for count in table2.COUNTS:
            assert (
                pooled[count] == sum(per_seed[s][key][count] for s in (0, 1)) == getattr(row, count)
            )
        assert pooled["worst_seed"] in (0, 1)
        assert pooled["worst_seed_row"] == per_seed[pooled["worst_seed"]][key]


def test_the_rows_that_learn_are_the_learn_on_and_incomplete_rows(run):
    """Learning off counts no learned primitive; every row names its condition."""
    rows, _, _ = run
    names = {r.condition for r in rows}
    assert names == {"DMP complete (learn off)", "DMP complete (learn on)", "DMP incomplete"}
    for r in rows:
        assert r.learns is (r.condition != "DMP complete (learn off)")
        if not r.learns:
            assert r.learned == 0
        if r.condition == "DMP incomplete":
            assert r.missing_occurrences >= r.sequences  # one primitive missing per sequence


def test_the_papers_numbers_stand_beside_paper_style_rows_only(run):
    """The paper's complete-library numbers print on the paper-style learn-off rows alone."""
    _, report, text = run
    lines = [line for line in text.splitlines() if "DMP complete (learn off)" in line]
    assert lines and all((PAPER_COMPLETE in line) == line.startswith("paper ") for line in lines)
    assert any(line.startswith("coarticulated ") for line in lines)
    papers = {(r["variant"], r["condition"]): r["paper"] for r in report["pooled"]}
    assert papers[("paper", "DMP complete (learn off)")] == PAPER_COMPLETE
    assert papers[("coarticulated", "DMP complete (learn off)")] is None
    assert papers[("paper", "DMP complete (learn on)")] is None
