"""``/libraries/{lib}/primitives``: train, import, list, show, rename, delete, roll out."""

from __future__ import annotations

import asyncio
from typing import Annotated, Any, Literal

import numpy as np
from fastapi import APIRouter, Query, Request, Response, status
from fastapi.exceptions import RequestValidationError
from pydantic import BaseModel, Field, ValidationError, field_validator
from starlette.datastructures import UploadFile

from engine import Demonstrations, InvalidPrimitiveError
from service.api.deps import (
    LibraryDep,
    Offset,
    PoolDep,
    PrimitiveId,
    SettingsDep,
    StoreDep,
    option_error,
)
from service.api.limits import MAX_TRAINING_FIELDS, MAX_TRAINING_FILES
from service.api.routes import problem_responses
from service.api.schemas import (
    DemonstrationsSummary,
    DurationSummary,
    PrimitiveDetail,
    PrimitiveImport,
    PrimitiveList,
    PrimitivePublic,
    PrimitiveUpdate,
    RolloutRequest,
    RolloutResponse,
)
from service.jobs import tasks
from service.jobs.executor import WorkerCrashedError
from service.jobs.options import MAX_SECONDS, OptionError, reader_options
from service.problems import ApiProblem, InvalidInputProblem, raise_problem
from service.store import LibraryRecord, PrimitiveRecord

router = APIRouter(
    prefix="/libraries/{lib}/primitives", tags=["primitives"], responses=problem_responses(401, 404)
)

MAX_ROLLOUT_STEPS = 1_000_000


class TrainingForm(BaseModel):
    """The non-file fields of the multipart training form."""

    name: str = Field(min_length=1, max_length=100)
    n_basis: int = Field(default=20, ge=2, le=200)
    kind: Literal["auto", "discrete", "rhythmic", "units"] = "auto"
    dof_groups: tuple[tuple[int, ...], ...] | None = None
    topic: str | None = None
    body: str | None = None
    columns: str | None = None
    rate: float | None = Field(default=None, gt=0, le=100_000)
    max_gap: float | None = Field(default=None, ge=0, le=MAX_SECONDS)
    split: bool | None = None
    time_range: str | None = None

    @field_validator("dof_groups", mode="before")
    @classmethod
    def _groups(cls, text: Any) -> Any:
        return tasks.parse_dof_groups(text) if isinstance(text, str) else text


def demonstrations_summary(parameters: dict[str, Any]) -> DemonstrationsSummary | None:
    """The summary of ``parameters["demonstrations"]`` (``None`` for a document without it)."""
    demos = parameters.get("demonstrations")
    if not isinstance(demos, dict) or not demos.get("durations"):
        return None
    durations = [float(d) for d in demos["durations"]]
    repetitions = [int(r) for r in demos.get("repetitions") or [1] * len(durations)]
    held_out = demos.get("held_out")
    try:  # the engine's reading of the document: the same median and majority as a run's
        record = Demonstrations.from_dict(demos)
    except InvalidPrimitiveError:
        record = None
    return DemonstrationsSummary(
        n=len(repetitions),
        duration=DurationSummary(
            mean=sum(durations) / len(durations), min=min(durations), max=max(durations)
        ),
        repetitions=repetitions,
        residual=[float(r) for r in demos.get("residual", [])],
        held_out=None if held_out is None else [float(h) for h in held_out],
        start_speed=None if record is None else record.start_speed,
        end_speed=None if record is None else record.end_speed,
        pauses_inside=None if record is None else record.pauses_inside,
    )


def summary_document(record: PrimitiveRecord) -> PrimitivePublic:
    """The public summary of a primitive."""
    return PrimitivePublic(
        id=record.id,
        library=record.library,
        name=record.name,
        dof=record.dof,
        n_basis=record.n_basis,
        origin=record.origin,
        kind=record.parameters.get("kind", "discrete"),
        demonstrations=demonstrations_summary(record.parameters),
        created_at=record.created_at,  # type: ignore[arg-type]
    )


def detail_document(record: PrimitiveRecord) -> PrimitiveDetail:
    """The full export document of a primitive."""
    return PrimitiveDetail(**summary_document(record).model_dump(), parameters=record.parameters)


@router.get("", response_model=PrimitiveList, summary="List a library's primitives")
def list_primitives(
    library: LibraryDep,
    store: StoreDep,
    limit: Annotated[int, Query(ge=1, le=1000)] = 100,
    offset: Offset = 0,
) -> PrimitiveList:
    """A page of the library's primitives, oldest first."""
    items, total = store.primitives.list(library.name, limit=limit, offset=offset)
    return PrimitiveList(
        items=[summary_document(r) for r in items], total=total, limit=limit, offset=offset
    )


