"""Segmentation and primitive plots, rendered headless.

Figures are built with :class:`matplotlib.figure.Figure` directly (no ``pyplot``, so no
global state and no GUI backend): each request gets its own figure, which is safe in a
thread pool. ``savefig`` renders PNG with the Agg canvas and SVG with the SVG canvas.

The builders return a small description next to the figure (how many shaded spans,
cut lines and candidate dots were drawn) so tests can check the content without
looking at pixels.
"""

from __future__ import annotations

import io
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure
from numpy.typing import NDArray

ImageFormat = Literal["png", "svg"]
MEDIA_TYPES: dict[str, str] = {"png": "image/png", "svg": "image/svg+xml"}

_PALETTE = [
    "#4e79a7",
    "#f28e2b",
    "#59a14f",
    "#e15759",
    "#76b7b2",
    "#edc948",
    "#b07aa1",
    "#ff9da7",
    "#9c755f",
    "#bab0ac",
]
_CHANNEL_COLOURS = ("#222222", "#666666", "#999999")


@dataclass(frozen=True)
class SegmentationPlot:
    """A segmentation figure and what was drawn on its time axes.

    ``uncertain`` holds the indices of the hatched segments, ``runs`` the labels of the
    runs marked with a bracket (``"grate ×12"``).
    """

    figure: Figure
    time_axes: Axes
    n_spans: int
    n_cuts: int
    n_candidates: int
    labels: tuple[str, ...]
    uncertain: tuple[int, ...] = ()
    runs: tuple[str, ...] = ()


@dataclass(frozen=True)
class PrimitivePlot:
    """A primitive figure: the nominal rollout over its stored template (``cycles``: the
    cycles drawn of a rhythmic primitive, 0 for a discrete one)."""

    figure: Figure
    n_rollout: int
    n_template: int
    cycles: float = 0.0


def segment_label(segment: Mapping[str, Any]) -> str:
    """The primitive's name, with ``(new)`` when the segment learned it and the
    confidence when there is one (``"reach 0.97"``)."""
    name = str(segment.get("primitive_name") or "?")
    label = f"{name} (new)" if segment.get("learned") else name
    confidence = segment.get("confidence")
    return label if confidence is None else f"{label} {confidence:.2f}"


def run_label(run: Mapping[str, Any]) -> str:
    """A run's primitive and count, ``"grate ×12"``."""
    return f"{run.get('primitive_name') or '?'} ×{run['count']}"


def _colour_map(segments: Sequence[Mapping[str, Any]]) -> dict[str, str]:
    """One colour per primitive, in order of first appearance."""
    colours: dict[str, str] = {}
    for seg in segments:
        key = str(seg.get("primitive_id", seg.get("primitive_name")))
        colours.setdefault(key, _PALETTE[len(colours) % len(_PALETTE)])
    return colours


def _colour(segment: Mapping[str, Any], colours: Mapping[str, str]) -> str:
    return colours[str(segment.get("primitive_id", segment.get("primitive_name")))]


def _draw_channels(
    ax: Axes,
    positions: NDArray[np.float64],
    dt: float,
    channels: Sequence[str],
    candidates: NDArray[np.int64],
) -> None:
    """Every channel over time, with the candidate cut points as dots on each curve."""
    t = np.arange(positions.shape[0]) * dt
    for k in range(positions.shape[1]):
        colour = _CHANNEL_COLOURS[k % len(_CHANNEL_COLOURS)]
        style = ("-", "--", ":")[k % 3]
        ax.plot(t, positions[:, k], style, color=colour, lw=1.3, label=channels[k])
    for k in range(positions.shape[1]) if candidates.size else ():
        ax.plot(
            t[candidates],
            positions[candidates, k],
            "o",
            ms=2.5,
            color="#c0392b",
            label="candidates" if k == 0 else None,
            zorder=3,
        )


