"""How a segmentation of a real demonstration is scored (``benchmarks.real``), in seconds.

A segmentation and the ground truth are both lists of :class:`Span` (start and end in
seconds from the first sample, a label). Scoring works in seconds, not samples, because
the service segments each recording at its own rate while the in-process path resamples
to 100 Hz.

* **Merging.** Adjacent predicted spans with the same label are merged first: a phase
  returned as k consecutive pieces of one primitive is one span.
* **Labels.** Each true phase is labelled by the merged span that overlaps it most. It
  is correct when that span carries the phase's label (a primitive's name). With a
  primitive removed from the library (``missing``), every phase of the missing label must
  carry one and the same *learned* label, and no phase of another label may carry it:
  the rule of :func:`benchmarks.metrics.score_sequence`, here on merged spans.
* **Cuts.** A true inner cut (where one phase ends and the next begins) is correct when a
  merged predicted boundary lies within ``tolerance`` seconds of it. Each predicted
  boundary counts for at most one true cut; pairs are taken nearest first.
  :func:`benchmarks.metrics.score_sequence` is not reused for this: it counts in samples
  of one shared rate, does not merge, and also scores the recording's end.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

#: A cut is correct within this many seconds of a true one (issue 15's protocol).
CUT_TOLERANCE_S = 0.2


class Span(NamedTuple):
    """A labelled stretch of a recording, seconds from its first sample.

    ``learned`` marks a primitive learned during the run (its label is the primitive's
    key, which never equals a phase name).
    """

    t_start: float
    t_end: float
    label: str
    learned: bool = False


@dataclass(frozen=True)
class CutMatch:
    """One true inner cut and the predicted boundaries near it (seconds)."""

    t_true: float
    nearest: float | None
    error: float | None
    matched: float | None

    @property
    def within(self) -> bool:
        """Whether a predicted boundary was paired with this cut within the tolerance."""
        return self.matched is not None


@dataclass(frozen=True)
class RecordingScore:
    """How one segmentation of one recording scored.

    Attributes
    ----------
    merged : tuple of Span
        The predicted spans after merging neighbours of the same label.
    assigned : tuple of (str or None)
        Per true phase, the label of the merged span overlapping it most.
    phase_correct : tuple of bool
        Per true phase, whether its label is right (missing-label rule included).
    cuts : tuple of CutMatch
        Per true inner cut.
    raw_pieces : int
        Predicted spans before merging.
    """

    merged: tuple[Span, ...]
    assigned: tuple[str | None, ...]
    phase_correct: tuple[bool, ...]
    cuts: tuple[CutMatch, ...]
    raw_pieces: int

    @property
    def labels_correct(self) -> int:
        """Phases labelled correctly."""
        return sum(self.phase_correct)

    @property
    def cuts_correct(self) -> int:
        """True inner cuts with a predicted boundary within the tolerance."""
        return sum(c.within for c in self.cuts)


def merge_spans(spans: Sequence[Span]) -> list[Span]:
    """Merge runs of adjacent spans that carry the same label.

    Parameters
    ----------
    spans : sequence of Span
        Sorted by start time and contiguous (as a segmentation returns them).

    Returns
    -------
    list of Span
        Each run replaced by one span from its first start to its last end.
    """
    merged: list[Span] = []
    for span in spans:
        if merged and merged[-1].label == span.label:
            merged[-1] = merged[-1]._replace(t_end=span.t_end)
        else:
            merged.append(span)
    return merged


def overlap(a: Span, b: Span) -> float:
    """Seconds during which two spans overlap (0 when they do not)."""
    return max(0.0, min(a.t_end, b.t_end) - max(a.t_start, b.t_start))


def assign_labels(truth: Sequence[Span], merged: Sequence[Span]) -> list[Span | None]:
    """Per true phase, the merged span that overlaps it most (the first among equals).

    ``None`` for a phase that no span overlaps (e.g. a failed segmentation).
    """
    out: list[Span | None] = []
    for phase in truth:
        overlaps = [overlap(phase, s) for s in merged]
        best = int(np.argmax(overlaps)) if overlaps else -1
        out.append(merged[best] if best >= 0 and overlaps[best] > 0 else None)
    return out


def phase_labels_correct(
    truth: Sequence[Span], assigned: Sequence[Span | None], *, missing: str | None = None
) -> list[bool]:
    """Per true phase, whether the span assigned to it carries the right label.

    Parameters
    ----------
    truth : sequence of Span
        The true phases.
    assigned : sequence of (Span or None)
        From :func:`assign_labels`.
    missing : str, optional
        The label whose primitive was removed from the library. Its phases are correct
        when all of them carry one and the same learned label and no phase of another
        label carries that learned label.
    """
    for_missing = {
        s.label for p, s in zip(truth, assigned, strict=True) if p.label == missing and s
    }
    out = []
    for phase, span in zip(truth, assigned, strict=True):
        if span is None:
            out.append(False)
        elif phase.label != missing:
            out.append(not span.learned and span.label == phase.label)
        else:
            clash = any(
                other is not None and other.label == span.label and p.label != missing
                for p, other in zip(truth, assigned, strict=True)
            )
            out.append(span.learned and len(for_missing) == 1 and not clash)
    return out


def inner_cuts(spans: Sequence[Span]) -> list[float]:
    """The boundaries between consecutive spans, seconds (the start of each but the first)."""
    return [s.t_start for s in spans[1:]]


def match_cuts(
    true_cuts: Sequence[float], predicted: Sequence[float], *, tolerance: float = CUT_TOLERANCE_S
) -> list[CutMatch]:
    """Pair true cuts with predicted boundaries within ``tolerance`` seconds, one to one.

    Pairs are taken nearest first; a predicted boundary paired once is not paired again.
    Each :class:`CutMatch` also gives the nearest predicted boundary and its signed error
    (predicted minus true, seconds), paired or not.
    """
    pred = np.asarray(predicted, dtype=float)
    pairs = sorted(
        (abs(p - t), i, j)
        for i, t in enumerate(true_cuts)
        for j, p in enumerate(pred)
        if abs(p - t) <= tolerance + 1e-9
    )
    matched: dict[int, int] = {}
    used: set[int] = set()
    for _, i, j in pairs:
        if i not in matched and j not in used:
            matched[i] = j
            used.add(j)
    out = []
    for i, t in enumerate(true_cuts):
        near = float(pred[int(np.argmin(np.abs(pred - t)))]) if pred.size else None
        out.append(
            CutMatch(
                t_true=float(t),
                nearest=near,
                error=None if near is None else near - float(t),
                matched=float(pred[matched[i]]) if i in matched else None,
            )
        )
    return out


def score_recording(
    truth: Sequence[Span],
    predicted: Sequence[Span],
    *,
    missing: str | None = None,
    tolerance: float = CUT_TOLERANCE_S,
) -> RecordingScore:
    """Score one segmentation of one recording.

    Parameters
    ----------
    truth : sequence of Span
        The true phases, sorted and contiguous.
    predicted : sequence of Span
        The segments returned, sorted and contiguous, before merging.
    missing : str, optional
        Label of the primitive removed from the library (see :func:`phase_labels_correct`).
    tolerance : float
        Seconds within which a predicted boundary makes a true cut correct.
    """
    merged = merge_spans(predicted)
    assigned = assign_labels(truth, merged)
    correct = phase_labels_correct(truth, assigned, missing=missing)
    cuts = match_cuts(inner_cuts(truth), inner_cuts(merged), tolerance=tolerance)
    return RecordingScore(
        merged=tuple(merged),
        assigned=tuple(None if s is None else s.label for s in assigned),
        phase_correct=tuple(correct),
        cuts=tuple(cuts),
        raw_pieces=len(predicted),
    )


def median_abs_error(cuts: Sequence[CutMatch]) -> float | None:
    """Median of |nearest predicted boundary - true cut| over the cuts, seconds.

    ``None`` when no cut had any predicted boundary to compare with.
    """
    errors = [abs(c.error) for c in cuts if c.error is not None]
    return float(np.median(errors)) if errors else None


@dataclass(frozen=True)
class Outcome:
    """One held-out recording segmented once (one row, fold and removed label), scored.

    Attributes
    ----------
    task, path, row : str
        E.g. ``carrot``, ``engine`` or ``service``, ``complete``.
    fold : int
    recording : str
        The recording's name.
    removed : str or None
        The label whose primitive the library lacked.
    truth, predicted : tuple of Span
        The true phases and the segments returned (before merging), seconds.
    score : RecordingScore
    seconds : float or None
        Engine: the time of ``engine.segment``. Service: the job's run time (started to
        finished). ``None`` when unknown.
    wall_seconds : float or None
        Service only: from ``POST /segmentations`` to seeing the job finished.
    sample_rate : float
        Hz at which the recording was segmented.
    error : str or None
        Why the segmentation failed (then ``predicted`` is empty).
    """

    task: str
    path: str
    row: str
    fold: int
    recording: str
    removed: str | None
    truth: tuple[Span, ...]
    predicted: tuple[Span, ...]
    score: RecordingScore
    seconds: float | None
    wall_seconds: float | None
    sample_rate: float
    error: str | None = None

    def to_dict(self) -> dict:
        """JSON-ready form, with the merged spans, labels and per-cut errors."""
        s = self.score
        return {
            "task": self.task,
            "path": self.path,
            "row": self.row,
            "fold": self.fold,
            "recording": self.recording,
            "removed": self.removed,
            "sample_rate": self.sample_rate,
            "seconds": self.seconds,
            "wall_seconds": self.wall_seconds,
            "error": self.error,
            "truth": [t._asdict() for t in self.truth],
            "predicted": [p._asdict() for p in self.predicted],
            "merged": [m._asdict() for m in s.merged],
            "assigned": list(s.assigned),
            "phase_correct": list(s.phase_correct),
            "labels_correct": s.labels_correct,
            "cuts_correct": s.cuts_correct,
            "raw_pieces": s.raw_pieces,
            "cuts": [
                {
                    "t_true": c.t_true,
                    "nearest": c.nearest,
                    "error": c.error,
                    "matched": c.matched,
                    "within": c.within,
                }
                for c in s.cuts
            ],
        }


def scored(
    truth: Sequence[Span], predicted: Sequence[Span], *, removed: str | None = None, **fields
) -> Outcome:
    """An :class:`Outcome` with its score; ``fields`` are the other attributes."""
    score = score_recording(truth, predicted, missing=removed)
    return Outcome(
        truth=tuple(truth), predicted=tuple(predicted), removed=removed, score=score, **fields
    )


@dataclass(frozen=True)
class Summary:
    """One row of the table: outcomes of one path and row pooled over folds (and labels).

    ``removed_correct`` / ``removed_phases`` count only the phases of the removed label
    (rows without a removed primitive: 0 / 0). Times are medians over the outcomes.
    ``failures`` holds ``(what was segmented, error)`` per failed segmentation.
    """

    path: str
    row: str
    outcomes: int
    labels_correct: int
    phases: int
    cuts_correct: int
    cuts: int
    raw_pieces: int
    merged_spans: int
    median_seconds: float | None
    median_wall_seconds: float | None
    median_abs_cut_error: float | None
    removed_correct: int
    removed_phases: int
    failures: tuple[tuple[str, str], ...]


def _median(values: Sequence[float | None]) -> float | None:
    kept = [v for v in values if v is not None]
    return float(np.median(kept)) if kept else None


def summarise(outcomes: Sequence[Outcome]) -> Summary:
    """Pool the outcomes of one path and row (all of them must share both)."""
    if not outcomes:
        raise ValueError("summarise needs at least one outcome, got none")
    kinds = {(o.path, o.row) for o in outcomes}
    if len(kinds) != 1:
        raise ValueError(f"outcomes must share one path and row, got {sorted(kinds)}")
    removed = [
        ok
        for o in outcomes
        for p, ok in zip(o.truth, o.score.phase_correct, strict=True)
        if p.label == o.removed
    ]
    cuts = [c for o in outcomes for c in o.score.cuts]
    return Summary(
        path=outcomes[0].path,
        row=outcomes[0].row,
        outcomes=len(outcomes),
        labels_correct=sum(o.score.labels_correct for o in outcomes),
        phases=sum(len(o.truth) for o in outcomes),
        cuts_correct=sum(o.score.cuts_correct for o in outcomes),
        cuts=len(cuts),
        raw_pieces=sum(o.score.raw_pieces for o in outcomes),
        merged_spans=sum(len(o.score.merged) for o in outcomes),
        median_seconds=_median([o.seconds for o in outcomes]),
        median_wall_seconds=_median([o.wall_seconds for o in outcomes]),
        median_abs_cut_error=median_abs_error(cuts),
        removed_correct=sum(removed),
        removed_phases=len(removed),
        failures=tuple(
            (f"{o.recording}{f' without {o.removed}' if o.removed else ''}", o.error)
            for o in outcomes
            if o.error
        ),
    )


class Target(NamedTuple):
    """One of issue 15's targets, its measured value and whether it is met."""

    name: str
    value: str
    met: bool


