"""``/alarms``: the alarms of the fleet, acknowledging and silencing them."""

from __future__ import annotations

from typing import Annotated, Literal

from fastapi import APIRouter, Path, Query

from app.api.deps import AdminAccess, DbDep, ReadAccess
from app.api.openapi import error_responses
from app.api.strict_json_route import StrictJSONRoute
from app.repositories.alarms import STATES
from app.schemas.alarm import AckIn, AlarmDetail, AlarmOut, AlarmPage, SilenceIn
from app.schemas.identifiers import ID_PATTERN, MAX_OFFSET, TEXT_PATTERN
from app.services import alarms as service

router = APIRouter(prefix="/alarms", tags=["alarms"], route_class=StrictJSONRoute)
AlarmId = Annotated[int, Path(ge=1, le=2**63 - 1)]
StateFilter = Literal[STATES]  # type: ignore[valid-type]
NOT_FOUND = error_responses(404, what={404: "no alarm with this id"})


@router.get("", response_model=AlarmPage)
def list_alarms(
    _: ReadAccess, db: DbDep,
    state: Annotated[StateFilter, Query(description=(
        "open (default: active or unacknowledged), active, cleared, unacknowledged, acknowledged, "
        "silenced (now) or all"))] = "open",
    valve_id: Annotated[str | None, Query(pattern=ID_PATTERN)] = None,
    site: Annotated[str | None, Query(max_length=100, pattern=TEXT_PATTERN)] = None,
    limit: Annotated[int, Query(ge=1, le=1000)] = 100,
    offset: Annotated[int, Query(ge=0, le=MAX_OFFSET)] = 0,
) -> dict:
    """Active alarms first, then the most severe, then the newest."""
    return service.list_alarms(db, state=state, valve_id=valve_id, site=site, limit=limit, offset=offset)


@router.get("/{alarm_id}", response_model=AlarmDetail, responses=NOT_FOUND)
def get_alarm(alarm_id: AlarmId, _: ReadAccess, db: DbDep) -> dict:
    return service.get_alarm(db, alarm_id=alarm_id)


@router.post("/{alarm_id}/ack", response_model=AlarmOut,
             responses={**NOT_FOUND, **error_responses(409, what={409: "already acknowledged"})})
def acknowledge(alarm_id: AlarmId, body: AckIn, who: AdminAccess, db: DbDep) -> dict:
    return service.acknowledge(db, alarm_id=alarm_id, by=who.name, note=body.note)


@router.post("/{alarm_id}/silence", response_model=AlarmOut,
             responses={**NOT_FOUND, **error_responses(409, what={409: "the alarm is cleared"}),
                        **error_responses(422, what={422: "until not in the future or more than 366 days ahead"})})
def silence(alarm_id: AlarmId, body: SilenceIn, who: AdminAccess, db: DbDep) -> dict:
    return service.silence(db, alarm_id=alarm_id, by=who.name, until=body.until, for_s=body.for_s, note=body.note)