_CREATE_BODY: dict[str, Any] = {
    "requestBody": {
        "required": True,
        "content": {
            "multipart/form-data": {
                "schema": {
                    "type": "object",
                    "required": ["name", "demonstrations"],
                    "properties": {
                        "name": {"type": "string"},
                        "demonstrations": {
                            "type": "array",
                            "items": {"type": "string", "format": "binary"},
                            "description": "CSV or MCAP demonstration files",
                        },
                        "n_basis": {"type": "integer", "default": 20},
                        "kind": {
                            "type": "string",
                            "enum": ["auto", "discrete", "rhythmic", "units"],
                            "default": "auto",
                            "description": "auto: rhythmic when the demonstrations repeat a "
                            "unit; units: a discrete primitive of the unit",
                        },
                        "dof_groups": {
                            "type": "string",
                            "description": "groups of DOF indexes that each keep their own "
                            "phase in a match (two arms), e.g. '0,1,2;3,4,5'",
                        },
                        "topic": {"type": "string"},
                        "body": {"type": "string"},
                        "columns": {"type": "string", "description": "comma-separated"},
                        "rate": {"type": "number"},
                        "max_gap": {"type": "number", "description": "seconds"},
                        "split": {"type": "boolean"},
                        "time_range": {"type": "string", "description": "seconds 'start,end'"},
                    },
                }
            },
            "application/json": {"schema": {"$ref": "#/components/schemas/PrimitiveImport"}},
        },
    },
}


@router.post(
    "",
    response_model=PrimitiveDetail,
    status_code=status.HTTP_201_CREATED,
    summary="Train a primitive from demonstrations, or import one",
    responses=problem_responses(400, 409, 413, 415, 422, 500, 503),
    openapi_extra=_CREATE_BODY,
)
async def create_primitive(
    request: Request,
    library: LibraryDep,
    store: StoreDep,
    pool: PoolDep,
    settings: SettingsDep,
    response: Response,
) -> PrimitiveDetail:
    """Multipart: train from the files in ``demonstrations``. JSON: import an exported primitive."""
    content_type = request.headers.get("content-type", "").split(";")[0].strip().lower()
    if content_type == "application/json":
        record = await _import(request, library, store)
    elif content_type == "multipart/form-data":
        record = await _train(request, library, store, pool, settings.max_upload_bytes)
    else:
        raise ApiProblem(
            f"send multipart/form-data (training) or application/json (import), "
            f"got {content_type or 'no content type'!r}",
            status=415,
            slug="unsupported-media-type",
            title="Unsupported media type",
        )
    response.headers["Location"] = f"/libraries/{library.name}/primitives/{record.id}"
    return detail_document(record)


async def _import(request: Request, library: LibraryRecord, store: StoreDep) -> PrimitiveRecord:
    from engine import Primitive

    try:
        body = PrimitiveImport.model_validate_json(await request.body())
    except ValidationError as exc:
        raise _body_errors(exc) from exc
    primitive = Primitive.from_dict(body.parameters)
    _check_dof(primitive.n_dof, library)
    name = body.name or primitive.name
    return await asyncio.to_thread(
        store.primitives.add, library.name, name, "imported", primitive.to_dict()
    )


async def _train(
    request: Request, library: LibraryRecord, store: StoreDep, pool: PoolDep, max_bytes: int
) -> PrimitiveRecord:
    form = await request.form(max_files=MAX_TRAINING_FILES, max_fields=MAX_TRAINING_FIELDS)
    files = [f for f in form.getlist("demonstrations") if isinstance(f, UploadFile)]
    fields = {k: v for k, v in form.items() if isinstance(v, str) and k != "demonstrations"}
    try:
        parsed = TrainingForm.model_validate(fields)
    except ValidationError as exc:
        raise _body_errors(exc) from exc
    if not files:
        raise InvalidInputProblem(
            "the form needs one or more files in the field 'demonstrations'",
            slug="no-demonstrations",
            title="No demonstrations",
        )
    uploads = [(f.filename or f"demonstration-{i}", await f.read()) for i, f in enumerate(files)]
    try:
        chosen = reader_options(
            **parsed.model_dump(exclude={"name", "n_basis", "kind", "dof_groups"})
        )
    except OptionError as exc:
        raise option_error(exc) from exc
    reader = {**chosen, "max_bytes": max_bytes}
    try:
        outcome = await pool.run(
            tasks.train_from_files,
            uploads,
            reader,
            parsed.name,
            parsed.n_basis,
            library.dof,
            parsed.kind,
            parsed.dof_groups,
        )
    except WorkerCrashedError as exc:
        raise ApiProblem(
            str(exc), status=500, slug="worker-crashed", title="Worker crashed"
        ) from exc
    if not outcome["ok"]:
        raise_problem(outcome["problem"])
    return await asyncio.to_thread(
        store.primitives.add, library.name, parsed.name, "demonstrations", outcome["parameters"]
    )


