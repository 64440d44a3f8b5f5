"""Translating service and library errors into HTTP responses (FastAPI's ``detail`` list shape)."""

from __future__ import annotations

import logging
import re
from functools import lru_cache
from typing import Any

from fastapi import FastAPI, Request
from fastapi.encoders import jsonable_encoder
from fastapi.exception_handlers import http_exception_handler
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse, Response
from prognostics import PrognosticsError
from starlette.exceptions import HTTPException as StarletteHTTPException

from app.db import unavailable
from app.errors import (
    ECHO_CHARS, Conflict, InvalidInput, NotFound, PayloadTooLarge, ServiceError, StaleBatch, echo,
)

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
def _short(value: Any) -> Any:
    """A bad input as echoed back: numbers, booleans and short strings as they are, anything
    longer cut to ``ECHO_CHARS`` characters."""
    if value is None or isinstance(value, (bool, int, float)):
        return value
    if isinstance(value, str):
        return value if len(value) <= ECHO_CHARS else value[:ECHO_CHARS] + "…"
    return echo(value)


def _item(error: dict[str, Any]) -> dict[str, Any]:
    """One of pydantic's errors with the field named in ``msg`` and the bad value repeated."""
    item = {k: v for k, v in error.items() if k != "url"}
    item["loc"] = [_short(part) for part in item.get("loc", ())]
    field = next((str(p) for p in reversed(item["loc"]) if isinstance(p, str)), None)
    msg = item["msg"]
    if "input" in item:
        item["input"] = _short(item["input"])
        if item["type"] != "missing" and not isinstance(error["input"], (dict, list)):
            msg = f"{msg}, was {echo(error['input'])}"
    item["msg"] = f"{field}: {msg}" if field and field not in ("body", "query", "path") else msg
    if "ctx" in item:
        item["ctx"] = {k: _short(v) for k, v in item["ctx"].items()}
    return item


async def _validation_error(_request: Request, exc: RequestValidationError) -> JSONResponse:
    """FastAPI's 422 with every echoed input cut short (a 1 MB bad value is not sent back)."""
    return JSONResponse({"detail": jsonable_encoder([_item(e) for e in exc.errors()])}, status_code=422)


@lru_cache(maxsize=4)
def _path_methods(app: FastAPI) -> tuple[tuple[re.Pattern[str], str], ...]:
    """(path pattern, the methods its OpenAPI operations declare) of every documented path."""
    return tuple((re.compile("^" + re.sub(r"\\\{[^/]+?\\\}", "[^/]+", re.escape(path)) + "$"),
                  ", ".join(sorted(method.upper() for method in item)))
                 for path, item in app.openapi().get("paths", {}).items())


async def _http_error(request: Request, exc: StarletteHTTPException) -> Response:
    """Starlette's answer, except that a 405 lists in ``Allow`` every method the path has
    (Starlette names only those of the first route that matched it)."""
    if exc.status_code == 405:
        for pattern, methods in _path_methods(request.app):
            if pattern.match(request.url.path):
                exc.headers = {**(exc.headers or {}), "Allow": methods}
                break
    return await http_exception_handler(request, exc)


def register(app: FastAPI) -> None:
    app.add_exception_handler(StarletteHTTPException, _http_error)
    app.add_exception_handler(RequestValidationError, _validation_error)
    app.add_exception_handler(ServiceError, _service_error)
    app.add_exception_handler(PrognosticsError, _prognostics_error)
    for cls in (*unavailable.SQLALCHEMY_ERRORS, *unavailable.DRIVER_ERRORS):
        app.add_exception_handler(cls, _database_error)