def _frac(k: int, n: int) -> float:
    return k / n if n else 0.0


def check_targets(rows: dict[str, Summary]) -> list[Target]:
    """Issue 15's targets on one path's rows (keys ``complete``, ``removed``, ``dtw``).

    * DMP complete (learning on): >= 90 % labels, >= 80 % cuts within 0.2 s;
    * DMP with the held-out phase's primitive removed: >= 75 % labels, and the removed
      phase learned once and recognised wherever it recurs (every removed phase right);
    * DMP complete no worse than DTW, on labels and on cuts.

    Rows absent from ``rows`` give no target.
    """
    out = []
    dmp, removed, dtw = rows.get("complete"), rows.get("removed"), rows.get("dtw")
    if dmp:
        f = _frac(dmp.labels_correct, dmp.phases)
        out.append(Target("DMP complete labels >= 90 %", f"{100 * f:.0f} %", f >= 0.9))
        f = _frac(dmp.cuts_correct, dmp.cuts)
        out.append(Target("DMP complete cuts within 0.2 s >= 80 %", f"{100 * f:.0f} %", f >= 0.8))
    if removed:
        f = _frac(removed.labels_correct, removed.phases)
        out.append(Target("DMP removed labels >= 75 %", f"{100 * f:.0f} %", f >= 0.75))
        k, n = removed.removed_correct, removed.removed_phases
        out.append(Target("DMP removed: that phase learned, everywhere", f"{k}/{n}", k == n))
    if dmp and dtw:
        for what, a, b in (
            ("labels", (dmp.labels_correct, dmp.phases), (dtw.labels_correct, dtw.phases)),
            ("cuts", (dmp.cuts_correct, dmp.cuts), (dtw.cuts_correct, dtw.cuts)),
        ):
            ok = _frac(*a) >= _frac(*b)
            out.append(
                Target(f"DMP {what} no worse than DTW", f"{a[0]}/{a[1]} vs {b[0]}/{b[1]}", ok)
            )
    return out
