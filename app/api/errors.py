"""Translating service and library errors into HTTP responses, all in one body shape:
``{"detail": message, "type": code, "errors": [{"loc", "msg", "type"}, ...]}``, ``errors`` only
where the problem lies in named fields."""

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
# the ``type`` of an error raised as a bare HTTP status
STATUS_TYPES = {400: "bad_request", 401: "unauthorized", 403: "forbidden", 404: "not_found",
                405: "method_not_allowed", 409: "conflict", 413: "payload_too_large",
                415: "unsupported_media_type", 422: "value_error", 429: "too_many_requests",
                503: "unavailable"}
MAX_SUMMARISED = 3  # field problems quoted in a validation error's detail line


def error_body(message: str, type_: str, errors: list[dict[str, Any]] | None = None) -> dict[str, Any]:
    """The one error body of every status."""
    body: dict[str, Any] = {"detail": message, "type": type_}
    if errors:
        body["errors"] = errors
    return body


def http_error_body(exc: StarletteHTTPException) -> dict[str, Any]:
    return error_body(str(exc.detail), STATUS_TYPES.get(exc.status_code, "http_error"))


def _status(exc: ServiceError) -> int:
    for cls in type(exc).__mro__:
        if cls in STATUS:
            return STATUS[cls]
    return 400


async def _service_error(_request: Request, exc: ServiceError) -> JSONResponse:
    return JSONResponse(error_body(exc.message, exc.type, exc.items()), status_code=_status(exc))


async def _prognostics_error(_request: Request, exc: PrognosticsError) -> JSONResponse:
    # services translate the errors they expect; anything else from the library is still bad input
    field = getattr(exc, "field", None)
    errors = [{"loc": ["body", field], "msg": str(exc), "type": type(exc).__name__}] if field else None
    return JSONResponse(error_body(str(exc), type(exc).__name__, errors), status_code=422)


async def _database_error(request: Request, exc: Exception) -> JSONResponse:
    """503 + ``Retry-After`` while the database is down, locked, read-only or too slow; the
    transaction was rolled back, so nothing of the request is stored and a retry is safe."""
    if not unavailable.is_unavailable(exc):
        raise exc  # a bug, not an outage: the server error handler answers 500 and logs it
    reason = unavailable.describe(exc)
    log.warning("database unavailable for %s %s: %s", request.method, request.url.path, reason)
    retry_after_s = request.app.state.settings.database_retry_after_s
    return JSONResponse(
        error_body(f"the database is unavailable ({reason}); nothing was stored, retry after {retry_after_s} s",
                   "database_unavailable"),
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


def _summary(items: list[dict[str, Any]]) -> str:
    """One line for a validation error's ``detail``: its problem, or how many and the first few."""
    if len(items) == 1:
        return items[0]["msg"]
    quoted = "; ".join(item["msg"] for item in items[:MAX_SUMMARISED])
    return f"{len(items)} problems: {quoted}{'; …' if len(items) > MAX_SUMMARISED else ''}"


async def _validation_error(_request: Request, exc: RequestValidationError) -> JSONResponse:
    """422 naming every bad field, each echoed input cut short (a 1 MB bad value is not sent back)."""
    items = jsonable_encoder([_item(e) for e in exc.errors()])
    type_ = items[0]["type"] if len(items) == 1 else "validation_error"
    return JSONResponse(error_body(_summary(items), type_, items), status_code=422)


@lru_cache(maxsize=4)
def _path_methods(app: FastAPI) -> tuple[tuple[re.Pattern[str], str], ...]:
    """(path pattern, the methods its OpenAPI operations declare) of every documented path."""
    return tuple((re.compile("^" + re.sub(r"\\\{[^/]+?\\\}", "[^/]+", re.escape(path)) + "$"),
                  ", ".join(sorted(method.upper() for method in item)))
                 for path, item in app.openapi().get("paths", {}).items())


async def _http_error(request: Request, exc: StarletteHTTPException) -> Response:
    """A bare HTTP status in the one error body; a 405 lists in ``Allow`` every method the path
    has (Starlette names only those of the first route that matched it)."""
    headers = dict(exc.headers or {})
    if exc.status_code == 405:
        for pattern, methods in _path_methods(request.app):
            if pattern.match(request.url.path):
                headers["Allow"] = methods
                break
    if exc.status_code in (204, 304):  # no body allowed
        return await http_exception_handler(request, exc)
    return JSONResponse(http_error_body(exc), status_code=exc.status_code, headers=headers)


def register(app: FastAPI) -> None:
    app.add_exception_handler(StarletteHTTPException, _http_error)
    app.add_exception_handler(RequestValidationError, _validation_error)
    app.add_exception_handler(ServiceError, _service_error)
    app.add_exception_handler(PrognosticsError, _prognostics_error)
    for cls in (*unavailable.SQLALCHEMY_ERRORS, *unavailable.DRIVER_ERRORS):
        app.add_exception_handler(cls, _database_error)
