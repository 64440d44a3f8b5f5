"""Telemetry ingestion endpoints. Bodies are parsed from raw bytes (orjson + numpy) and the
filter runs in the threadpool, so large batches never block the event loop."""

from __future__ import annotations

from typing import Annotated

from fastapi import APIRouter, Path, Request

from app.api.blocking import JSONBytes, run_blocking
from app.api.deps import DbDep, IngestAccess, RawBody, SettingsDep
from app.schemas.telemetry import (
    ID_PATTERN, FleetTelemetryIn, FleetTelemetryOut, TelemetryIn, TelemetryLimits, TelemetryOut,
    parse_fleet_batches, parse_valve_batch,
)
from app.services.ingestion import ingest_batches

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


@router.post("/valves/{valve_id}/telemetry", response_model=TelemetryOut,
             openapi_extra=_body_doc(TelemetryIn),
             responses={409: {"description": "batch not after the last accepted sample"},
                        413: {"description": "body or batch too large"}})
async def post_valve_telemetry(valve_id: ValveId, _: IngestAccess, settings: SettingsDep, db: DbDep,
                               body: RawBody, request: Request) -> JSONBytes:
    def work() -> dict:
        batch = parse_valve_batch(body, valve_id, TelemetryLimits.from_settings(settings))
        (result,) = ingest_batches(db, [batch], valve_loc=("path", "valve_id"))
        return {"accepted": result["accepted"], "duplicate": result["duplicate"],
                "prognosis": result["prognosis"]}

    return JSONBytes(await run_blocking(request, work))


@router.post("/telemetry", response_model=FleetTelemetryOut, openapi_extra=_body_doc(FleetTelemetryIn),
             responses={409: {"description": "a batch is not after its valve's last accepted sample"},
                        413: {"description": "body or a batch too large"}})
async def post_fleet_telemetry(_: IngestAccess, settings: SettingsDep, db: DbDep, body: RawBody,
                               request: Request) -> JSONBytes:
    """All batches are validated and applied in one transaction: one bad batch rejects the request."""

    def work() -> dict:
        batches = parse_fleet_batches(body, TelemetryLimits.from_settings(settings))
        results = ingest_batches(db, batches)
        return {"accepted": sum(r["accepted"] for r in results),
                "duplicates": sum(1 for r in results if r["duplicate"]), "results": results}

    return JSONBytes(await run_blocking(request, work))
