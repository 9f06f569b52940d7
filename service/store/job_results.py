"""The stored result of a job: the worker's outcome with engine keys replaced by ids.

The runner sends each library primitive to the engine with its id as key; a primitive
the job learned has a key of the run (``new-1``, or ``part2-new-1`` with split parts)
and gets its id and name when the job's transaction inserts it. Everything in the
outcome that names a primitive is mapped the same way: a segment's primitive, its
runner-up and the hypotheses of its posterior, and each run. A key that names no stored
primitive (``"new"``, the hypothesis of a primitive not in the library, or a primitive
the run learned and then did not keep) maps to id ``None`` with the engine's name.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

#: Engine key -> (id, name) of the primitives the job stored.
StoredKeys = Mapping[str, tuple[int, str]]


def primitive_ref(key: Any, name: Any, stored: StoredKeys) -> tuple[int | None, str | None]:
    """The id and name of the primitive an engine ``key`` names (``None`` when none)."""
    if key is None:
        return None, None
    key = str(key)
    if key in stored:
        return stored[key]
    return (int(key) if key.isdigit() else None), (None if name is None else str(name))


def _number(value: Any) -> float | None:
    return None if value is None else float(value)


def _segment(
    seg: Mapping[str, Any], stored: StoredKeys, reused: frozenset[str] = frozenset()
) -> dict[str, Any]:
    primitive_id, name = primitive_ref(seg["primitive_key"], seg["primitive_name"], stored)
    runner_id, runner_name = primitive_ref(
        seg.get("runner_up_key"), seg.get("runner_up_name"), stored
    )
    posterior = []
    for entry in seg.get("posterior", []):
        entry_id, entry_name = primitive_ref(entry["key"], entry["name"], stored)
        posterior.append(
            {
                "primitive_id": entry_id,
                "name": entry_name,
                "probability": float(entry["probability"]),
            }
        )
    amplitude = seg.get("amplitude")
    return {
        "start": int(seg["start"]),
        "end": int(seg["end"]),
        "t_start": float(seg["t_start"]),
        "t_end": float(seg["t_end"]),
        "primitive_id": primitive_id,
        "primitive_name": name,
        "learned": bool(seg["learned"]) and str(seg["primitive_key"]) not in reused,
        "score": seg["score"],
        "tau": seg["tau"],
        "goal": list(seg["goal"]),
        "fit_start": int(seg.get("fit_start", seg["start"])),
        "fit_end": int(seg.get("fit_end", int(seg["end"]) - 1)),
        "amplitude": [float(a) for a in amplitude] if amplitude else None,
        "confidence": _number(seg.get("confidence")),
        "runner_up_id": runner_id,
        "runner_up_name": runner_name,
        "margin": _number(seg.get("margin")),
        "margin_new": _number(seg.get("margin_new")),
        "posterior": posterior,
        "uncertain": bool(seg.get("uncertain", False)),
    }


def _run(
    run: Mapping[str, Any], stored: StoredKeys, reused: frozenset[str] = frozenset()
) -> dict[str, Any]:
    primitive_id, name = primitive_ref(run["primitive_key"], run["primitive_name"], stored)
    return {
        "start": int(run["start"]),
        "end": int(run["end"]),
        "t_start": float(run["t_start"]),
        "t_end": float(run["t_end"]),
        "primitive_id": primitive_id,
        "primitive_name": name,
        "learned": bool(run["learned"]) and str(run["primitive_key"]) not in reused,
        "first": int(run["first"]),
        "count": int(run["count"]),
    }


def result_document(
    outcome: Mapping[str, Any], stored: StoredKeys, reused: StoredKeys | None = None
) -> dict[str, Any]:
    """The stored result of :func:`service.jobs.tasks.segment_recording`'s ``outcome``.

    ``stored`` maps the keys of the primitives the job learned to the ids and names they
    were stored under. ``reused`` maps the keys of learned primitives that matched one
    added to the library while the job ran to that primitive: their segments and runs
    name it, with ``learned`` false, and they are not among ``learned_primitives``.
    """
    window = outcome.get("window")
    names = {**stored, **(reused or {})}
    again = frozenset(reused or {})
    return {
        "segments": [_segment(seg, names, again) for seg in outcome["segments"]],
        "runs": [_run(run, names, again) for run in outcome.get("runs", [])],
        "window": None if window is None else [float(w) for w in window],
        "learned_primitives": [primitive_id for primitive_id, _ in stored.values()],
        "n_samples": int(outcome["n_samples"]),
        "sample_rate": float(outcome["sample_rate"]),
        "t0_ns": outcome.get("t0_ns"),
        "warnings": list(outcome.get("warnings", [])),
        "parts": outcome.get("parts", []),
        "gaps": outcome.get("gaps", []),
    }