def _draw_segments(
    ax: Axes, segments: Sequence[Mapping[str, Any]], dt: float, colours: Mapping[str, str]
) -> tuple[int, int, list[str], list[int]]:
    """Shade and label each segment, hatch the uncertain ones; draw the chosen cuts.

    Returns (spans, cuts, labels, indices of the uncertain segments).
    """
    labels: list[str] = []
    uncertain: list[int] = []
    cuts = 0
    transform = ax.get_xaxis_transform()
    for i, seg in enumerate(segments):
        t0, t1 = seg["start"] * dt, seg["end"] * dt
        ax.axvspan(t0, t1, color=_colour(seg, colours), alpha=0.22, lw=0, gid=f"segment-{i}")
        if seg.get("uncertain"):
            ax.axvspan(
                t0,
                t1,
                fill=False,
                hatch="///",
                edgecolor="#555555",
                lw=0,
                alpha=0.6,
                gid=f"uncertain-{i}",
            )
            uncertain.append(i)
        label = segment_label(seg)
        labels.append(label)
        ax.text(
            (t0 + t1) / 2,
            0.97 if i % 2 == 0 else 0.90,
            label,
            transform=transform,
            ha="center",
            va="top",
            fontsize=8,
            fontweight="bold" if seg.get("learned") else "normal",
            clip_on=True,
        )
        if i > 0:
            ax.axvline(t0, color="#333333", lw=1.0, ls="-", alpha=0.8)
            cuts += 1
    return len(segments), cuts, labels, uncertain


def _draw_runs(ax: Axes, runs: Sequence[Mapping[str, Any]], dt: float) -> list[str]:
    """A bracket above each run of more than one segment, labelled ``name ×count``."""
    labels: list[str] = []
    transform = ax.get_xaxis_transform()
    for run in runs:
        if run.get("count", 1) < 2:
            continue
        t0, t1 = run["start"] * dt, run["end"] * dt
        ax.plot(
            [t0, t0, t1, t1],
            [1.01, 1.03, 1.03, 1.01],
            color="#333333",
            lw=1.0,
            transform=transform,
            clip_on=False,
            gid="run",
        )
        label = run_label(run)
        ax.text(
            (t0 + t1) / 2,
            1.035,
            label,
            transform=transform,
            ha="center",
            va="bottom",
            fontsize=8,
            clip_on=False,
        )
        labels.append(label)
    return labels


def _draw_path(
    ax: Axes,
    positions: NDArray[np.float64],
    segments: Sequence[Mapping[str, Any]],
    colours: Mapping[str, str],
    dims: tuple[int, int],
    channels: Sequence[str],
) -> None:
    """The path in the plane of ``dims``, each segment in its primitive's colour."""
    a, b = dims
    for seg in segments:
        piece = positions[seg["start"] : min(seg["end"] + 1, len(positions))]
        ax.plot(piece[:, a], piece[:, b], color=_colour(seg, colours), lw=2)
        ax.plot(piece[0, a], piece[0, b], "o", ms=3, color="#333333")
    ax.set_xlabel(channels[a])
    ax.set_ylabel(channels[b])
    ax.set_aspect("equal", adjustable="datalim")
    ax.grid(alpha=0.3)


