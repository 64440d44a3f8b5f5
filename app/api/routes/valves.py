"""``/valves``: registration, fleet listing, latest prognosis and history."""

from __future__ import annotations

from typing import Annotated

from fastapi import APIRouter, Path, Query, Response, status

from app.api.deps import AdminAccess, DbDep, ReadAccess
from app.schemas.maintenance import EventIn, EventOut, EventPage
from app.schemas.prognosis import History, Prognosis
from app.schemas.identifiers import ID_PATTERN
from app.schemas.valve import ValveIn, ValveOut, ValvePage
from app.services import maintenance as maintenance_service
from app.services import valves as service

router = APIRouter(prefix="/valves", tags=["valves"])
ValveId = Annotated[str, Path(pattern=ID_PATTERN)]


@router.put("/{valve_id}", response_model=ValveOut,
            responses={201: {"model": ValveOut, "description": "registered"}})
def put_valve(valve_id: ValveId, body: ValveIn, _: AdminAccess, db: DbDep, response: Response) -> dict:
    view, created = service.put_valve(db, valve_id=valve_id, model_id=body.model_id, label=body.label,
                                      site=body.site)
    response.status_code = status.HTTP_201_CREATED if created else status.HTTP_200_OK
    return view


@router.get("/{valve_id}", response_model=ValveOut)
def get_valve(valve_id: ValveId, _: ReadAccess, db: DbDep) -> dict:
    return service.get_valve(db, valve_id=valve_id)


@router.get("", response_model=ValvePage)
def list_valves(
    _: ReadAccess, db: DbDep,
    site: Annotated[str | None, Query(max_length=100)] = None,
    sort: Annotated[str, Query(description="valve_id, rul (p50), rul_p10, usage_time_s or site; "
                                           "prefix - for descending; nulls last")] = "valve_id",
    limit: Annotated[int, Query(ge=1, le=1000)] = 100,
    offset: Annotated[int, Query(ge=0)] = 0,
) -> dict:
    return service.list_valves(db, site=site, sort=sort, limit=limit, offset=offset)


@router.get("/{valve_id}/prognosis", response_model=Prognosis)
def get_prognosis(valve_id: ValveId, _: ReadAccess, db: DbDep) -> dict:
    return service.get_prognosis(db, valve_id=valve_id)


@router.get("/{valve_id}/history", response_model=History)
def get_history(
    valve_id: ValveId, _: ReadAccess, db: DbDep,
    since: Annotated[float | None, Query(description="only snapshots with last_t > since (telemetry "
                                                     "clock, s)")] = None,
    life: Annotated[int | None, Query(ge=1, description="only this life's snapshots")] = None,
    limit: Annotated[int, Query(ge=1, le=10_000)] = 1000,
) -> dict:
    return service.history(db, valve_id=valve_id, since=since, life=life, limit=limit)


@router.post("/{valve_id}/events", response_model=EventOut, status_code=status.HTTP_201_CREATED)
def post_event(valve_id: ValveId, body: EventIn, _: AdminAccess, db: DbDep) -> dict:
    return maintenance_service.record_event(db, valve_id=valve_id, kind=body.kind, t=body.t, note=body.note)


@router.get("/{valve_id}/events", response_model=EventPage)
def get_events(valve_id: ValveId, _: ReadAccess, db: DbDep) -> dict:
    return maintenance_service.list_events(db, valve_id=valve_id)
