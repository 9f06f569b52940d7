"""Plots: a segmentation over its recording, a primitive's rollout over its template.

Rendering is CPU work; it runs in the thread pool (each request builds its own
``Figure``, no ``pyplot`` state), so the event loop keeps answering while it draws and
the worker pool stays free for segmentation jobs.
"""

from __future__ import annotations

import asyncio
from typing import Any

from fastapi import APIRouter, Response

from service.api.deps import LibraryDep, PrimitiveId, SettingsDep, StoreDep
from service.api.routes import problem_responses
from service.outputs import plots
from service.problems import ConflictProblem, problem_from_exception, raise_problem
from service.store import JobRecord, NotFoundError, Store

router = APIRouter(tags=["plots"], responses=problem_responses(401, 404))

_IMAGE_RESPONSES: dict[int | str, dict[str, Any]] = {
    200: {"content": {"image/png": {}, "image/svg+xml": {}}, "description": "The plot"},
    **problem_responses(409, 422),
}


def _image(data: bytes, fmt: plots.ImageFormat) -> Response:
    """An image response that browsers revalidate (names can change by PATCH)."""
    return Response(data, media_type=plots.MEDIA_TYPES[fmt], headers={"cache-control": "no-cache"})


def _finished_job(store: Store, job_id: str) -> JobRecord:
    """The job, or 409 while it has no result to plot."""
    job = store.jobs.get(job_id)
    if job.status != "succeeded" or job.result is None:
        detail = f"segmentation {job_id!r} is {job.status}; only a succeeded one has a plot"
        raise ConflictProblem(detail, slug="segmentation-not-finished", title="No result yet")
    return job


def _current_names(store: Store, library: str) -> dict[int, str]:
    """Primitive names of the library now (a learned one may have been renamed)."""
    try:
        return {p.id: p.name for p in store.primitives.all(library)}
    except NotFoundError:
        return {}


async def _segmentation_plot(
    id: str, fmt: plots.ImageFormat, store: Store, max_bytes: int
) -> Response:
    job = await asyncio.to_thread(_finished_job, store, id)
    data = await asyncio.to_thread(store.recordings.data, job.recording_id)
    names = await asyncio.to_thread(_current_names, store, job.library)
    reader = {**job.options.get("reader", {}), "max_bytes": max_bytes}
    title = f"{job.library} · segmentation {job.id[:8]}"
    try:
        image = await asyncio.to_thread(
            plots.segmentation_image, data, reader, job.result or {}, fmt, names=names, title=title
        )
    except ValueError as exc:  # the stored recording can no longer be read as it was
        raise_problem(problem_from_exception(exc))
    return _image(image, fmt)


@router.get(
    "/segmentations/{id}/plot.png",
    response_class=Response,
    summary="Plot a segmentation (PNG)",
    responses=_IMAGE_RESPONSES,
)
async def segmentation_png(id: str, store: StoreDep, settings: SettingsDep) -> Response:
    """Channels over time with segments shaded and labelled, candidates, cuts and the path."""
    return await _segmentation_plot(id, "png", store, settings.max_upload_bytes)


@router.get(
    "/segmentations/{id}/plot.svg",
    response_class=Response,
    summary="Plot a segmentation (SVG)",
    responses=_IMAGE_RESPONSES,
)
async def segmentation_svg(id: str, store: StoreDep, settings: SettingsDep) -> Response:
    """The same picture as ``plot.png``, as SVG."""
    return await _segmentation_plot(id, "svg", store, settings.max_upload_bytes)


@router.get(
    "/libraries/{lib}/primitives/{id}/plot.png",
    response_class=Response,
    summary="Plot a primitive (PNG)",
    responses=_IMAGE_RESPONSES,
)
async def primitive_png(library: LibraryDep, id: PrimitiveId, store: StoreDep) -> Response:
    """The nominal rollout over the stored template demonstration (the only one kept)."""
    record = await asyncio.to_thread(store.primitives.get, library.name, id)
    title = f"{record.name} ({record.origin})"
    try:
        image = await asyncio.to_thread(
            plots.primitive_image, record.parameters, "png", title=title
        )
    except ValueError as exc:
        raise_problem(problem_from_exception(exc))
    return _image(image, "png")
