"""One new movement, one primitive: learned primitives matched to ones added meanwhile.

Two jobs that run side by side against a library without some movement each learn it.
When the second writes its result, the library has changed since it started; before its
learned primitives are added, :func:`match_learned` tests each one's template (the piece
of the recording it was learned from) against the primitives added in between, with the
novelty test the search applies to a piece (:func:`engine.recognise`, at the job's
threshold). A match is reused instead of added. It is called by
:meth:`service.store.jobs.JobRepository.succeed` inside the job's write transaction, in
the API process (a few tens of milliseconds per added primitive).
"""

from __future__ import annotations

import functools
import logging
from typing import Any

from service.store import PrimitiveRecord
from service.store.jobs import LearnedMatcher

logger = logging.getLogger(__name__)


def match_learned(
    learned: list[dict[str, Any]],
    added: list[PrimitiveRecord],
    *,
    threshold: float | None = None,
) -> dict[str, int]:
    """For each learned ``{"key", "parameters"}``: the position in ``added`` of the
    primitive that explains its whole template, if one does."""
    import engine

    candidates = [engine.Primitive.from_dict(p.parameters) for p in added]
    found: dict[str, int] = {}
    for item in learned:
        primitive = engine.Primitive.from_dict(item["parameters"])
        try:
            match = engine.recognise(
                primitive.template, primitive.template_dt, candidates, threshold=threshold
            )
        except engine.EngineError as exc:  # a template too short to test: keep it as new
            logger.warning("learned primitive %s not matched: %s", item["key"], exc)
            continue
        if match is not None:
            found[item["key"]] = match.index
            logger.info(
                "learned %s is primitive %d (%s) added meanwhile (misfit %.2f): reused",
                item["key"],
                added[match.index].id,
                added[match.index].name,
                match.misfit,
            )
    return found


def learned_matcher(segment_options: dict[str, Any]) -> LearnedMatcher:
    """:func:`match_learned` at the job's novelty threshold (``None``: the search's)."""
    return functools.partial(match_learned, threshold=segment_options.get("threshold"))
