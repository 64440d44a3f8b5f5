"""Registering valves and reading the fleet: listings, the latest prognosis, history, due list."""

from __future__ import annotations

from collections.abc import Sequence
from datetime import datetime
from typing import Any

from sqlalchemy.exc import IntegrityError

from app.db.engine import Database
from app.errors import Conflict, InvalidInput, NotFound
from app.models.types import utcnow
from app.repositories import maintenance as maintenance_repo
from app.repositories import replays as replays_repo
from app.repositories import telemetry as telemetry_repo
from app.repositories import valve_models as models_repo
from app.repositories import valves as valves_repo
from app.services import replay as replay_service
from app.services.alarms import clear_all as clear_all_alarms
from app.services.ne107 import CHECK_FUNCTION_RANK, RANK, with_staleness
from app.services.prognosis_summary import summary_from_row
from app.services.usage_rate import DAY_S, calendar_date

SORTS = tuple(sorted({*valves_repo.SORT_COLUMNS, *(f"-{k}" for k in valves_repo.SORT_COLUMNS)}))


def ne107_now(valve: Any, now: datetime | None = None) -> dict[str, Any]:
    """A valve's NE 107 status at ``now`` (default: the server's clock), stale telemetry included."""
    return with_staleness(valve.ne107, received_at=valve.received_at, stale_at=valve.ne107_stale_at,
                          now=now or utcnow())


def _view(valve: Any, now: datetime | None = None) -> dict[str, Any]:
    """A valve (entity or listing row) as the API shows it."""
    return {"valve_id": valve.valve_id, "model_id": valve.model_id, "label": valve.label,
            "site": valve.site, "life": valve.life, "samples": valve.samples, "batches": valve.batches,
            "usage_time_s": valve.usage_time_s, "last_t": valve.last_t,
            "prognosis": summary_from_row(valve), "ne107": ne107_now(valve, now),
            "received_at": valve.received_at, "created_at": valve.created_at,
            "updated_at": valve.updated_at}


def put_valve(db: Database, *, valve_id: str, model_id: str, label: str | None,
              site: str | None) -> tuple[dict[str, Any], bool]:
    """Register or update a valve -> (view, created). Its filter estimate is kept on update."""
    try:
        with db.write() as session:
            if models_repo.get(session, model_id) is None:
                raise InvalidInput(f"model_id {model_id!r} is not a known model; PUT /models/{model_id} first",
                                   loc=("body", "model_id"), type_="unknown_model")
            locked = valves_repo.lock(session, [valve_id])
            valve = locked.get(valve_id)
            if valve is None:
                valve = valves_repo.add(session, valve_id=valve_id, model_id=model_id, label=label, site=site)
                maintenance_repo.add_life(session, valve_id=valve_id, life=1, model_id=model_id, started_t=None)
                return _view(valve), True
            valve.model_id, valve.label, valve.site = model_id, label, site
            valve.updated_at = utcnow()
            session.flush()
            return _view(valve), False
    except IntegrityError as exc:
        raise Conflict(f"valve {valve_id!r} was registered concurrently; retry the request") from exc


def get_valve(db: Database, *, valve_id: str) -> dict[str, Any]:
    with db.read() as session:
        valve = valves_repo.get(session, valve_id)
        if valve is None:
            raise NotFound(f"valve {valve_id!r} is not registered", loc=("path", "valve_id"))
        return _view(valve)


def reset_valve(db: Database, *, valve_id: str) -> dict[str, Any]:
    """Discard a valve's filter state, stored batches and prognosis snapshots (its registration
    stays), so its telemetry starts over: the way out when a logger sent a wrong clock."""
    with db.write() as session:
        valve = valves_repo.lock(session, [valve_id]).get(valve_id)
        if valve is None:
            raise NotFound(f"valve {valve_id!r} is not registered", loc=("path", "valve_id"))
        batches, snapshots = telemetry_repo.delete_valve_history(session, valve_id)
        clear_all_alarms(session, valve, note="the valve was reset")
        replays_repo.supersede_active(session, [valve_id], message="the valve was reset: its telemetry starts over")
        valves_repo.clear_state(valve)
        session.flush()
        return {"valve": _view(valve), "deleted_batches": batches, "deleted_snapshots": snapshots}


