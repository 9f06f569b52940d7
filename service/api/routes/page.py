"""The browser page at ``/`` and its static files (HTML, one script, one stylesheet).

Nothing is fetched from the internet: the files ship in ``service/api/static``. The page
and its files load without an API key (the auth middleware lets ``/`` and ``/static/``
through) so the page can ask for one; every API call it makes carries the key.
"""

from __future__ import annotations

from pathlib import Path

from fastapi import APIRouter, FastAPI
from fastapi.responses import FileResponse
from fastapi.staticfiles import StaticFiles

STATIC_DIR = Path(__file__).resolve().parent.parent / "static"

router = APIRouter(include_in_schema=False)


@router.get("/")
def index() -> FileResponse:
    """The single page."""
    return FileResponse(STATIC_DIR / "index.html", headers={"cache-control": "no-cache"})


def install_page(app: FastAPI) -> None:
    """Serve ``/`` and mount ``/static``."""
    app.include_router(router)
    app.mount("/static", StaticFiles(directory=STATIC_DIR), name="static")
