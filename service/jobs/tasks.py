"""The functions worker processes run: plain data in, plain ``dict`` out.

Each task returns ``{"ok": True, ...}`` or ``{"ok": False, "problem": {...}}``; engine
and ingest errors become problem documents here, in the worker, so no exception object
has to cross the process boundary. The engine and the readers are imported inside the
tasks, so importing the service does not load them.
"""

from __future__ import annotations

import functools
import json
import logging
import math
import traceback
from collections.abc import Callable, Iterable
from typing import Any

from service.problems import make_problem, problem_from_exception

logger = logging.getLogger(__name__)

Outcome = dict[str, Any]


def _guarded(work: Callable[[], Outcome]) -> Outcome:
    """Run ``work``; turn bad-input errors into problems, bugs into a 500 problem."""
    try:
        return {"ok": True, **work()}
    except ImportError as exc:
        return {
            "ok": False,
            "problem": make_problem(
                503,
                "engine-unavailable",
                "Engine unavailable",
                f"a component is not installed or not ready: {exc}",
            ),
        }
    except ValueError as exc:
        return {"ok": False, "problem": problem_from_exception(exc)}
    except Exception as exc:  # a bug: report it as the job's error instead of crashing
        logger.error("task failed: %s", traceback.format_exc())
        return {"ok": False, "problem": problem_from_exception(exc)}


def build_read_options(fields: dict[str, Any]) -> Any:
    """``service.ingest.ReadOptions`` from the plain reader fields."""
    from service.ingest import ReadOptions

    known = {k: v for k, v in fields.items() if v is not None}
    if "columns" in known:
        known["columns"] = tuple(known["columns"])
    if "time_range" in known:
        known["time_range"] = tuple(known["time_range"])
    return ReadOptions(**known)


def _check_dof(n_dof: int, expected: int | None, what: str) -> None:
    from engine import LibraryMismatchError

    if expected is not None and n_dof != expected:
        raise LibraryMismatchError(
            f"{what} has {n_dof} degrees of freedom but the library holds {expected}-DOF primitives"
        )


def inspect_recording(data: bytes, reader: dict[str, Any]) -> Outcome:
    """What the readers find in a recording: format, streams, warnings.

    When the reader fields choose a stream (``topic``, ``body`` or ``columns``), or
    set ``max_gap``, ``split`` or ``time_range`` on a recording of one stream, the
    stream is also read, so a bad choice fails now; its shape is ``selected``.
    """

    def work() -> Outcome:
        from service.ingest import inspect_recording as inspect
        from service.ingest import read_trajectories
        from service.jobs.options import READER_CHOICES

        options = build_read_options(reader)
        info = inspect(data, options)
        selected = None
        chose = [k for k in READER_CHOICES if reader.get(k)]
        if chose and (len(info.streams) == 1 or set(chose) & {"topic", "body", "columns"}):
            parts = read_trajectories(data, options)
            selected = {
                "dof": parts[0].n_dof,
                "n_samples": sum(p.n_samples for p in parts),
                "sample_rate": float(parts[0].sample_rate),
                "parts": len(parts),
            }
        return {
            "selected": selected,
            "format": info.format,
            "streams": [
                {
                    "name": s.name,
                    "dof": int(s.dof),
                    "n_samples": int(s.n_samples),
                    "sample_rate": float(s.sample_rate),
                    "units": s.units,
                    "channels": list(s.channels),
                }
                for s in info.streams
            ],
            "warnings": list(info.warnings),
        }

    return _guarded(work)


def parse_dof_groups(text: str) -> tuple[tuple[int, ...], ...]:
    """``"0,1,2;3,4,5"``: groups of DOF indexes (split by ``;``), each keeping its own phase.

    Raises
    ------
    ValueError
        If a group holds something other than integers.
    """
    try:
        return tuple(tuple(int(d) for d in g.split(",")) for g in text.split(";") if g.strip())
    except ValueError:
        raise ValueError(
            f"dof_groups must be DOF indexes, groups split by ';', e.g. '0,1,2;3,4,5', got {text!r}"
        ) from None