def segmentation_figure(
    positions: NDArray[np.float64],
    dt: float,
    segments: Sequence[Mapping[str, Any]],
    *,
    candidates: NDArray[np.int64] | None = None,
    channels: Sequence[str] | None = None,
    units: str = "",
    title: str = "",
    runs: Sequence[Mapping[str, Any]] = (),
) -> SegmentationPlot:
    """The paper's Figure-1 view of a segmentation.

    Every channel over time; each segment shaded in its primitive's colour and labelled
    with its confidence (learned primitives marked ``(new)``), uncertain segments
    hatched; runs of several segments of one primitive bracketed above the axes
    (``grate ×12``); candidate cut points as dots; the chosen cuts as vertical lines.
    For 2 or 3 DOF a second panel shows the path in space coloured by segment (3 DOF:
    the x–y and x–z projections).
    """
    positions = np.asarray(positions, dtype=float)
    n_dof = positions.shape[1]
    channels = list(channels) if channels else [f"q{k}" for k in range(n_dof)]
    found = np.asarray(candidates if candidates is not None else [], dtype=np.int64)
    colours = _colour_map(segments)
    with_path = n_dof in (2, 3)
    figure = Figure(figsize=(13 if with_path else 10, 5), layout="constrained")
    grid = figure.add_gridspec(2, 3 if with_path else 1)
    time_axes = figure.add_subplot(grid[:, :2] if with_path else grid[:, 0])
    _draw_channels(time_axes, positions, dt, channels, found)
    n_spans, n_cuts, labels, uncertain = _draw_segments(time_axes, segments, dt, colours)
    run_labels = _draw_runs(time_axes, runs, dt)
    time_axes.set_xlim(0, max(positions.shape[0] - 1, 1) * dt)
    time_axes.set_xlabel("time [s]")
    time_axes.set_ylabel(f"position [{units}]" if units else "position")
    time_axes.legend(loc="lower right", fontsize=8, framealpha=0.8)
    time_axes.grid(alpha=0.3)
    if with_path:
        if n_dof == 2:
            _draw_path(
                figure.add_subplot(grid[:, 2]), positions, segments, colours, (0, 1), channels
            )
        else:
            _draw_path(
                figure.add_subplot(grid[0, 2]), positions, segments, colours, (0, 1), channels
            )
            _draw_path(
                figure.add_subplot(grid[1, 2]), positions, segments, colours, (0, 2), channels
            )
    if title:
        figure.suptitle(title, fontsize=11)
    return SegmentationPlot(
        figure,
        time_axes,
        n_spans,
        n_cuts,
        int(found.size),
        tuple(labels),
        tuple(uncertain),
        tuple(run_labels),
    )


def primitive_figure(parameters: Mapping[str, Any], *, title: str = "") -> PrimitivePlot:
    """A primitive's nominal rollout (start to goal in its mean duration), solid, over the
    stored template demonstration, dashed.

    A rhythmic primitive's cycle runs around its nominal centre at its period for as long
    as the template lasts, from the phase closest to the template's first sample, so its
    cycles lie over the demonstration's. Only one demonstration is kept with a primitive
    (the DTW template); the other training demonstrations are not stored, so they cannot
    be drawn.
    """
    import engine
    from engine import Primitive

    primitive = Primitive.from_dict(dict(parameters))
    dt = float(primitive.template_dt)
    template = np.asarray(primitive.template, dtype=float)
    cycles = 0.0
    if primitive.rhythmic:
        nominal = engine.rollout(
            primitive,
            start=template[0],
            goal=primitive.goal,
            duration=primitive.duration,
            dt=dt,
            n_steps=len(template),
            phase0=None,
        )
        cycles = (len(template) - 1) * dt / primitive.duration
    else:
        nominal = engine.rollout(
            primitive,
            start=primitive.start,
            goal=primitive.goal,
            duration=primitive.duration,
            dt=dt,
        )
    n_dof = nominal.shape[1]
    with_path = n_dof in (2, 3)
    figure = Figure(figsize=(7.5 if with_path else 5, 3), layout="constrained")
    grid = figure.add_gridspec(1, 2 if with_path else 1)
    ax = figure.add_subplot(grid[0, 0])
    for k in range(n_dof):
        colour = _PALETTE[k % len(_PALETTE)]
        ax.plot(np.arange(len(template)) * dt, template[:, k], "--", color=colour, lw=1, alpha=0.6)
        ax.plot(np.arange(len(nominal)) * dt, nominal[:, k], "-", color=colour, lw=2)
    ax.set_xlabel("time [s]")
    ax.grid(alpha=0.3)
    if with_path:
        path = figure.add_subplot(grid[0, 1])
        path.plot(template[:, 0], template[:, 1], "--", color="#999999", lw=1, label="template")
        path.plot(nominal[:, 0], nominal[:, 1], "-", color=_PALETTE[0], lw=2, label="rollout")
        path.plot(nominal[0, 0], nominal[0, 1], "o", ms=4, color="#333333")
        path.set_aspect("equal", adjustable="datalim")
        path.legend(fontsize=7, loc="best")
        path.grid(alpha=0.3)
    heading = title or primitive.name
    if primitive.rhythmic:
        heading += f" · rhythmic, period {primitive.duration:.2f} s"
    figure.suptitle(heading, fontsize=10)
    return PrimitivePlot(figure, len(nominal), len(template), cycles)


