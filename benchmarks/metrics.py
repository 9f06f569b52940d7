"""How a segmentation is scored against ground truth (Table 2's three columns).

* A true boundary (each segment's end: the 4 cuts of a 5-segment sequence and its end,
  5 per sequence as in the paper's "of 100") is correct when a predicted boundary lies
  within ``tolerance`` seconds of it.
* A true segment is labelled by the predicted segment that overlaps it most. It is
  correct when that segment carries its primitive. With an incomplete library, every
  occurrence of the missing primitive must carry the same *learned* label, and no
  segment of another primitive may carry that label.
* A sequence is correct when all its boundaries and labels are, and the number of
  predicted segments equals the number of true ones.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from engine.segmentation.result import Segment


@dataclass(frozen=True)
class Score:
    """Counts for one sequence."""

    sequence_correct: bool
    cuts_correct: int
    cuts: int
    segments_correct: int
    segments: int


def score_sequence(
    predicted: Sequence[Segment],
    boundaries: Sequence[int],
    labels: Sequence[str],
    dt: float,
    *,
    missing: str | None = None,
    tolerance: float = 0.1,
) -> Score:
    """Score predicted segments against true ``boundaries`` (0, cuts..., n) and labels.

    ``labels`` are primitive names; a predicted segment's label is its
    ``primitive_name`` for library primitives and its ``primitive_key`` for learned ones.
    """
    tol = int(round(tolerance / dt))
    pred_ends = np.array([s.end for s in predicted])
    true_ends = list(boundaries[1:])
    cuts_ok = sum(bool(np.any(np.abs(pred_ends - t) <= tol)) for t in true_ends)
    assigned = []
    for i in range(len(labels)):
        a, b = boundaries[i], boundaries[i + 1]
        overlap = [max(0, min(b, s.end) - max(a, s.start)) for s in predicted]
        assigned.append(predicted[int(np.argmax(overlap))])
    learned_for_missing = {
        s.primitive_key for s, lab in zip(assigned, labels, strict=True) if lab == missing
    }
    seg_ok = 0
    for s, lab in zip(assigned, labels, strict=True):
        if lab != missing:
            seg_ok += (not s.learned) and s.primitive_name == lab
        else:
            clash = any(
                o.primitive_key == s.primitive_key and other != missing
                for o, other in zip(assigned, labels, strict=True)
            )
            seg_ok += s.learned and len(learned_for_missing) == 1 and not clash
    full = cuts_ok == len(true_ends) and seg_ok == len(labels) and len(predicted) == len(labels)
    return Score(full, cuts_ok, len(true_ends), seg_ok, len(labels))
