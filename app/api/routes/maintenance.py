"""``GET /maintenance/due``: valves whose RUL may end within a horizon."""

from __future__ import annotations

from typing import Annotated

from fastapi import APIRouter, Query

from app.api.deps import DbDep, ReadAccess
from app.api.routes.valves import Site
from app.schemas.valve import DuePage
from app.services import valves as service

router = APIRouter(prefix="/maintenance", tags=["maintenance"])


@router.get("/due", response_model=DuePage)
def maintenance_due(
    _: ReadAccess, db: DbDep,
    horizon_s: Annotated[float | None, Query(ge=0, le=1e15, description="usage seconds from now (give horizon_s, "
                                                      "horizon_days or both, else 422)")] = None,
    horizon_days: Annotated[float | None, Query(ge=0, le=1e6, description="calendar days from the last telemetry, at "
                                                "each valve's high observed usage rate")] = None,
    confidence: Annotated[float, Query(ge=0.05, le=0.95, description="probability that the RUL "
                                       "ends within the horizon; 0.9 means RUL p10 <= horizon")] = 0.9,
    site: Site = None,
    limit: Annotated[int, Query(ge=1, le=10_000)] = 1000,
) -> dict:
    return service.maintenance_due(db, horizon_s=horizon_s, horizon_days=horizon_days, confidence=confidence,
                                   site=site, limit=limit)
