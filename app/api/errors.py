"""Translating service and library errors into HTTP responses (FastAPI's ``detail`` list shape)."""

from __future__ import annotations

import logging

from fastapi import FastAPI, Request
from fastapi.responses import JSONResponse
from prognostics import PrognosticsError

from app.db import unavailable
from app.errors import Conflict, InvalidInput, NotFound, PayloadTooLarge, ServiceError, StaleBatch

log = logging.getLogger("valve_health.api")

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


async def _database_error(request: Request, exc: Exception) -> JSONResponse:
    """503 + ``Retry-After`` while the database is down, locked, read-only or too slow; the
    transaction was rolled back, so nothing of the request is stored and a retry is safe."""
    if not unavailable.is_unavailable(exc):
        raise exc  # a bug, not an outage: the server error handler answers 500 and logs it
    reason = unavailable.describe(exc)
    log.warning("database unavailable for %s %s: %s", request.method, request.url.path, reason)
    retry_after_s = request.app.state.settings.database_retry_after_s
    return JSONResponse(
        {"detail": [{"msg": f"the database is unavailable ({reason}); nothing was stored, "
                            f"retry after {retry_after_s} s", "type": "database_unavailable"}]},
        status_code=503, headers={"Retry-After": str(retry_after_s)})


def register(app: FastAPI) -> None:
    app.add_exception_handler(ServiceError, _service_error)
    app.add_exception_handler(PrognosticsError, _prognostics_error)
    for cls in (*unavailable.SQLALCHEMY_ERRORS, *unavailable.DRIVER_ERRORS):
        app.add_exception_handler(cls, _database_error)
