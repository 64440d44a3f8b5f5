"""The ASGI layer inside the request guard that takes telemetry POSTs straight to their handlers,
the most frequent requests by far; every other request goes on to FastAPI's routing."""

from __future__ import annotations

import re
from collections.abc import Awaitable, Callable, MutableMapping
from typing import Any

from fastapi import FastAPI, Request
from starlette.middleware.exceptions import ExceptionMiddleware

from app.api.routes import telemetry
from app.schemas.identifiers import ID_RE

Scope = MutableMapping[str, Any]
ASGIApp = Callable[[Scope, Callable, Callable], Awaitable[None]]

VALVE_TELEMETRY_PATH = re.compile(r"/api/v1/valves/([^/]+)/telemetry")
FLEET_TELEMETRY_PATH = "/api/v1/telemetry"


class IngestFastPath:
    """``POST /api/v1/valves/{valve_id}/telemetry`` and ``POST /api/v1/telemetry`` run the
    routes' own handlers (``app.api.routes.telemetry``) under the app's own exception handlers,
    without what lies between here and them: FastAPI's exit-stack middleware, the routers'
    matching, the route's request-response wrapper and its dependency resolution, ~0.3 ms of a
    600-sample request's ~3 ms in process. Every status, header and body is the routes': the
    same handler code, the same error handlers, ``scope["route"]`` set to the route for the
    request metrics. A valve id the path pattern refuses (FastAPI's own 422), any other method
    or path, and an app under a root path go on to FastAPI unchanged."""

    def __init__(self, app: ASGIApp, *, fastapi_app: FastAPI) -> None:
        self.app = app
        # built with the rest of the middleware stack at the first request, when every handler
        # is registered; the same split as FastAPI.build_middleware_stack (500 and Exception
        # belong to the server error middleware outside)
        handlers = {key: value for key, value in fastapi_app.exception_handlers.items()
                    if key not in (500, Exception)}
        self._handled = ExceptionMiddleware(self._ingest, handlers=handlers, debug=fastapi_app.debug)
        by_endpoint = {route.endpoint: route for route in telemetry.router.routes}
        self._valve_route = by_endpoint[telemetry.post_valve_telemetry]
        self._fleet_route = by_endpoint[telemetry.post_fleet_telemetry]

    async def __call__(self, scope: Scope, receive, send) -> None:
        if scope["type"] != "http" or scope["method"] != "POST" or scope.get("root_path"):
            await self.app(scope, receive, send)
            return
        path: str = scope["path"]
        if path == FLEET_TELEMETRY_PATH:
            route, path_params = self._fleet_route, {}
        else:
            match = VALVE_TELEMETRY_PATH.fullmatch(path)
            if match is None or not ID_RE.fullmatch(match.group(1)):
                await self.app(scope, receive, send)
                return
            route, path_params = self._valve_route, {"valve_id": match.group(1)}
        scope["route"], scope["endpoint"], scope["path_params"] = route, route.endpoint, path_params
        await self._handled(scope, receive, send)

    @staticmethod
    async def _ingest(scope: Scope, receive, send) -> None:
        request = Request(scope, receive, send)
        path_params = scope["path_params"]
        if path_params:
            response = await telemetry.valve_telemetry(path_params["valve_id"], request)
        else:
            response = await telemetry.fleet_telemetry(request)
        await response(scope, receive, send)
