"""``/valves``: registration, fleet listing, latest prognosis, history, events and replays."""

from __future__ import annotations

from typing import Annotated, Literal

from fastapi import APIRouter, Path, Query, Request, Response, status

from app.api.blocking import run_read
from app.api.deps import AdminAccess, DbDep, ReadAccess
from app.api.openapi import error_responses
from app.api.strict_json_route import StrictJSONRoute
from app.schemas.identifiers import ID_PATTERN, MAX_OFFSET, TEXT_PATTERN
from app.schemas.maintenance import EventIn, EventOut, EventPage
from app.schemas.ne107 import Ne107Category
from app.schemas.prognosis import History, LatestPrognosis
from app.schemas.replay import ReplayOut
from app.schemas.valve import ValveIn, ValveOut, ValvePage, ValveReset
from app.services import maintenance as maintenance_service
from app.services import replay as replay_service
from app.services import valves as service

router = APIRouter(prefix="/valves", tags=["valves"], route_class=StrictJSONRoute)
ValveId = Annotated[str, Path(pattern=ID_PATTERN)]
Site = Annotated[str | None, Query(max_length=100, pattern=TEXT_PATTERN, description="only valves of this site")]
Offset = Annotated[int, Query(ge=0, le=MAX_OFFSET)]
SortKey = Literal[service.SORTS]  # type: ignore[valid-type]
NOT_REGISTERED = error_responses(404, what={404: "the valve is not registered"})


@router.put("/{valve_id}", response_model=ValveOut,
            responses={201: {"model": ValveOut, "description": "registered"},
                       **error_responses(409, what={409: "registered concurrently by another request; retry"}),
                       **error_responses(422, what={422: "invalid field, or model_id is not a known model"})})
def put_valve(valve_id: ValveId, body: ValveIn, _: AdminAccess, db: DbDep, response: Response) -> dict:
    view, created = service.put_valve(db, valve_id=valve_id, model_id=body.model_id, label=body.label,
                                      site=body.site)
    response.status_code = status.HTTP_201_CREATED if created else status.HTTP_200_OK
    return view


@router.get("/{valve_id}", response_model=ValveOut, responses=NOT_REGISTERED)
def get_valve(valve_id: ValveId, _: ReadAccess, db: DbDep) -> dict:
    return service.get_valve(db, valve_id=valve_id)


@router.get("", response_model=ValvePage)
def list_valves(
    _: ReadAccess, db: DbDep,
    site: Site = None,
    sort: Annotated[SortKey, Query(description="valve_id, rul (RUL p50), rul_p10, usage_time_s, "
                                               "site or ne107 (most severe first); a - prefix sorts "
                                               "descending (ties by valve_id in the same direction); "
                                               "valves without a prognosis last")] = "valve_id",
    limit: Annotated[int, Query(ge=1, le=1000)] = 100,
    offset: Offset = 0,
    ne107: Annotated[list[Ne107Category] | None, Query(
        description="only valves whose NE 107 category is now one of these (repeat the parameter)")] = None,
) -> dict:
    return service.list_valves(db, site=site, sort=sort, limit=limit, offset=offset, ne107=ne107)


@router.post("/{valve_id}/reset", response_model=ValveReset, responses=NOT_REGISTERED)
def reset_valve(valve_id: ValveId, _: AdminAccess, db: DbDep) -> dict:
    """Discard the valve's filter state, stored batches and prognosis snapshots; its
    registration stays and its telemetry starts over (e.g. after a logger sent a wrong clock)."""
    return service.reset_valve(db, valve_id=valve_id)


@router.get("/{valve_id}/prognosis", response_model=LatestPrognosis,
            responses=error_responses(404, what={404: "the valve is not registered, or has no prognosis yet"}))
async def get_prognosis(valve_id: ValveId, _: ReadAccess, db: DbDep, request: Request) -> dict:
    return await run_read(request, lambda: service.get_prognosis(db, valve_id=valve_id))


@router.get("/{valve_id}/history", response_model=History, responses=NOT_REGISTERED)
def get_history(
    valve_id: ValveId, _: ReadAccess, db: DbDep,
    since: Annotated[float | None, Query(ge=-1e300, le=1e300, description="only snapshots with "
                                         "last_t > since (telemetry clock, s)")] = None,
    life: Annotated[int | None, Query(ge=1, le=2**31 - 1, description="only this life's snapshots")] = None,
    limit: Annotated[int, Query(ge=1, le=10_000)] = 1000,
) -> dict:
    return service.history(db, valve_id=valve_id, since=since, life=life, limit=limit)


@router.post("/{valve_id}/events", response_model=EventOut, status_code=status.HTTP_201_CREATED,
             responses={**NOT_REGISTERED,
                        **error_responses(409, what={409: "t is before the valve's last event (events are "
                                                          "recorded in time order)"})})
def post_event(valve_id: ValveId, body: EventIn, _: AdminAccess, db: DbDep) -> dict:
    """Record a maintenance event. ``start`` is only for a repaired or replaced event and its
    friction must be below the model's end-of-life friction (else 422)."""
    return maintenance_service.record_event(db, valve_id=valve_id, kind=body.kind, t=body.t, note=body.note,
                                            start=None if body.start is None else body.start.model_dump())


@router.get("/{valve_id}/events", response_model=EventPage, responses=NOT_REGISTERED)
def get_events(valve_id: ValveId, _: ReadAccess, db: DbDep) -> dict:
    return maintenance_service.list_events(db, valve_id=valve_id)


@router.post("/{valve_id}/replay", response_model=ReplayOut, status_code=status.HTTP_202_ACCEPTED,
             responses=error_responses(404, 409, what={
                 404: "the valve is not registered",
                 409: "nothing to replay (no telemetry in the current life), or raw samples of the life were "
                      "pruned by retention"}))
def post_replay(valve_id: ValveId, _: AdminAccess, db: DbDep) -> dict:
    """Re-estimate the valve's current life from its stored telemetry under its model's current
    version, in the background (the worker); a replay already queued or running under that
    version is returned as is."""
    view, _created = replay_service.request_replay(db, valve_id=valve_id)
    return view


@router.get("/{valve_id}/replay", response_model=ReplayOut,
            responses=error_responses(404, what={404: "the valve is not registered, or was never replayed"}))
def get_replay(valve_id: ValveId, _: ReadAccess, db: DbDep) -> dict:
    return replay_service.get_replay(db, valve_id=valve_id)
