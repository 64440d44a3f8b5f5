"""Telemetry ingestion endpoints. Bodies are parsed from raw bytes (orjson + numpy) and the
filter runs in the ingestion thread pool, so large batches never block the event loop."""

from __future__ import annotations

from concurrent.futures import Executor
from typing import Annotated

from fastapi import APIRouter, Path, Request

from app.api.blocking import JSONBytes, run_blocking
from app.api.deps import authorize_request, read_body
from app.db.engine import Database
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


# The two ingestion routes take the Request and call the checks themselves (``_accept``:
# authorize_request, read_body) instead of declaring them as dependencies: FastAPI's dependency resolution costs
# ~0.7 ms a request, a fifth of a 600-sample batch end to end. They also answer with orjson
# bytes (JSONBytes) instead of validating the response model; tests check the documents
# against TelemetryOut / FleetTelemetryOut. The path parameter keeps its pattern.
_SECURITY = {"security": [{"HTTPBearer": []}]}


async def _accept(request: Request) -> tuple[bytes, TelemetryLimits, Database, Executor]:
    """Authorize an ingestion request and read its body -> (body, limits, database, the
    prognostics executor)."""
    settings: Settings = request.app.state.settings
    authorize_request(request, "ingest")
    body = await read_body(request, settings.max_body_bytes)
    return body, TelemetryLimits.from_settings(settings), request.app.state.db, request.app.state.prognostics_executor


@router.post("/valves/{valve_id}/telemetry", response_model=TelemetryOut,
             openapi_extra={**_body_doc(TelemetryIn), **_SECURITY},
             responses={401: {"description": "missing or unknown API key"},
                        403: {"description": "the key's role may not ingest"},
                        409: {"description": "batch not after the last accepted sample"},
                        413: {"description": "body or batch too large"}})
async def post_valve_telemetry(valve_id: ValveId, request: Request) -> JSONBytes:
    body, limits, db, executor = await _accept(request)

    def work() -> dict:
        batch = parse_valve_batch(body, valve_id, limits)
        (result,) = ingest_batches(db, [batch], valve_loc=("path", "valve_id"), executor=executor)
        return {"accepted": result["accepted"], "duplicate": result["duplicate"],
                "prognosis": result["prognosis"]}

    return JSONBytes(await run_blocking(request, work))


@router.post("/telemetry", response_model=FleetTelemetryOut,
             openapi_extra={**_body_doc(FleetTelemetryIn), **_SECURITY},
             responses={401: {"description": "missing or unknown API key"},
                        403: {"description": "the key's role may not ingest"},
                        409: {"description": "a batch is not after its valve's last accepted sample"},
                        413: {"description": "body or a batch too large"}})
async def post_fleet_telemetry(request: Request) -> JSONBytes:
    """All batches are validated and applied in one transaction: one bad batch rejects the request."""
    body, limits, db, executor = await _accept(request)

    def work() -> dict:
        batches = parse_fleet_batches(body, limits)
        results = ingest_batches(db, batches, executor=executor)
        return {"accepted": sum(r["accepted"] for r in results),
                "duplicates": sum(1 for r in results if r["duplicate"]), "results": results}

    return JSONBytes(await run_blocking(request, work))
