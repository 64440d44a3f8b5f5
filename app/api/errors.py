"""Translating service and library errors into HTTP responses (FastAPI's ``detail`` list shape)."""

from __future__ import annotations

from fastapi import FastAPI, Request
from fastapi.responses import JSONResponse
from prognostics import PrognosticsError

from app.errors import Conflict, InvalidInput, NotFound, PayloadTooLarge, ServiceError, StaleBatch

STATUS = {NotFound: 404, InvalidInput: 422, PayloadTooLarge: 413, StaleBatch: 409, Conflict: 409}


def _status(exc: ServiceError) -> int:
    for cls in type(exc).__mro__:
        if cls in STATUS:
            return STATUS[cls]
    return 400


async def _service_error(_request: Request, exc: ServiceError) -> JSONResponse:
    return JSONResponse({"detail": exc.detail()}, status_code=_status(exc))


async def _prognostics_error(_request: Request, exc: PrognosticsError) -> JSONResponse:
    # services translate the errors they expect; anything else from the library is still bad input
    return JSONResponse({"detail": [{"msg": str(exc), "type": type(exc).__name__}]}, status_code=422)


def register(app: FastAPI) -> None:
    app.add_exception_handler(ServiceError, _service_error)
    app.add_exception_handler(PrognosticsError, _prognostics_error)
