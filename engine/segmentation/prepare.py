"""A library's data-independent tables built ahead of a run (:func:`prepare_library`).

The tables a segmentation builds for its library (response banks, prefix sums, factor
tables, the stacked arrays of :mod:`engine.matching.bank_stack`) depend on the
primitives and on the run's grid (sample period, window of durations, search), never on
the recording, and are memoised by content. Building them here, for the grid of the
recordings to come, leaves nothing for the first segmentation to build. The engine
decides nothing about when or where: a caller (the service's warm-up) does.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from engine.errors import InvalidTrajectoryError, LibraryMismatchError
from engine.primitives.primitive import Primitive
from engine.segmentation.pipeline import library_matcher
from engine.segmentation.result import SegmentOptions


def prepare_library(
    library: Sequence[Primitive], dt: float, options: SegmentOptions | None = None
) -> int:
    """Build the data-independent tables :func:`segment` needs for ``library`` ahead.

    A segmentation at sample period ``dt`` with ``options`` then finds the library's
    response banks, factor tables and stacked arrays in the engine's in-memory memos
    (keyed by content and grid) instead of building them. Nothing is read or written
    outside the process; the DTW baseline has no such tables, and a rhythmic primitive's
    rows are built by each run (they are not memoised).

    Parameters
    ----------
    library : sequence of Primitive
        Primitives with one number of DOF.
    dt : float
        Sample period of the recordings to come, in seconds.
    options : SegmentOptions, optional
        The options they will be segmented with (the grid follows the window of
        durations, :func:`engine.segmentation.window.segment_window` of the library and
        the options, and ``search``).

    Returns
    -------
    int
        The number of primitives prepared (0 for DTW or an empty library).
    """
    options = options or SegmentOptions()
    if not (np.isfinite(dt) and dt > 0):
        raise InvalidTrajectoryError(f"dt must be a positive number of seconds, got {dt}")
    if options.method != "dmp" or not library:
        return 0
    n_dof = library[0].n_dof
    for p in library:
        if p.n_dof != n_dof:
            raise LibraryMismatchError(f"primitive {p.name!r} has {p.n_dof} DOF, not {n_dof}")
    still = np.zeros((2, n_dof))  # the tables follow the grid, never the data
    matcher = library_matcher(still, dt, library, options, velocity=still)
    matcher.prepare()
    return len(library)
