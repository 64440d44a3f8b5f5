"""Route order: the telemetry routes are tried first (the most frequent requests), which may not
change where any request goes, nor the OpenAPI document's order."""

from __future__ import annotations

from starlette.routing import Match

from app.main import create_app
from app.settings import Settings

TELEMETRY_PATHS = ("/api/v1/valves/v1/telemetry", "/api/v1/telemetry")
METHODS = ("GET", "HEAD", "POST", "PUT", "PATCH", "DELETE", "OPTIONS")


def _match(route, path: str, method: str) -> Match:
    scope = {"type": "http", "path": path, "root_path": "", "method": method, "headers": [],
             "query_string": b""}
    return route.matches(scope)[0]


def test_no_other_route_matches_a_telemetry_path():
    routes = create_app(Settings(database_url="sqlite://")).router.routes
    hot = [r for r in routes if any(_match(r, p, "POST") == Match.FULL for p in TELEMETRY_PATHS)]
    assert hot and routes[:len(hot)] == hot  # tried first
    for path in TELEMETRY_PATHS:
        for method in METHODS:
            others = [r for r in routes if all(r is not h for h in hot) and _match(r, path, method) != Match.NONE]
            assert not others, (method, path, others)


def test_openapi_lists_the_routes_in_their_include_order():
    paths = list(create_app(Settings(database_url="sqlite://")).openapi()["paths"])
    assert paths.index("/api/v1/valves/{valve_id}") < paths.index("/api/v1/valves/{valve_id}/telemetry")
    assert paths.index("/api/v1/models/{model_id}") < paths.index("/api/v1/telemetry")
    assert paths.index("/healthz") < paths.index("/api/v1/telemetry")