def _body_errors(exc: ValidationError) -> RequestValidationError:
    """A body or form the model refused, its fields located under ``body`` as FastAPI's own
    forms are (``body.kind: ...``)."""
    return RequestValidationError(
        [{**e, "loc": ("body", *e["loc"])} for e in exc.errors(include_url=False)]
    )


def _check_dof(n_dof: int, library: LibraryRecord) -> None:
    if n_dof != library.dof:
        raise InvalidInputProblem(
            f"the primitive has {n_dof} degrees of freedom but library {library.name!r} "
            f"holds {library.dof}-DOF primitives",
            slug="dof-mismatch",
            title="DOF mismatch",
        )


@router.get("/{id}", response_model=PrimitiveDetail, summary="Show (export) a primitive")
def get_primitive(library: LibraryDep, store: StoreDep, id: PrimitiveId) -> PrimitiveDetail:
    """A primitive with its parameters: POST it to another library to import it unchanged."""
    return detail_document(store.primitives.get(library.name, id))


@router.patch(
    "/{id}",
    response_model=PrimitiveDetail,
    summary="Rename a primitive",
    responses=problem_responses(400, 409, 422),
)
def rename_primitive(
    library: LibraryDep, store: StoreDep, id: PrimitiveId, body: PrimitiveUpdate
) -> PrimitiveDetail:
    """Give a primitive (e.g. a learned one) a new name."""
    return detail_document(store.primitives.rename(library.name, id, body.name))


@router.delete("/{id}", status_code=status.HTTP_204_NO_CONTENT, summary="Delete a primitive")
def delete_primitive(library: LibraryDep, store: StoreDep, id: PrimitiveId) -> Response:
    """Remove a primitive from its library."""
    store.primitives.delete(library.name, id)
    return Response(status_code=status.HTTP_204_NO_CONTENT)


@router.post(
    "/{id}/rollout",
    response_model=RolloutResponse,
    summary="Generate a trajectory",
    responses=problem_responses(400, 422, 503),
)
def rollout_primitive(
    library: LibraryDep, store: StoreDep, id: PrimitiveId, body: RolloutRequest
) -> RolloutResponse:
    """The movement the primitive generates from ``start`` to ``goal`` in ``duration`` s.

    A rhythmic primitive generates ``cycles`` cycles (default 1) of its limit cycle
    around ``goal`` (its centre), ``duration`` being the period, from the phase closest
    to ``start``.
    """
    import engine
    from engine import Primitive

    record = store.primitives.get(library.name, id)
    primitive = Primitive.from_dict(record.parameters, key=str(record.id))
    start = _point(body.start, primitive.start, "start", library.dof)
    goal = _point(body.goal, primitive.goal, "goal", library.dof)
    duration = body.duration or float(primitive.duration)
    if body.cycles is not None and not primitive.rhythmic:
        raise option_error(OptionError("cycles", "applies to rhythmic primitives only"))
    span = duration * (body.cycles or 1.0)
    if span * body.rate > MAX_ROLLOUT_STEPS:
        raise InvalidInputProblem(
            f"duration * rate{' * cycles' if body.cycles else ''} must be at most "
            f"{MAX_ROLLOUT_STEPS} samples, got {span * body.rate:.0f}",
            slug="rollout-too-long",
            title="Rollout too long",
        )
    dt = 1.0 / body.rate
    extra: dict[str, Any] = {}
    if primitive.rhythmic:  # the phase closest to start, for the cycles asked
        extra = {"phase0": None, "n_steps": int(round(span / dt)) + 1}
    positions = np.asarray(
        engine.rollout(primitive, start=start, goal=goal, duration=duration, dt=dt, **extra)
    )
    t = np.arange(positions.shape[0]) * dt
    return RolloutResponse(t=t.tolist(), positions=positions.tolist())


def _point(value: list[float] | None, default: np.ndarray, field: str, dof: int) -> np.ndarray:
    if value is None:
        return np.asarray(default, dtype=float)
    point = np.asarray(value, dtype=float)
    if point.shape != (dof,) or not np.all(np.isfinite(point)):
        raise InvalidInputProblem(
            f"{field} must be {dof} finite numbers, got {value}",
            slug="invalid-point",
            title="Invalid point",
        )
    return point
