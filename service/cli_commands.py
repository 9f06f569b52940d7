"""What ``dmpseg segment`` and ``dmpseg library ...`` do, on the SQLite file directly."""

from __future__ import annotations

import argparse
import json
import sys
from typing import Any

from service.jobs import tasks
from service.jobs.learned import learned_matcher
from service.jobs.options import confidence_option, segment_window
from service.settings import Settings
from service.store import Store

EXPORT_FORMAT = "dmpseg-library"


class TerminalProgress:
    """A one-line progress bar on stderr (silent when stderr is not a terminal)."""

    def __init__(self, label: str) -> None:
        self._label = label
        self._shown = -1
        self._tty = sys.stderr.isatty()

    def __call__(self, fraction: float) -> None:
        percent = int(100 * min(1.0, max(0.0, fraction)))
        if not self._tty or percent == self._shown:
            return
        self._shown = percent
        bar = "#" * (percent // 4)
        sys.stderr.write(f"\r{self._label} [{bar:<25}] {percent:3d}%")
        if percent == 100:
            sys.stderr.write("\n")
        sys.stderr.flush()


def _fail(problem: dict[str, Any]) -> int:
    print(f"dmpseg: {problem['title']}: {problem['detail']}", file=sys.stderr)
    return 1


def segment(args: argparse.Namespace, settings: Settings, reader: dict[str, Any]) -> int:
    """Segment a file against a library, store the job and any learned primitives."""
    data = args.file.read_bytes()
    store = Store(settings.db)
    try:
        library = store.libraries.get(args.library)
        inspected = tasks.inspect_recording(data, reader)
        if not inspected["ok"]:
            return _fail(inspected["problem"])
        recording = store.recordings.add(
            data,
            inspected["format"],
            {
                "streams": inspected["streams"],
                "warnings": inspected["warnings"],
                "reader": reader,
                "filename": args.file.name,
            },
        )
        options = {
            "reader": reader,
            "segment": {
                "method": args.method,
                "search": args.search,
                "learn": (not args.no_learn) and args.method == "dmp",
                "threshold": args.threshold,
                **segment_window(args.min_duration, args.max_duration),
                **confidence_option(args.min_confidence),
            },
        }
        job = store.jobs.create(library.name, recording.id, options)
        job, primitives = store.jobs.start(job.id)
        payload = tasks.library_payload(primitives)
        try:
            outcome = tasks.segment_recording(
                data,
                {**reader, "max_bytes": settings.max_upload_bytes},
                payload,
                options["segment"],
                library.dof,
                TerminalProgress(args.file.name),
            )
        except KeyboardInterrupt:
            store.jobs.fail(
                job.id,
                {
                    "type": "about:blank",
                    "title": "Interrupted",
                    "status": 500,
                    "detail": "interrupted on the terminal",
                },
            )
            raise
        if not outcome["ok"]:
            store.jobs.fail(job.id, outcome["problem"])
            return _fail(outcome["problem"])
        done = store.jobs.succeed(job.id, outcome, match=learned_matcher(options["segment"]))
    finally:
        store.close()
    if getattr(args, "plot", None):
        from service.outputs.plots import write_segmentation_plot

        write_segmentation_plot(args.plot, data, reader, done.result or {}, title=args.file.name)
    if args.json:
        print(
            json.dumps(
                {
                    "id": done.id,
                    "library": done.library,
                    "library_version": done.library_version,
                    **(done.result or {}),
                },
                indent=2,
            )
        )
    else:
        _print_segments(done.result or {})
    return 0


def _print_segments(result: dict[str, Any]) -> None:
    print(
        f"{'start':>7} {'end':>7} {'t_start':>8} {'t_end':>8}  {'score':>8}  {'conf':>5}  primitive"
    )
    for s in result.get("segments", []):
        score = "" if s["score"] is None else f"{s['score']:8.3f}"
        confidence = "" if s.get("confidence") is None else f"{s['confidence']:5.2f}"
        mark = " (learned)" if s["learned"] else ""
        if s.get("uncertain"):
            mark += f" (uncertain; runner-up {s.get('runner_up_name')})"
        print(
            f"{s['start']:>7} {s['end']:>7} {s['t_start']:>8.3f} {s['t_end']:>8.3f}  "
            f"{score:>8}  {confidence:>5}  {s['primitive_name']} [{s['primitive_id']}]{mark}"
        )
    for run in result.get("runs", []):
        if run["count"] > 1:
            print(
                f"run: {run['primitive_name']} x{run['count']}, "
                f"{run['t_start']:.3f}-{run['t_end']:.3f} s"
            )
    for warning in result.get("warnings", []):
        print(f"warning: {warning}", file=sys.stderr)


def library(args: argparse.Namespace, settings: Settings, reader: dict[str, Any]) -> int:
    """``dmpseg library list|create|train|export|import|delete``."""
    store = Store(settings.db)
    try:
        return _LIBRARY_ACTIONS[args.action](args, store, reader, settings)
    finally:
        store.close()


def _list(args: argparse.Namespace, store: Store, reader: dict, settings: Settings) -> int:
    records = store.libraries.list()
    if args.json:
        print(
            json.dumps(
                [
                    {
                        "name": r.name,
                        "dof": r.dof,
                        "version": r.version,
                        "n_primitives": r.n_primitives,
                    }
                    for r in records
                ],
                indent=2,
            )
        )
    for r in [] if args.json else records:
        print(f"{r.name}\tdof={r.dof}\tprimitives={r.n_primitives}\tversion={r.version}")
    return 0


def _create(args: argparse.Namespace, store: Store, reader: dict, settings: Settings) -> int:
    record = store.libraries.create(args.name, args.dof)
    print(f"created library {record.name} (dof {record.dof})")
    return 0


def _train(args: argparse.Namespace, store: Store, reader: dict, settings: Settings) -> int:
    lib = store.libraries.get(args.name)
    files = [(path.name, path.read_bytes()) for path in args.files]
    outcome = tasks.train_from_files(
        files,
        {**reader, "max_bytes": settings.max_upload_bytes},
        args.primitive,
        args.n_basis,
        lib.dof,
        kind=args.kind,
        dof_groups=args.dof_groups,
    )
    if not outcome["ok"]:
        return _fail(outcome["problem"])
    record = store.primitives.add(lib.name, args.primitive, "demonstrations", outcome["parameters"])
    kind = record.parameters.get("kind", "discrete")
    print(f"trained primitive {record.name} [{record.id}] ({kind}) in {lib.name}")
    return 0


def _export(args: argparse.Namespace, store: Store, reader: dict, settings: Settings) -> int:
    lib = store.libraries.get(args.name)
    document = {
        "format": EXPORT_FORMAT,
        "version": 1,
        "name": lib.name,
        "dof": lib.dof,
        "primitives": [
            {"name": p.name, "origin": p.origin, "parameters": p.parameters}
            for p in store.primitives.all(lib.name)
        ],
    }
    text = json.dumps(document, indent=1)
    if args.output:
        args.output.write_text(text)
    else:
        print(text)
    return 0


def _import(args: argparse.Namespace, store: Store, reader: dict, settings: Settings) -> int:
    from engine import Primitive

    document = json.loads(args.file.read_text())
    if not isinstance(document, dict) or document.get("format") != EXPORT_FORMAT:
        raise ValueError(f"{args.file} is not a 'dmpseg library export' JSON document")
    name, dof = args.name or document["name"], int(document["dof"])
    items = []
    for item in document["primitives"]:
        primitive = Primitive.from_dict(item["parameters"])
        if primitive.n_dof != dof:
            raise ValueError(f"primitive {item['name']!r} has {primitive.n_dof} DOF, not {dof}")
        items.append((item["name"], "imported", primitive.to_dict()))
    store.primitives.create_library_with(name, dof, items)
    print(f"imported library {name} with {len(items)} primitives")
    return 0


def _delete(args: argparse.Namespace, store: Store, reader: dict, settings: Settings) -> int:
    store.libraries.delete(args.name)
    print(f"deleted library {args.name}")
    return 0


_LIBRARY_ACTIONS = {
    "list": _list,
    "create": _create,
    "train": _train,
    "export": _export,
    "import": _import,
    "delete": _delete,
}