def render(figure: Figure, fmt: ImageFormat, *, dpi: int = 100) -> bytes:
    """The figure as PNG or SVG bytes."""
    if fmt not in MEDIA_TYPES:
        raise ValueError(f"unknown image format {fmt!r}; use 'png' or 'svg'")
    buffer = io.BytesIO()
    figure.savefig(buffer, format=fmt, dpi=dpi, metadata=_metadata(fmt))
    return buffer.getvalue()


def _metadata(fmt: ImageFormat) -> dict[str, Any]:
    """Reproducible output: no creation date in SVG."""
    return {"Date": None} if fmt == "svg" else {}


def renamed(
    segments: Sequence[Mapping[str, Any]], names: Mapping[int, str]
) -> list[dict[str, Any]]:
    """Segments (or runs) with their primitive's current name where ``names`` knows its id."""
    out = []
    for seg in segments:
        pid = seg.get("primitive_id")
        current = names.get(pid) if isinstance(pid, int) else None
        out.append({**seg, "primitive_name": current or seg.get("primitive_name")})
    return out


def segmentation_image(
    data: bytes,
    reader: Mapping[str, Any],
    result: Mapping[str, Any],
    fmt: ImageFormat,
    *,
    names: Mapping[int, str] | None = None,
    title: str = "",
) -> bytes:
    """Re-read a stored recording with the job's reader options and plot its result.

    The job result holds no candidate points, so they are recomputed here with
    :func:`engine.candidate_points` (the engine's own rule, on the same positions).
    """
    import engine
    from service.ingest import read_trajectories
    from service.jobs.parts import joined_positions, place
    from service.jobs.tasks import build_read_options

    pieces = read_trajectories(data, build_read_options(dict(reader)))
    trajectory = pieces[0]
    parts = place(pieces)
    positions = joined_positions(pieces, parts)  # NaN in the gaps between split parts
    dt = 1.0 / float(result.get("sample_rate") or trajectory.sample_rate)
    candidates = [
        engine.candidate_points(piece.positions, dt) + offset
        for piece, offset in zip(pieces, parts.offsets, strict=True)
    ]
    segments = renamed(result.get("segments", []), names or {})
    plot = segmentation_figure(
        positions,
        dt,
        segments,
        candidates=np.concatenate(candidates),
        channels=trajectory.channels,
        units=trajectory.units,
        title=title,
        runs=renamed(result.get("runs", []), names or {}),
    )
    return render(plot.figure, fmt)


def primitive_image(parameters: Mapping[str, Any], fmt: ImageFormat, *, title: str = "") -> bytes:
    """A primitive's plot as image bytes."""
    return render(primitive_figure(parameters, title=title).figure, fmt)


def write_segmentation_plot(
    path: Path,
    data: bytes,
    reader: Mapping[str, Any],
    result: Mapping[str, Any],
    *,
    title: str = "",
) -> None:
    """``dmpseg segment --plot``: write the plot as SVG when ``path`` ends in ``.svg``, else PNG."""
    fmt: ImageFormat = "svg" if path.suffix.lower() == ".svg" else "png"
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_bytes(segmentation_image(data, reader, result, fmt, title=title))
