"""Routes that serve the dashboard: ``/`` (the fleet), ``/valves/{valve_id}`` and ``/static``.

The pages hold no data; their modules read the API with the key the browser signed in with.
"""

from __future__ import annotations

from pathlib import Path as FilePath
from typing import Annotated

from fastapi import APIRouter, FastAPI, Path
from fastapi.responses import FileResponse
from fastapi.staticfiles import StaticFiles

from app.schemas.identifiers import ID_PATTERN

STATIC_DIR = FilePath(__file__).resolve().parent / "static"
# a key may arrive as ?token= in the address: never send it on in a Referer header (the request
# guard adds the Content-Security-Policy and nosniff to every response)
PAGE_HEADERS = {"Referrer-Policy": "no-referrer", "Cache-Control": "no-cache"}

router = APIRouter(include_in_schema=False)


@router.get("/")
def fleet_page() -> FileResponse:
    return FileResponse(STATIC_DIR / "fleet.html", headers=PAGE_HEADERS)


@router.get("/valves/{valve_id}")
def valve_page(valve_id: Annotated[str, Path(pattern=ID_PATTERN)]) -> FileResponse:
    return FileResponse(STATIC_DIR / "valve.html", headers=PAGE_HEADERS)


def install(app: FastAPI) -> None:
    app.include_router(router)
    app.mount("/static", StaticFiles(directory=STATIC_DIR), name="static")
