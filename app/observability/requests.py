"""The ASGI layer outside everything else: every HTTP request gets a request id (the client's
``X-Request-ID`` when it is a short token, else a new one), echoed in the response and carried
by every log line of the request; its latency is observed per route template (never per raw
path, so valve ids do not multiply the series)."""

from __future__ import annotations

import contextvars
import re
import time
import uuid
from collections.abc import Awaitable, Callable, MutableMapping
from typing import Any

from app.observability.metrics import HTTP_REQUEST_DURATION

Scope = MutableMapping[str, Any]
Message = MutableMapping[str, Any]
ASGIApp = Callable[[Scope, Callable, Callable], Awaitable[None]]

REQUEST_ID_HEADER = "x-request-id"
# accepted from clients as is: ids of a proxy or a logger (uuid, hex, base64url...), nothing that
# could carry a payload or break a log line
_CLIENT_ID = re.compile(r"[A-Za-z0-9._:\-]{1,64}")
VALVE_PATH = re.compile(r"/api/v1/valves/([^/]{1,64})(?:/|$)")
# the route label of a request no route ran for: an unknown path (404), or one the request guard
# refused before routing (401, 413, 415, 429)
UNMATCHED = "unmatched"

request_id_var: contextvars.ContextVar[str | None] = contextvars.ContextVar("request_id", default=None)
valve_id_var: contextvars.ContextVar[str | None] = contextvars.ContextVar("valve_id", default=None)


def route_template(scope: Scope) -> str:
    """The matched route's path template with its router's prefix (``/api/v1/valves/{valve_id}``)."""
    route = scope.get("route")
    template, regex = getattr(route, "path", None), getattr(route, "path_regex", None)
    if not isinstance(template, str) or regex is None:
        return UNMATCHED
    path: str = scope.get("path", "")
    start = 0
    while start != -1:  # an included router's routes match the path after its literal prefix
        if regex.fullmatch(path[start:]):
            return path[:start] + template
        start = path.find("/", start + 1)
    return template


class RequestObserver:
    def __init__(self, app: ASGIApp, *, on_finish: Callable[..., None] | None = None) -> None:
        self.app = app
        self.on_finish = on_finish  # (scope, status, duration_s, request_id) -> None: the access log

    async def __call__(self, scope: Scope, receive, send) -> None:
        if scope["type"] not in ("http", "websocket"):
            await self.app(scope, receive, send)
            return
        request_id = _request_id(scope)
        token = request_id_var.set(request_id)
        valve = VALVE_PATH.match(scope.get("path", ""))
        valve_token = valve_id_var.set(valve.group(1) if valve else None)
        status = 500
        started = time.perf_counter()

        async def send_with_id(message: Message) -> None:
            nonlocal status
            if message["type"] == "http.response.start":
                status = message["status"]
                message["headers"] = [*message.get("headers", ()), (b"x-request-id", request_id.encode())]
            elif message["type"] == "websocket.accept":
                status = 101
                message["headers"] = [*message.get("headers", ()), (b"x-request-id", request_id.encode())]
            await send(message)

        try:
            await self.app(scope, receive, send_with_id)
        finally:
            duration_s = time.perf_counter() - started
            if scope["type"] == "http":
                HTTP_REQUEST_DURATION.labels(route_template(scope), scope["method"], str(status)).observe(duration_s)
            if self.on_finish is not None:
                self.on_finish(scope, status, duration_s, request_id)
            valve_id_var.reset(valve_token)
            request_id_var.reset(token)


def _request_id(scope: Scope) -> str:
    for name, value in scope.get("headers", ()):
        if name == b"x-request-id":
            candidate = value.decode("latin-1")
            if _CLIENT_ID.fullmatch(candidate):
                return candidate
            break
    return uuid.uuid4().hex
