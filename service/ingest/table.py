"""A parsed tabular recording: columns of numbers grouped into bodies or markers."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from service.ingest.errors import AmbiguousStreamError, StreamNotFoundError
from service.ingest.options import ReadOptions, StreamInfo
from service.ingest.raw import RawStream


@dataclass(frozen=True)
class Table:
    """Numeric columns of a CSV/TSV/TRC file with their grouping into streams.

    Attributes
    ----------
    times_ns : ndarray of int64, shape (n_rows,)
        Time of each row in nanoseconds.
    values : ndarray of float64, shape (n_rows, n_columns)
        Position columns in the source unit; NaN for empty cells.
    columns : tuple of str, length n_columns
        Column names (``"RASI.X"``...).
    groups : dict of str to tuple of int
        Stream name (body, marker or ``"csv"``) to the indices of its columns.
    source_units : str
        Length unit the file states, ``""`` when none.
    nominal_rate : float or None
        Rate in Hz the file states.
    lines : ndarray of int64, shape (n_rows,)
        1-based physical line of each row.
    warnings : tuple of str
    """

    times_ns: NDArray[np.int64]
    values: NDArray[np.float64]
    columns: tuple[str, ...]
    groups: dict[str, tuple[int, ...]]
    source_units: str = ""
    nominal_rate: float | None = None
    lines: NDArray[np.int64] | None = None
    warnings: tuple[str, ...] = field(default_factory=tuple)

    def stream(self, name: str, indices: tuple[int, ...]) -> RawStream:
        """Return the columns ``indices`` as one :class:`RawStream` called ``name``."""
        return RawStream(
            name=name,
            times_ns=self.times_ns,
            positions=_columns(self.values, indices),
            channels=tuple(self.columns[i] for i in indices),
            source_units=self.source_units,
            nominal_rate=self.nominal_rate,
            ordered=True,
            lines=self.lines,
            warnings=self.warnings,
        )

    def stream_infos(self) -> tuple[StreamInfo, ...]:
        """Describe every group as a :class:`StreamInfo`."""
        rate = self.nominal_rate or _median_rate(self.times_ns)
        return tuple(
            StreamInfo(
                name=name,
                dof=len(idx),
                n_samples=int(np.count_nonzero(np.any(np.isfinite(self.values[:, idx]), axis=1))),
                sample_rate=rate,
                units=self.source_units,
                channels=tuple(self.columns[i] for i in idx),
            )
            for name, idx in self.groups.items()
        )


def _columns(values: NDArray[np.float64], indices: tuple[int, ...]) -> NDArray[np.float64]:
    """``values[:, indices]``; a view when the indices are a run (a big table is not copied)."""
    if indices and list(indices) == list(range(indices[0], indices[0] + len(indices))):
        return values[:, indices[0] : indices[0] + len(indices)]
    return values[:, list(indices)]


def _median_rate(times_ns: NDArray[np.int64]) -> float:
    steps = np.diff(times_ns)
    steps = steps[steps > 0]
    return float(1e9 / np.median(steps)) if steps.size else 0.0


def select_from_table(table: Table, options: ReadOptions) -> RawStream:
    """Pick the stream ``options`` ask for: explicit ``columns``, a ``body``, or the only group.

    Raises
    ------
    StreamNotFoundError
        A named column or body is absent.
    AmbiguousStreamError
        Several groups and no choice.
    """
    if options.columns:
        indices = tuple(_column_index(table, c) for c in options.columns)
        return table.stream(",".join(options.columns), indices)
    wanted = options.body or options.topic
    names = tuple(table.groups)
    if wanted is not None:
        match, indices = _find_group(table, wanted)
        return table.stream(match, indices)
    if len(names) == 1:
        return table.stream(names[0], table.groups[names[0]])
    raise AmbiguousStreamError(
        f"{len(names)} bodies/markers and none chosen; pass body= one of: "
        + ", ".join(names[:60])
        + (" ..." if len(names) > 60 else ""),
        names,
    )


def _find_group(table: Table, wanted: str) -> tuple[str, tuple[int, ...]]:
    if wanted in table.groups:
        return wanted, table.groups[wanted]
    folded = {name.casefold(): name for name in table.groups}
    if wanted.casefold() in folded:
        name = folded[wanted.casefold()]
        return name, table.groups[name]
    suffix = [n for n in table.groups if n.split(":")[-1].casefold() == wanted.casefold()]
    if len(suffix) == 1:
        return suffix[0], table.groups[suffix[0]]
    prefixed = _prefix_group(table, wanted)
    if prefixed:
        return wanted, prefixed
    raise StreamNotFoundError(
        f"no body or marker {wanted!r}; found: " + ", ".join(list(table.groups)[:60]),
        tuple(table.groups),
    )


def _prefix_group(table: Table, wanted: str) -> tuple[int, ...]:
    """Columns named ``wanted<sep>...`` of a single-group table form an ad-hoc group."""
    if len(table.groups) != 1:
        return ()
    seps = ("_", ".", ":", " ")
    idx = tuple(
        i
        for i, col in enumerate(table.columns)
        if any(col.casefold().startswith(wanted.casefold() + s) for s in seps)
    )
    return idx


def _column_index(table: Table, wanted: str) -> int:
    if wanted in table.columns:
        return table.columns.index(wanted)
    folded = [c.casefold() for c in table.columns]
    if wanted.casefold() in folded:
        return folded.index(wanted.casefold())
    if wanted.strip().isdigit() and f"c{wanted.strip()}" in table.columns:
        return table.columns.index(f"c{wanted.strip()}")
    if wanted.strip().isdigit() and int(wanted) < len(table.columns):
        return int(wanted)
    raise StreamNotFoundError(
        f"no column {wanted!r}; columns are: " + ", ".join(table.columns[:80]),
        table.columns,
    )
