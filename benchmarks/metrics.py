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

Novelty is counted apart from accuracy (:func:`novelty_counts`): a learned primitive is
*false novelty* when it labels no occurrence of the missing primitive (with a complete
library every learned primitive is), and an occurrence of the missing primitive is
*missed* when the segment labelling it is not a learned one. Confusions
(:func:`confusions`) pair each true label with the label of the segment assigned to it.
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
    assigned = assign_segments(predicted, boundaries)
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


def assign_segments(predicted: Sequence[Segment], boundaries: Sequence[int]) -> list[Segment]:
    """The predicted segment that overlaps each true segment most (the first on a tie).

    ``boundaries`` are ``0, cuts..., n``; returns one segment per true segment.
    """
    out = []
    for a, b in zip(boundaries[:-1], boundaries[1:], strict=True):
        overlap = [max(0, min(b, s.end) - max(a, s.start)) for s in predicted]
        out.append(predicted[int(np.argmax(overlap))])
    return out


@dataclass(frozen=True)
class Novelty:
    """What learning did in one sequence.

    Attributes
    ----------
    learned : int
        Primitives learned.
    false : int
        Learned primitives that label no occurrence of the missing primitive (all of
        them when nothing is missing).
    occurrences : int
        Occurrences of the missing primitive (0 when nothing is missing).
    missed : int
        Occurrences of the missing primitive whose segment is not a learned one.
    """

    learned: int
    false: int
    occurrences: int
    missed: int


def novelty_counts(
    predicted: Sequence[Segment],
    learned_keys: Sequence[str],
    boundaries: Sequence[int],
    labels: Sequence[str],
    *,
    missing: str | None = None,
) -> Novelty:
    """False and missed novelty of one segmentation.

    ``learned_keys`` are the keys of the primitives the run learned
    (``result.learned``); an occurrence is labelled by the segment
    :func:`assign_segments` gives it.
    """
    assigned = assign_segments(predicted, boundaries)
    carriers = [s for s, lab in zip(assigned, labels, strict=True) if lab == missing]
    keys_for_missing = {s.primitive_key for s in carriers if s.learned}
    false = sum(k not in keys_for_missing for k in learned_keys)
    missed = sum(not s.learned for s in carriers)
    return Novelty(len(learned_keys), false, len(carriers), missed)


#: The predicted label of a true segment labelled by a learned primitive.
NEW_LABEL = "new"


def confusions(
    predicted: Sequence[Segment], boundaries: Sequence[int], labels: Sequence[str]
) -> list[tuple[str, str]]:
    """``(true label, predicted label)`` per true segment; learned labels are ``NEW_LABEL``."""
    assigned = assign_segments(predicted, boundaries)
    return [
        (lab, NEW_LABEL if s.learned else s.primitive_name)
        for s, lab in zip(assigned, labels, strict=True)
    ]
