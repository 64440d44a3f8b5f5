"""Structured logs (``VALVE_HEALTH_LOG_FORMAT=json``): one JSON object per line and event, with
the request id and valve id of the request it belongs to, an access line per request, and the
key redaction of app/log_redaction.py applied to every message. Nothing logs a request body,
so no telemetry payload reaches a line."""

from __future__ import annotations

import logging
import sys
import traceback
from datetime import UTC, datetime
from typing import Any

import orjson

from app.log_redaction import redact
from app.observability.requests import request_id_var, route_template, valve_id_var

ACCESS_LOGGER = "valve_health.access"
# attributes every LogRecord has: anything else was passed as ``extra=`` and becomes a field
_STANDARD = set(vars(logging.LogRecord("", 0, "", 0, "", None, None))) | {"message", "asctime", "color_message"}


class JsonFormatter(logging.Formatter):
    def format(self, record: logging.LogRecord) -> str:
        doc: dict[str, Any] = {
            "time": datetime.fromtimestamp(record.created, UTC).isoformat(timespec="milliseconds"),
            "level": record.levelname.lower(), "logger": record.name, "message": redact(record.getMessage()),
        }
        request_id, valve_id = request_id_var.get(), valve_id_var.get()
        if request_id is not None:
            doc["request_id"] = request_id
        if valve_id is not None:
            doc["valve_id"] = valve_id
        for key, value in vars(record).items():
            if key not in _STANDARD and not key.startswith("_"):
                doc[key] = redact(value) if isinstance(value, str) else value
        if record.exc_info:
            doc["exception"] = redact("".join(traceback.format_exception(*record.exc_info)))
        return orjson.dumps(doc, default=str).decode()


def configure(log_format: str, *, level: int = logging.INFO) -> None:
    """With ``json``, every record of the process goes to stderr through one JSON handler
    (uvicorn's own loggers included); ``text`` leaves the logging set-up as it is. Idempotent."""
    if log_format != "json":
        return
    root = logging.getLogger()
    if any(isinstance(h.formatter, JsonFormatter) for h in root.handlers):
        return
    handler = logging.StreamHandler(sys.stderr)
    handler.setFormatter(JsonFormatter())
    root.handlers[:] = [handler]
    root.setLevel(level)
    for name in ("uvicorn", "uvicorn.error", "uvicorn.access"):
        logger = logging.getLogger(name)
        logger.handlers[:] = []
        logger.propagate = True
    logging.getLogger("uvicorn.access").disabled = True  # our access line carries the request id
    from app import log_redaction

    log_redaction.install()


def access_line(scope, status: int, duration_s: float, request_id: str) -> None:
    """The one line per request (method, route template, path, status, time)."""
    logging.getLogger(ACCESS_LOGGER).info(
        "%s %s %d", scope.get("method", "WEBSOCKET"), scope.get("path", ""), status,
        extra={"event": "request", "method": scope.get("method", "WEBSOCKET"), "route": route_template(scope),
               "path": scope.get("path", ""), "status": status, "duration_ms": round(duration_s * 1000, 3)})
