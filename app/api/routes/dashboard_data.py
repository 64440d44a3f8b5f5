"""Read endpoints the dashboard needs: ``GET /session`` (is a key needed, what may this one do),
``GET /prognoses`` (the fleet with full prognoses), ``GET /valves/{valve_id}/samples`` (the
recent position trace against the command) and ``GET /valves/{valve_id}/minutes`` (per-minute
summaries over a long range)."""

from __future__ import annotations

from typing import Annotated, Any

from fastapi import APIRouter, Depends, Path, Query
from fastapi.security import HTTPAuthorizationCredentials, HTTPBearer

from app.api.auth import may, role_for
from app.api.deps import DbDep, ReadAccess, SettingsDep
from app.api.openapi import error_responses
from app.api.routes.valves import NOT_REGISTERED, Offset, Site
from app.schemas.dashboard import FleetPrognoses, MinuteSummaries, RecentSamples, SessionInfo
from app.schemas.identifiers import ID_PATTERN
from app.services import dashboard as service

router = APIRouter(tags=["dashboard"])
ValveId = Annotated[str, Path(pattern=ID_PATTERN)]
_optional_bearer = HTTPBearer(auto_error=False)


@router.get("/session", response_model=SessionInfo, responses=error_responses(
    429, what={429: "too many unknown keys from this address; wait Retry-After seconds"}))
def session_info(
    settings: SettingsDep,
    credentials: Annotated[HTTPAuthorizationCredentials | None, Depends(_optional_bearer)],
) -> dict[str, Any]:
    """Open: whether keys are required and what the sent key (if any) may do. Always 200, so a
    sign-in page can check a key without provoking an error response."""
    if not settings.auth_enabled:
        return {"auth_required": False, "role": None, "can_read": True, "can_act": True}
    role = role_for(settings, credentials.credentials if credentials is not None else None)
    return {"auth_required": True, "role": role, "can_read": may(role, "read"), "can_act": may(role, "admin")}


@router.get("/prognoses", response_model=FleetPrognoses)
def fleet_prognoses(
    _: ReadAccess, db: DbDep,
    site: Site = None,
    limit: Annotated[int, Query(ge=1, le=1000)] = 1000,
    offset: Offset = 0,
) -> dict[str, Any]:
    """Every valve with its full latest prognosis, lowest RUL p50 first (valves without one last)."""
    return service.fleet_prognoses(db, site=site, limit=limit, offset=offset)


@router.get("/valves/{valve_id}/samples", response_model=RecentSamples, responses=NOT_REGISTERED)
def recent_samples(
    valve_id: ValveId, _: ReadAccess, db: DbDep,
    seconds: Annotated[float, Query(gt=0, le=3600, description="how far back from the last sample, s")] = 120.0,
) -> dict[str, Any]:
    """The raw samples of the last ``seconds`` (telemetry clock), with the command as a set-point
    in degrees (eq. 12)."""
    return service.recent_samples(db, valve_id=valve_id, seconds=seconds)


@router.get("/valves/{valve_id}/minutes", response_model=MinuteSummaries, responses=NOT_REGISTERED)
def minutes(
    valve_id: ValveId, _: ReadAccess, db: DbDep,
    seconds: Annotated[float, Query(gt=0, le=7 * 86400,
                                    description="how far back from the last sample, s")] = 86400.0,
) -> dict[str, Any]:
    """Per-minute summaries (count, position min/max/mean, command changes, moving time) of the
    last ``seconds``: stored rollups where the raw samples were pruned, computed from raw ones
    elsewhere."""
    return service.minutes(db, valve_id=valve_id, seconds=seconds)
