"""The kinesthetic demonstrations of ``benchmarks.real``: loading, resampling, folds, rows.

The files live in ``../shared/data/kinesthetic`` beside the repository (or
``$DMPSEG_SHARED_DATA/kinesthetic``, the variable pointing at ``shared/data``); they are
copyleft (SimPL-2.0) and are never copied into the project. Only the end-effector
position (x, y, z, metres) is used.

* ``CarrotGrating_robot.mat``: 12 demonstrations at 100 Hz, phases reach, grate,
  retract; 3 sessions of 4 near-copies, so a fold holds out a whole session.
* ``circular_wiping_dataset.mat``: 4 demonstrations, each with its own sample period
  (0.0098-0.0125 s), phases approach, wipe, retract; leave one out. The first ends with
  7 samples of a next repetition: a final phase shorter than :data:`MIN_FINAL_PHASE_S`
  is dropped from the recording and the truth.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from benchmarks.real_metrics import Span
from engine import SegmentOptions

FloatArray = NDArray[np.float64]

ENV_VAR = "DMPSEG_SHARED_DATA"
REPO_ROOT = Path(__file__).resolve().parents[1]
CARROT_FILE = "CarrotGrating_robot.mat"
WIPING_FILE = "circular_wiping_dataset.mat"
CARROT_DT_S = 0.01  # not stored; 100 Hz is the reading the README gives
MIN_FINAL_PHASE_S = 0.3
TASK_NAMES = ("carrot", "wiping")
#: The in-process path resamples every recording to this period (seconds).
ENGINE_DT_S = 0.01


@dataclass(frozen=True)
class Row:
    """One way of segmenting the held-out recordings (a row of the table).

    Attributes
    ----------
    key : str
        ``complete``, ``learn-off``, ``removed`` or ``dtw``.
    title : str
        What the table prints.
    options : SegmentOptions
        The engine's options, the service's defaults but for ``method`` and ``learn``.
    remove : bool
        Segment once per phase label with that label's primitive removed.
    service_fields : dict
        The form fields of ``POST /segmentations`` that say the same (only those that
        differ from the service's defaults).
    """

    key: str
    title: str
    options: SegmentOptions
    remove: bool
    service_fields: dict


ROWS = (
    Row("complete", "DMP complete (learn on)", SegmentOptions(), False, {}),
    Row(
        "learn-off",
        "DMP complete (learn off)",
        SegmentOptions(learn=False),
        False,
        {"learn": False},
    ),
    Row("removed", "DMP removed (learn on)", SegmentOptions(), True, {}),
    Row("dtw", "DTW complete", SegmentOptions(method="dtw", learn=False), False, {"method": "dtw"}),
)


@dataclass(frozen=True)
class Recording:
    """One labelled demonstration, sampled uniformly.

    Attributes
    ----------
    name : str
        E.g. ``carrot-03``.
    positions : ndarray, shape (n_samples, 3)
        End-effector x, y, z in metres, sample ``i`` at ``i * dt`` seconds.
    dt : float
        Sample period in seconds.
    boundaries : tuple of int
        ``(0, cuts..., n_samples)``: phase ``k`` holds samples ``boundaries[k]`` to
        ``boundaries[k + 1] - 1``.
    labels : tuple of str
        The phase names, one per phase.
    """

    name: str
    positions: FloatArray
    dt: float
    boundaries: tuple[int, ...]
    labels: tuple[str, ...]

    @property
    def n_samples(self) -> int:
        """Samples in the recording."""
        return int(self.positions.shape[0])

    @property
    def times(self) -> FloatArray:
        """Sample times, seconds from the first sample, shape (n_samples,)."""
        return np.arange(self.n_samples) * self.dt

    def phases(self) -> list[Span]:
        """The true phases as spans in seconds (sample index times ``dt``)."""
        b = self.boundaries
        return [Span(b[k] * self.dt, b[k + 1] * self.dt, lab) for k, lab in enumerate(self.labels)]

    def pieces(self, label: str) -> list[FloatArray]:
        """The positions of each phase carrying ``label``, each shape (n_k, 3)."""
        b = self.boundaries
        return [
            self.positions[b[k] : b[k + 1]] for k, lab in enumerate(self.labels) if lab == label
        ]


@dataclass(frozen=True)
class Task:
    """A task's demonstrations and its cross-validation folds.

    Attributes
    ----------
    name : str
        ``carrot`` or ``wiping``.
    title : str
        What the table calls it.
    phase_names : tuple of str
        The label of each phase kind, in task order.
    recordings : tuple of Recording
        At their own sample period.
    folds : tuple of tuple of int
        The indices held out in each fold; the others train the library.
    """

    name: str
    title: str
    phase_names: tuple[str, ...]
    recordings: tuple[Recording, ...]
    folds: tuple[tuple[int, ...], ...]

    def training(self, fold: int) -> list[int]:
        """Indices of the recordings that train the library of ``fold``."""
        held_out = set(self.folds[fold])
        return [i for i in range(len(self.recordings)) if i not in held_out]


def data_dir(override: str | Path | None = None) -> Path:
    """The folder of the kinesthetic files.

    ``override`` if given, else ``$DMPSEG_SHARED_DATA/kinesthetic``, else
    ``shared/data/kinesthetic`` beside the repository.
    """
    if override is not None:
        return Path(override)
    if os.environ.get(ENV_VAR):
        return Path(os.environ[ENV_VAR]) / "kinesthetic"
    return REPO_ROOT.parent / "shared" / "data" / "kinesthetic"


def missing_reason(folder: Path, tasks: Sequence[str] = TASK_NAMES) -> str | None:
    """Why the benchmark cannot run on ``folder`` (a file absent), or ``None``."""
    files = {"carrot": CARROT_FILE, "wiping": WIPING_FILE}
    for task in tasks:
        if not (folder / files[task]).is_file():
            return (
                f"{folder / files[task]} not found: the kinesthetic demonstrations are not "
                f"in the repository (copyleft); put them in ../shared/data/kinesthetic, set "
                f"${ENV_VAR} to the shared/data folder or pass --data"
            )
    return None


def phase_boundaries(states: NDArray[np.int64]) -> tuple[list[int], list[int]]:
    """Where a label vector changes, and the label of each run.

    Parameters
    ----------
    states : ndarray of int, shape (n_samples,)

    Returns
    -------
    boundaries : list of int
        ``[0, first sample of each new run..., n_samples]``.
    runs : list of int
        The label of each run.
    """
    states = np.asarray(states).astype(np.int64)
    starts = [0, *(np.flatnonzero(np.diff(states)) + 1).tolist()]
    return [*starts, int(states.size)], [int(states[s]) for s in starts]


def labelled_recording(
    name: str, positions: FloatArray, dt: float, states: NDArray[np.int64], names: Sequence[str]
) -> Recording:
    """A :class:`Recording` from per-sample labels; a final phase under 0.3 s is dropped.

    Parameters
    ----------
    positions : ndarray, shape (n_samples, 3)
        Metres.
    dt : float
        Sample period, seconds.
    states : ndarray of int, shape (n_samples,)
        Phase label of each sample, 1-based into ``names``.
    names : sequence of str
        The phase names.
    """
    bounds, runs = phase_boundaries(states)
    if len(runs) > 1 and (bounds[-1] - bounds[-2]) * dt < MIN_FINAL_PHASE_S:
        bounds, runs = bounds[:-1], runs[:-1]  # a next repetition just begun
    n = bounds[-1]
    return Recording(
        name=name,
        positions=np.ascontiguousarray(positions[:n], dtype=float),
        dt=float(dt),
        boundaries=tuple(bounds),
        labels=tuple(names[r - 1] for r in runs),
    )


def _loadmat(path: Path) -> dict:
    from scipy.io import loadmat

    return loadmat(path, squeeze_me=True, struct_as_record=False)


def load_carrot(folder: Path) -> Task:
    """Carrot grating: 12 demonstrations at 100 Hz, folds of one session (4 copies)."""
    mat = _loadmat(folder / CARROT_FILE)
    names = ("reach", "grate", "retract")
    recs = tuple(
        labelled_recording(f"carrot-{i:02d}", np.asarray(x)[:, :3], CARROT_DT_S, s, names)
        for i, (x, s) in enumerate(zip(mat["Data"], mat["True_states"], strict=True))
    )
    folds = tuple(tuple(range(4 * k, 4 * k + 4)) for k in range(len(recs) // 4))
    return Task("carrot", "carrot grating (hold out a session)", names, recs, folds)


def load_wiping(folder: Path) -> Task:
    """Wiping in circles: 4 demonstrations at their own rates, leave one out."""
    mat = _loadmat(folder / WIPING_FILE)
    names = ("approach", "wipe", "retract")
    recs = tuple(
        labelled_recording(f"wiping-{i}", np.asarray(d.X)[:3].T, float(d.dt), s, names)
        for i, (d, s) in enumerate(zip(mat["proc_data"], mat["True_states"], strict=True))
    )
    folds = tuple((i,) for i in range(len(recs)))
    return Task("wiping", "wiping in circles (leave one out)", names, recs, folds)


def load_task(name: str, folder: Path) -> Task:
    """:func:`load_carrot` or :func:`load_wiping` by name."""
    loaders = {"carrot": load_carrot, "wiping": load_wiping}
    if name not in loaders:
        raise ValueError(f"task must be one of {', '.join(loaders)}, got {name!r}")
    return loaders[name](folder)


def resample(recording: Recording, dt: float) -> Recording:
    """The recording linearly interpolated onto a grid of period ``dt`` seconds.

    Times are the recording's own, ``arange(n) * recording.dt``; the grid runs from 0 to
    the last sample's time. Phase boundaries go to the nearest new sample.

    Parameters
    ----------
    recording : Recording
    dt : float
        New sample period, seconds.

    Returns
    -------
    Recording
        With ``positions`` of shape (floor(t_last / dt) + 1, 3) and the same labels.
    """
    t = recording.times
    n = int(np.floor(t[-1] / dt + 1e-9)) + 1
    grid = np.arange(n) * dt
    positions = np.column_stack(
        [np.interp(grid, t, recording.positions[:, d]) for d in range(recording.positions.shape[1])]
    )
    inner = [int(round(b * recording.dt / dt)) for b in recording.boundaries[1:-1]]
    return Recording(
        name=recording.name,
        positions=positions,
        dt=float(dt),
        boundaries=(0, *inner, n),
        labels=recording.labels,
    )
