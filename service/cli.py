"""The ``dmpseg`` command: ``serve``, ``segment`` and ``library ...``.

``segment`` and ``library`` work directly on the SQLite file, without a server, for
batch use in a lab's scripts.
"""

from __future__ import annotations

import argparse
import logging
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from service.settings import Settings


def _settings(args: argparse.Namespace) -> Settings:
    """Settings from the environment, overridden by ``--db`` / ``--workers``."""
    overrides: dict[str, Any] = {}
    if getattr(args, "db", None):
        overrides["db"] = Path(args.db)
    if getattr(args, "workers", None):
        overrides["workers"] = args.workers
    return Settings(**overrides)


def _add_reader_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--topic", help="MCAP topic to read")
    parser.add_argument("--body", help="rigid body or marker to read")
    parser.add_argument("--columns", help="CSV position columns, comma-separated")
    parser.add_argument("--rate", type=float, help="resample to this rate (Hz)")
    parser.add_argument("--max-gap", type=float, help="seconds: longer gaps refused or split")
    parser.add_argument("--split", action="store_true", help="split at gaps longer than --max-gap")
    parser.add_argument("--time-range", help="seconds from the first sample: START,END")


def _reader(args: argparse.Namespace) -> dict[str, Any]:
    from service.jobs.options import reader_options

    return reader_options(
        topic=args.topic,
        body=args.body,
        columns=args.columns,
        rate=args.rate,
        max_gap=args.max_gap,
        split=args.split,
        time_range=args.time_range,
    )


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of ``dmpseg``."""
    parser = argparse.ArgumentParser(
        prog="dmpseg",
        description=("Segment motion-capture recordings into Dynamic Movement Primitives."),
    )
    commands = parser.add_subparsers(dest="command", required=True)

    serve = commands.add_parser("serve", help="run the HTTP service")
    serve.add_argument("--host", default="127.0.0.1")
    serve.add_argument("--port", type=int, default=8000)
    serve.add_argument("--db", help="SQLite file (default: $DMPSEG_DB or data/dmpseg.sqlite3)")
    serve.add_argument("--workers", type=int, help="worker processes (default: one per core)")
    serve.add_argument("--log-level", default="info")

    segment = commands.add_parser("segment", help="segment a recording without a server")
    segment.add_argument("file", type=Path)
    segment.add_argument("--library", required=True)
    segment.add_argument("--db")
    segment.add_argument("--method", choices=["dmp", "dtw"], default="dmp")
    segment.add_argument("--search", choices=["greedy", "global"], default="global")
    segment.add_argument("--no-learn", action="store_true", help="do not learn new primitives")
    segment.add_argument("--threshold", type=float)
    segment.add_argument("--min-duration", type=float, help="shortest piece, seconds")
    segment.add_argument("--max-duration", type=float, help="longest piece, seconds")
    segment.add_argument(
        "--min-confidence", type=float, help="mark segments less sure than this (0-1) uncertain"
    )
    segment.add_argument("--json", action="store_true", help="print the result as JSON")
    segment.add_argument(
        "--plot", type=Path, help="also write the segmentation plot (.png, or .svg by suffix)"
    )
    _add_reader_arguments(segment)

    from service.client.folder_upload import add_arguments as add_upload_arguments

    add_upload_arguments(
        commands.add_parser("upload", help="send recordings to a server and collect the results")
    )

    library = commands.add_parser("library", help="manage libraries").add_subparsers(
        dest="action", required=True
    )
    for name, help_text in (
        ("list", "list libraries"),
        ("create", "create a library"),
        ("train", "train a primitive from demonstration files"),
        ("export", "write a library as JSON"),
        ("import", "create a library from exported JSON"),
        ("delete", "delete a library"),
    ):
        sub = library.add_parser(name, help=help_text)
        sub.add_argument("--db")
        if name in ("create", "train", "export", "delete"):
            sub.add_argument("name", help="library name")
    library.choices["list"].add_argument("--json", action="store_true")
    library.choices["create"].add_argument("--dof", type=int, required=True)
    train = library.choices["train"]
    train.add_argument("--primitive", required=True, help="name of the new primitive")
    train.add_argument("files", type=Path, nargs="+")
    train.add_argument("--n-basis", type=int, default=20)
    train.add_argument(
        "--kind",
        choices=["auto", "discrete", "rhythmic", "units"],
        default="auto",
        help="auto: rhythmic when the demonstrations repeat a unit (default); units: a "
        "discrete primitive of the repeated unit",
    )
    train.add_argument(
        "--dof-groups",
        help="groups of DOF indexes that each keep their own phase in a match (two arms), "
        "e.g. '0,1,2;3,4,5'",
    )
    _add_reader_arguments(train)
    library.choices["export"].add_argument("-o", "--output", type=Path)
    library.choices["import"].add_argument("file", type=Path)
    library.choices["import"].add_argument("--name", help="library name (default: the file's)")
    return parser


def _serve(args: argparse.Namespace) -> int:
    import uvicorn

    from service.api.app import create_app

    logging.basicConfig(
        level=args.log_level.upper(), format="%(asctime)s %(levelname)s %(name)s: %(message)s"
    )
    uvicorn.run(
        create_app(_settings(args)), host=args.host, port=args.port, log_level=args.log_level
    )
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``dmpseg`` script; returns the exit status."""
    args = build_parser().parse_args(argv)
    if args.command == "serve":
        return _serve(args)
    if args.command == "upload":
        from service.client.folder_upload import run as upload

        return upload(args)
    from service import cli_commands
    from service.store import StoreError

    try:
        if args.command == "segment":
            return cli_commands.segment(args, _settings(args), _reader(args))
        return cli_commands.library(
            args, _settings(args), _reader(args) if args.action == "train" else {}
        )
    except (StoreError, ValueError, OSError) as exc:
        print(f"dmpseg: error: {exc}", file=sys.stderr)
        return 1


def run() -> None:
    """``python -m service.cli``."""
    sys.exit(main())


if __name__ == "__main__":
    run()
