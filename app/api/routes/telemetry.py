"""Telemetry ingestion endpoints. Bodies are parsed from raw bytes (orjson + numpy) and the
filter runs in the ingestion thread pool, so large batches never block the event loop."""

from __future__ import annotations

import time
from collections.abc import Callable
from concurrent.futures import Executor
from typing import Annotated, Any

from fastapi import APIRouter, HTTPException, Path, Request, status

from app.api.blocking import IngestAdmission, JSONBytes, run_blocking
from app.api.deps import authorize_request
from app.api.openapi import error_responses
from app.db.engine import Database
from app.observability.metrics import IngestTally
from app.schemas.identifiers import ID_PATTERN
from app.schemas.telemetry import FleetTelemetryIn, FleetTelemetryOut, TelemetryIn, TelemetryOut
from app.services.ingestion import ingest_batches
from app.services.telemetry_body import TelemetryLimits, parse_fleet_batches, parse_valve_batch
from app.settings import Settings

router = APIRouter(tags=["telemetry"])
ValveId = Annotated[str, Path(pattern=ID_PATTERN)]


def _body_doc(model) -> dict:
    schema = model.model_json_schema(ref_template="#/components/schemas/{model}")
    defs = schema.pop("$defs", {})
    for name, sub in defs.items():  # inline the nested models the doc-only schema refers to
        schema = _inline(schema, f"#/components/schemas/{name}", sub)
    return {"requestBody": {"required": True, "content": {"application/json": {"schema": schema}}}}


def _inline(node, ref: str, target):
    if isinstance(node, dict):
        if node.get("$ref") == ref:
            return target
        return {k: _inline(v, ref, target) for k, v in node.items()}
    if isinstance(node, list):
        return [_inline(v, ref, target) for v in node]
    return node


# The two ingestion routes take the Request and call the checks themselves (``_ingest``:
# authorize_request, the body) instead of declaring them as dependencies: FastAPI's dependency
# resolution costs ~0.7 ms a request, a fifth of a 600-sample batch end to end. (The key itself
# and the body's size and type were checked by the request guard before the route ran.) They
# also answer with orjson bytes (JSONBytes) instead of validating the response model; tests
# check the documents against TelemetryOut / FleetTelemetryOut. The path parameter keeps its
# pattern.
_SECURITY = {"security": [{"HTTPBearer": []}]}
_RESPONSES = error_responses(401, 403, 404, 409, 413, 415, 422, 429, what={
    403: "the key's role may not ingest",
    404: "the valve is not registered",
    409: "a batch does not start after its valve's last accepted sample",
    413: "body, a batch, or one valve's batches in the request too large",
    429: "the ingestion queue is full, or too many unknown keys from this address; see Retry-After",
})

Work = Callable[[bytes, TelemetryLimits, Database, Executor, IngestTally], dict[str, Any]]


async def _ingest(request: Request, work: Work) -> JSONBytes:
    """Authorize an ingestion request, read its body, admit it to the ingestion pool (or 429)
    and run ``work(body, limits, database, prognostics executor, tally)`` there; the tally
    counts the request's batches and samples by outcome (app/observability/metrics.py)."""
    settings: Settings = request.app.state.settings
    tally = IngestTally()
    try:
        authorize_request(request, "ingest")
        limits = TelemetryLimits.from_settings(settings, now_s=time.time())
        body = await request.body()
        admission: IngestAdmission = request.app.state.ingest_admission
        if not admission.admit(len(body)):
            raise HTTPException(status.HTTP_429_TOO_MANY_REQUESTS,
                                f"the ingestion queue holds {admission.queued_bytes} bytes of telemetry, "
                                f"more than VALVE_HEALTH_MAX_QUEUED_INGEST_BYTES allows with this request; "
                                "retry later", headers={"Retry-After": str(admission.RETRY_AFTER_S)})
        state = request.app.state
        try:
            return JSONBytes(await run_blocking(
                request, lambda: work(body, limits, state.db, state.prognostics_executor, tally)))
        finally:
            admission.release(len(body))
    except Exception as exc:
        tally.rejected(exc)
        raise


async def valve_telemetry(valve_id: str, request: Request) -> JSONBytes:
    """One valve's batch (``valve_id`` already matched against the path pattern)."""
    def work(body: bytes, limits: TelemetryLimits, db: Database, executor: Executor, tally: IngestTally) -> dict:
        batch = parse_valve_batch(body, valve_id, limits)
        tally.parsed([batch])
        (result,) = ingest_batches(db, [batch], valve_loc=("path", "valve_id"), executor=executor)
        tally.applied([result])
        return {"accepted": result["accepted"], "duplicate": result["duplicate"],
                "prognosis": result["prognosis"]}

    return await _ingest(request, work)


async def fleet_telemetry(request: Request) -> JSONBytes:
    """All batches are validated and applied in one transaction: one bad batch rejects the request."""
    def work(body: bytes, limits: TelemetryLimits, db: Database, executor: Executor, tally: IngestTally) -> dict:
        batches = parse_fleet_batches(body, limits)
        tally.parsed(batches)
        results = ingest_batches(db, batches, executor=executor)
        tally.applied(results)
        return {"accepted": sum(r["accepted"] for r in results),
                "duplicates": sum(1 for r in results if r["duplicate"]), "results": results}

    return await _ingest(request, work)


# The two routes below are what the OpenAPI document shows and what a request reaches when the
# ingest fast path (app/api/ingest_fast_path.py) passes it on; that layer runs the same two
# functions above for every other telemetry POST.
@router.post("/valves/{valve_id}/telemetry", response_model=TelemetryOut,
             openapi_extra={**_body_doc(TelemetryIn), **_SECURITY}, responses=_RESPONSES)
async def post_valve_telemetry(valve_id: ValveId, request: Request) -> JSONBytes:
    return await valve_telemetry(valve_id, request)


@router.post("/telemetry", response_model=FleetTelemetryOut,
             openapi_extra={**_body_doc(FleetTelemetryIn), **_SECURITY}, responses=_RESPONSES)
async def post_fleet_telemetry(request: Request) -> JSONBytes:
    """All batches are validated and applied in one transaction: one bad batch rejects the request."""
    return await fleet_telemetry(request)