def train_from_files(
    files: list[tuple[str, bytes]],
    reader: dict[str, Any],
    name: str,
    n_basis: int,
    dof: int | None,
    kind: str = "auto",
    dof_groups: str | tuple[tuple[int, ...], ...] | None = None,
) -> Outcome:
    """Train one primitive from demonstration files; returns ``parameters``.

    Demonstrations recorded at different rates are resampled to the first one's rate.
    ``kind`` and ``dof_groups`` are :func:`engine.train_primitive`'s: ``auto`` trains a
    rhythmic primitive when the demonstrations repeat a unit; ``dof_groups`` may also be
    the text :func:`parse_dof_groups` reads.
    """

    def work() -> Outcome:
        import engine
        from service.ingest import read_trajectory

        demos, warnings, rate = [], [], reader.get("rate")
        for filename, data in files:
            fields = reader if rate is None else {**reader, "rate": rate}
            trajectory = read_trajectory(data, build_read_options(fields))
            rate = rate or trajectory.sample_rate
            _check_dof(trajectory.n_dof, dof, f"demonstration {filename!r}")
            demos.append(trajectory.positions)
            warnings.extend(f"{filename}: {w}" for w in trajectory.warnings)
        groups = parse_dof_groups(dof_groups) if isinstance(dof_groups, str) else dof_groups
        primitive = engine.train_primitive(
            demos, 1.0 / float(rate), name=name, n_basis=n_basis, kind=kind, dof_groups=groups
        )
        return {"parameters": primitive.to_dict(), "warnings": warnings}

    return _guarded(work)


#: Library primitives a worker keeps built between jobs (a few libraries' worth).
PRIMITIVES_KEPT = 128


def library_payload(records: Iterable[Any]) -> list[dict[str, Any]]:
    """What a worker is sent of stored primitives (``service.store.PrimitiveRecord``):
    ``{"key": str(id), "name", "document"}``, the model as the store holds it (JSON text)."""
    return [{"key": str(r.id), "name": r.name, "document": r.document} for r in records]


@functools.lru_cache(maxsize=PRIMITIVES_KEPT)
def _stored_primitive(key: str, name: str, document: str) -> Any:
    """The primitive of a stored document under its current name, built once per worker."""
    from engine import Primitive

    parameters = json.loads(document)
    parameters["name"] = name
    return Primitive.from_dict(parameters, key=key)


def library_of(primitives: list[dict[str, Any]]) -> list[Any]:
    """``engine.Primitive`` objects of a library payload.

    An item is ``{"key", "name", "document"}`` (:func:`library_payload`; built once per
    process for each distinct key, name and document, and then shared by the jobs, as
    ``engine.segment`` leaves its library unchanged) or ``{"key", "parameters"}`` with
    :meth:`engine.Primitive.to_dict` output (built each time).
    """
    from engine import Primitive

    return [
        _stored_primitive(p["key"], p["name"], p["document"])
        if "document" in p
        else Primitive.from_dict(p["parameters"], key=p["key"])
        for p in primitives
    ]


def segment_recording(
    data: bytes,
    reader: dict[str, Any],
    primitives: list[dict[str, Any]],
    options: dict[str, Any],
    dof: int,
    progress: Callable[[float], None] | None = None,
) -> Outcome:
    """Segment a recording against a library.

    Parameters
    ----------
    primitives : list of dict
        Per library primitive, ``{"key": str(id), "name", "document"}``
        (:func:`library_payload`) or ``{"key": str(id), "parameters": Primitive.to_dict()}``.
    options : dict
        Fields of :class:`engine.SegmentOptions`.

    Returns ``segments`` (with engine keys), ``learned`` (``[{"key", "parameters"}]``),
    ``n_samples``, ``sample_rate`` and ``warnings``.
    """

    def work() -> Outcome:
        from service.ingest import read_trajectories

        trajectories = read_trajectories(data, build_read_options(reader))
        _check_dof(trajectories[0].n_dof, dof, "the recording")
        return _segment_parts(trajectories, library_of(primitives), options, progress)

    return _guarded(work)