def list_valves(db: Database, *, site: str | None, sort: str, limit: int, offset: int,
                ne107: Sequence[str] | None = None) -> dict[str, Any]:
    """A page of the fleet; ``ne107`` keeps the valves whose category (as of now) is one of them."""
    now = utcnow()
    with db.read() as session:
        rows, total = valves_repo.list_page(session, site=site, sort=sort, limit=limit, offset=offset,
                                            ne107_ranks=None if ne107 is None else [RANK[c] for c in ne107],
                                            now=now, stale_rank=CHECK_FUNCTION_RANK)
        return {"items": [_view(v, now) for v in rows], "total": total, "limit": limit, "offset": offset}


def get_prognosis(db: Database, *, valve_id: str) -> dict[str, Any]:
    """The latest prognosis, with where the re-estimation of its life stands (``replay``)."""
    with db.read() as session:
        row = valves_repo.latest_prognosis(session, valve_id)
        replay = None if row is None or row.prognosis is None else replay_service.current_status(
            session, valve_id=valve_id, life=row.prognosis.get("life", 1))
    if row is None:
        raise NotFound(f"valve {valve_id!r} is not registered", loc=("path", "valve_id"))
    if row.prognosis is None:
        raise NotFound(f"valve {valve_id!r} has no prognosis yet: no telemetry accepted",
                       loc=("path", "valve_id"), type_="no_prognosis")
    return {**row.prognosis, "ne107": ne107_now(row), "replay": replay}


def history(db: Database, *, valve_id: str, since: float | None, limit: int,
            life: int | None = None) -> dict[str, Any]:
    with db.read() as session:
        if valves_repo.get(session, valve_id) is None:
            raise NotFound(f"valve {valve_id!r} is not registered", loc=("path", "valve_id"))
        rows = telemetry_repo.snapshots(session, valve_id, since=since, life=life, limit=limit)
        items = [{"last_t": r.last_t, "usage_time_s": r.usage_time_s, "samples": r.samples,
                  "model_version": r.model_version, "life": r.life, "prognosis": r.prognosis} for r in rows]
        return {"valve_id": valve_id, "items": items,
                "next_since": items[-1]["last_t"] if len(items) == limit else None}


def maintenance_due(db: Database, *, horizon_s: float | None, confidence: float, site: str | None,
                    limit: int, horizon_days: float | None = None) -> dict[str, Any]:
    """Valves whose RUL quantile (1 - confidence) is within ``horizon_s`` of usage and/or
    ``horizon_days`` of calendar time at their high usage rate, most urgent first."""
    if horizon_s is None and horizon_days is None:
        raise InvalidInput("give horizon_s (usage seconds) or horizon_days (calendar days), or both",
                           loc=("query", "horizon_s"), type_="missing")
    quantile = round(1.0 - confidence, 12)
    calendar_s = None if horizon_days is None else horizon_days * DAY_S
    with db.read() as session:
        rows = valves_repo.due(session, horizon_s=horizon_s, quantile=quantile, site=site, limit=limit,
                               horizon_calendar_s=calendar_s)
        items = [{"valve_id": v.valve_id, "model_id": v.model_id, "label": v.label, "site": v.site,
                  "usage_time_s": v.usage_time_s, "last_t": v.last_t, "rul_at_confidence_s": q,
                  "due_date": None if v.usage_rate_high is None or v.last_t is None
                  else calendar_date(v.last_t + q / v.usage_rate_high),
                  "prognosis": summary_from_row(v)} for v, q in rows]
    return {"horizon_s": horizon_s, "horizon_days": horizon_days, "confidence": confidence, "items": items}
