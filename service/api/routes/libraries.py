"""``/libraries``: create, list, show and delete libraries."""

from __future__ import annotations

from fastapi import APIRouter, Response, status

from service.api.deps import LibraryDep, StoreDep
from service.api.routes import problem_responses
from service.api.schemas import LibraryCreate, LibraryList, LibraryPublic
from service.store import LibraryRecord

router = APIRouter(prefix="/libraries", tags=["libraries"], responses=problem_responses(401))


def library_document(record: LibraryRecord) -> LibraryPublic:
    """The public form of a library."""
    return LibraryPublic(
        name=record.name,
        dof=record.dof,
        version=record.version,
        n_primitives=record.n_primitives,
        created_at=record.created_at,
        updated_at=record.updated_at,
    )


@router.get("", response_model=LibraryList, summary="List libraries")
def list_libraries(store: StoreDep) -> LibraryList:
    """Every library, by name."""
    items = [library_document(r) for r in store.libraries.list()]
    return LibraryList(items=items, total=len(items))


@router.post(
    "",
    response_model=LibraryPublic,
    status_code=status.HTTP_201_CREATED,
    summary="Create an empty library",
    responses=problem_responses(400, 409, 422),
)
def create_library(body: LibraryCreate, store: StoreDep, response: Response) -> LibraryPublic:
    """Create a library for primitives of ``dof`` degrees of freedom (409 if the name exists)."""
    record = store.libraries.create(body.name, body.dof)
    response.headers["Location"] = f"/libraries/{record.name}"
    return library_document(record)


@router.get(
    "/{lib}",
    response_model=LibraryPublic,
    summary="Show a library",
    responses=problem_responses(404),
)
def get_library(library: LibraryDep) -> LibraryPublic:
    """One library."""
    return library_document(library)


@router.delete(
    "/{lib}",
    status_code=status.HTTP_204_NO_CONTENT,
    summary="Delete a library",
    responses=problem_responses(404, 409),
)
def delete_library(library: LibraryDep, store: StoreDep) -> Response:
    """Delete a library and its primitives (409 while segmentations on it are pending)."""
    store.libraries.delete(library.name)
    return Response(status_code=status.HTTP_204_NO_CONTENT)
