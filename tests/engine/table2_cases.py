"""One co-articulated Table 2 sequence segmented with one primitive missing (shared by
the tests of the novelty steps that read such cases)."""

from __future__ import annotations

from benchmarks.metrics import Score, score_sequence
from benchmarks.table2 import build_sequences
from engine.primitives.training import train_primitive
from engine.segmentation.pipeline import segment
from engine.segmentation.result import SegmentationResult, SegmentOptions
from fixtures import drawing
from fixtures.sequences import LabelledSequence


def run_missing(
    seed: int, k: int, missing: str
) -> tuple[Score, SegmentationResult, LabelledSequence]:
    """Sequence ``k`` of seed ``seed`` (co-articulated), segmented with learning on by the
    seed's library without ``missing``: its score, the result and the sequence."""
    demos, dt = drawing.library_demonstrations(seed)
    lib = [train_primitive(v, dt, name=n) for n, v in demos.items() if n != missing]
    seq = build_sequences(20, seed, "coarticulated")[k]
    r = segment(seq.positions, dt, lib, SegmentOptions(learn=True))
    return score_sequence(r.segments, seq.boundaries, seq.labels, dt, missing=missing), r, seq
