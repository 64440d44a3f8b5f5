"""Recording maintenance events and starting a valve's next life; listing events and lives.

A replacement or repair ends the current life and starts the next from the model's nominal
state (the filter estimate is dropped; the next batch starts it afresh), or, for a repair that
leaves the valve short of new, from a given friction and wear-rate prior. The ended life keeps
its snapshots, labelled with its number. Its true end of life is the usage time of a recorded
failure, else that of the first prediction whose estimate had crossed end of life, else
unknown (maintained before it wore out: such a life is not scored)."""

from __future__ import annotations

from typing import Any

from app.db.engine import Database
from prognostics import initial_estimate

from app.errors import Conflict, InvalidInput, NotFound
from app.models.maintenance import NEW_LIFE_KINDS
from app.models.types import utcnow
from app.repositories import maintenance as maintenance_repo
from app.repositories import replays as replays_repo
from app.repositories import valve_models as models_repo
from app.repositories import valves as valves_repo
from app.services import model_objects
from app.services.alarms import clear_all as clear_all_alarms
from app.services.webhooks import enqueue

# the valve's summary columns of a life that has no prognosis yet
_NO_PROGNOSIS = {"estimate": None, "samples": 0, "usage_time_s": 0.0, "prognosis": None, "model_version": None,
                 "rul_mean_s": None, "rul_p05_s": None, "rul_p10_s": None, "rul_p50_s": None,
                 "rul_p95_s": None, "status": None, "converged": None, "usage_rate": None,
                 "usage_rate_high": None, "ne107": None, "ne107_rank": None, "ne107_stale_at": None,
                 "travel": None}


def _event_view(event, starts_life: int | None) -> dict[str, Any]:
    return {"id": event.id, "valve_id": event.valve_id, "kind": event.kind, "t": event.t, "note": event.note,
            "life": event.life, "usage_time_s": event.usage_time_s,
            "starts_life": starts_life, "created_at": event.created_at}


def _life_view(life) -> dict[str, Any]:
    return {"life": life.life, "model_id": life.model_id, "started_t": life.started_t, "ended_t": life.ended_t,
            "ended_by": life.ended_by, "usage_time_s": life.usage_time_s, "eol_usage_s": life.eol_usage_s,
            "eol_source": life.eol_source, "start_friction": life.start_friction,
            "start_wear_rate": life.start_wear_rate}


def _start_estimate(session, model_id: str, start: dict[str, float | None]) -> dict[str, Any]:
    """The stored estimate a life given ``start`` begins from (InvalidInput when it is at or past
    the model's end of life)."""
    model = models_repo.get(session, model_id)
    params, tuning = model_objects.physics(model.model_id, model.version, model.params, model.tuning)
    friction = start.get("friction")
    if friction is not None and friction >= params.eol_friction:
        raise InvalidInput(f"start.friction = {friction!r} N m s/rad is at or past the end-of-life friction "
                           f"{params.eol_friction:.6g} of model {model_id!r}: record failed, or a repair that "
                           "leaves it below", loc=("body", "start", "friction"))
    return initial_estimate(params, tuning, friction=friction, wear_rate=start.get("wear_rate")).to_dict()


def record_event(db: Database, *, valve_id: str, kind: str, t: float, note: str | None,
                 start: dict[str, float | None] | None = None) -> dict[str, Any]:
    """Record one event -> its view; ``replaced``/``repaired`` start the valve's next life, from
    ``start`` (``friction``, ``wear_rate``; None each for the model's) when given."""
    with db.write() as session:
        valve = valves_repo.lock(session, [valve_id]).get(valve_id)
        if valve is None:
            raise NotFound(f"valve {valve_id!r} is not registered", loc=("path", "valve_id"))
        last_event = maintenance_repo.last_event_t(session, valve_id)
        if last_event is not None and t < last_event:
            raise Conflict(f"t = {t!r} is before the valve's last event, t = {last_event!r}; events are "
                           "recorded in time order", loc=("body", "t"), type_="event_out_of_order")
        new_life = kind in NEW_LIFE_KINDS
        if start is not None and not new_life:
            raise InvalidInput(f"start: only a repaired or replaced event starts a new life, this one is {kind!r}",
                               loc=("body", "start"))
        start = {k: v for k, v in (start or {}).items() if v is not None} or None
        if new_life and valve.last_t is not None and t < valve.last_t:
            raise Conflict(f"t = {t!r} is before the last accepted sample, t = {valve.last_t!r}: samples after "
                           f"a {kind} valve belong to its next life", loc=("body", "t"),
                           type_="event_before_telemetry")
        life = maintenance_repo.get_life(session, valve_id, valve.life) or maintenance_repo.add_life(
            session, valve_id=valve_id, life=valve.life, model_id=valve.model_id, started_t=None)
        usage = (valve.usage_time_s if valve.last_t is None or t >= valve.last_t
                 else maintenance_repo.usage_at(session, valve_id, valve.life, t))
        event = maintenance_repo.add_event(session, valve_id=valve_id, kind=kind, t=t, note=note, life=valve.life,
                                           usage_time_s=usage, created_at=utcnow())
        if kind == "failed" and life.eol_usage_s is None:
            life.eol_usage_s, life.eol_source = usage, "failed"
        if not new_life:
            view = _event_view(event, None)
            enqueue(session, "maintenance.recorded", view)
            return view
        if life.eol_usage_s is None:
            crossed = maintenance_repo.first_end_of_life_usage(session, valve_id, valve.life)
            if crossed is not None:
                life.eol_usage_s, life.eol_source = crossed, "estimate"
        life.ended_t, life.ended_by, life.usage_time_s = t, kind, usage
        clear_all_alarms(session, valve, note=f"the valve was {kind}")
        valve.life += 1
        for column, value in _NO_PROGNOSIS.items():
            setattr(valve, column, value)
        if start is not None:
            valve.estimate = _start_estimate(session, valve.model_id, start)
        # telemetry of the new life starts after the event
        valve.last_t = t if valve.last_t is None else max(valve.last_t, t)
        valve.updated_at = utcnow()
        maintenance_repo.add_life(session, valve_id=valve_id, life=valve.life, model_id=valve.model_id, started_t=t,
                                  start_friction=(start or {}).get("friction"),
                                  start_wear_rate=(start or {}).get("wear_rate"))
        replays_repo.supersede_active(session, [valve_id], message=(
            f"a {kind} event started life {valve.life}, which is estimated afresh"))
        session.flush()
        view = _event_view(event, valve.life)
        enqueue(session, "maintenance.recorded", view)
        return view


def list_events(db: Database, *, valve_id: str) -> dict[str, Any]:
    with db.read() as session:
        valve = valves_repo.get(session, valve_id)
        if valve is None:
            raise NotFound(f"valve {valve_id!r} is not registered", loc=("path", "valve_id"))
        events = maintenance_repo.events(session, valve_id)
        lives = maintenance_repo.lives(session, valve_id)
        starts = {life.started_t: life.life for life in lives if life.started_t is not None}
        items = [_event_view(e, starts.get(e.t) if e.kind in NEW_LIFE_KINDS else None) for e in events]
        return {"valve_id": valve_id, "life": valve.life, "items": items, "lives": [_life_view(x) for x in lives]}