def _segment_parts(
    trajectories: Any,
    library: list[Any],
    options: dict[str, Any],
    progress: Callable[[float], None] | None,
) -> Outcome:
    """``engine.segment`` on each gap-free part, in the whole recording's time base.

    A primitive learned in one part joins the library of the parts after it, so a new
    movement that recurs after a gap is recognised there. Runs are the engine's, per part
    (a gap ends a run); the window is the union of the parts' windows.
    """
    import engine
    from engine import SegmentOptions
    from service.jobs.parts import part_progress, place, shifted_run, shifted_segment

    segment_options = SegmentOptions(**options)
    parts = place(trajectories)
    segments: list[dict[str, Any]] = []
    runs: list[dict[str, Any]] = []
    windows: list[list[float]] = []
    learned: list[Any] = []
    notes: list[str] = []
    total = sum(parts.lengths)
    done = 0
    shortest_s, shortest = 0.0, 0  # a lone part is not skipped: engine.segment says why
    if len(trajectories) > 1:
        shortest_s = engine.segment_window(library, segment_options).shortest
        shortest = int(math.ceil(shortest_s * trajectories[0].sample_rate)) + 1
    for index, (trajectory, offset) in enumerate(zip(trajectories, parts.offsets, strict=True)):
        if len(trajectories) > 1 and trajectory.n_samples < shortest:
            notes.append(
                f"part {index + 1} of {len(trajectories)} "
                f"({(trajectory.n_samples - 1) * trajectory.dt:.3f} s) is shorter than the "
                f"shortest segment ({shortest_s:.3g} s): not segmented"
            )
            done += trajectory.n_samples
            continue
        result = engine.segment(
            trajectory.positions,
            trajectory.dt,
            [*library, *learned],
            segment_options,
            progress=part_progress(progress, done, trajectory.n_samples, total),
        )
        done += trajectory.n_samples
        # the engine keys a run's new primitives new-1, new-2...: with several parts
        # each part's are renamed so that they differ from the earlier parts' ones
        keys = {
            p.key: p.key if len(trajectories) == 1 else f"part{index + 1}-{p.key}"
            for p in result.learned
        }
        learned.extend(p.with_(key=keys[p.key]) for p in result.learned)
        document = result.to_dict()
        for run in document["runs"]:
            runs.append(_renamed(shifted_run(run, offset, parts.dt, len(segments)), keys))
        for segment in document["segments"]:
            segments.append(_renamed(shifted_segment(segment, offset, parts.dt), keys))
        if "window" in document:
            windows.append(document["window"])
    if not segments:  # every part too short: the engine says why for the longest
        longest = max(trajectories, key=lambda t: t.n_samples)
        engine.segment(longest.positions, longest.dt, library, segment_options)
    part_docs, gap_docs = parts.documents()
    warnings = [w for t in trajectories for w in t.warnings] + notes
    return {
        "segments": segments,
        "runs": runs,
        "window": [min(w[0] for w in windows), max(w[1] for w in windows)] if windows else None,
        "learned": [{"key": p.key, "parameters": p.to_dict()} for p in learned],
        "n_samples": parts.n_samples,
        "sample_rate": float(trajectories[0].sample_rate),
        "t0_ns": int(trajectories[0].timestamps_ns[0]),
        "warnings": list(dict.fromkeys(warnings)),
        "parts": part_docs,
        "gaps": gap_docs,
    }


def _renamed(document: dict[str, Any], keys: dict[str, str]) -> dict[str, Any]:
    """A segment or run of a part with its learned primitives' keys renamed by ``keys``.

    The primitive, the runner-up and every hypothesis of the posterior are renamed.
    """
    out = dict(document)
    for field in ("primitive_key", "runner_up_key"):
        if out.get(field) is not None:
            out[field] = keys.get(out[field], out[field])
    if "posterior" in out:
        out["posterior"] = [
            {**entry, "key": keys.get(entry["key"], entry["key"])} for entry in out["posterior"]
        ]
    return out
