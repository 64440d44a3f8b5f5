"""``GET /metrics``: Prometheus text format (app/observability/metrics.py). With keys configured
it takes a ``metrics``, ``read`` or ``admin`` key as ``Authorization: Bearer KEY``."""

from __future__ import annotations

from fastapi import APIRouter, Request
from fastapi.concurrency import run_in_threadpool
from fastapi.responses import Response

from app.api.auth import authorize_counting_failures, bearer_key
from app.api.openapi import error_responses
from app.api.request_guard import client_address
from app.observability import metrics
from app.services import fleet_figures

router = APIRouter(tags=["health"])


@router.get("/metrics", response_class=Response, responses=error_responses(401, 403, 429, what={
    403: "the key's role may not scrape (it needs metrics, read or admin)"}))
async def get_metrics(request: Request) -> Response:
    state = request.app.state
    authorize_counting_failures(state.settings, state.failed_keys, client_address(request.scope),
                                bearer_key(request.headers.get("authorization")), "metrics")
    fleet = metrics.FleetCollector(lambda: fleet_figures.read(state.db))
    body, content_type = await run_in_threadpool(metrics.exposition, fleet)
    return Response(body, media_type=content_type)
