"""Maintenance events, valve lives, and the snapshot queries that find a life's true end and
its predictions."""

from __future__ import annotations

from collections.abc import Iterable
from typing import Any

from sqlalchemy import Row, select
from sqlalchemy.orm import Session

from app.models import MaintenanceEvent, PrognosisSnapshot, Valve, ValveLife


def add_event(session: Session, **values: Any) -> MaintenanceEvent:
    event = MaintenanceEvent(**values)
    session.add(event)
    session.flush()
    return event


def events(session: Session, valve_id: str) -> list[MaintenanceEvent]:
    return list(session.scalars(select(MaintenanceEvent).where(MaintenanceEvent.valve_id == valve_id)
                                .order_by(MaintenanceEvent.t, MaintenanceEvent.id)))


def last_event_t(session: Session, valve_id: str) -> float | None:
    return session.scalar(select(MaintenanceEvent.t).where(MaintenanceEvent.valve_id == valve_id)
                          .order_by(MaintenanceEvent.t.desc()).limit(1))


def add_life(session: Session, *, valve_id: str, life: int, model_id: str, started_t: float | None,
             start_friction: float | None = None, start_wear_rate: float | None = None) -> ValveLife:
    row = ValveLife(valve_id=valve_id, life=life, model_id=model_id, started_t=started_t,
                    start_friction=start_friction, start_wear_rate=start_wear_rate)
    session.add(row)
    session.flush()
    return row


def get_life(session: Session, valve_id: str, life: int) -> ValveLife | None:
    return session.get(ValveLife, (valve_id, life))


def lives(session: Session, valve_id: str) -> list[ValveLife]:
    return list(session.scalars(select(ValveLife).where(ValveLife.valve_id == valve_id).order_by(ValveLife.life)))


def usage_at(session: Session, valve_id: str, life: int, t: float) -> float:
    """The life's usage time at telemetry time ``t``: that of its last snapshot at or before t
    (0 before its first)."""
    usage = session.scalar(select(PrognosisSnapshot.usage_time_s)
                           .where(PrognosisSnapshot.valve_id == valve_id, PrognosisSnapshot.life == life,
                                  PrognosisSnapshot.last_t <= t)
                           .order_by(PrognosisSnapshot.last_t.desc()).limit(1))
    return float(usage) if usage is not None else 0.0


def first_end_of_life_usage(session: Session, valve_id: str, life: int) -> float | None:
    """Usage time of the life's first snapshot whose estimate had crossed end of life."""
    rows = session.scalars(select(PrognosisSnapshot.prognosis)
                           .where(PrognosisSnapshot.valve_id == valve_id, PrognosisSnapshot.life == life)
                           .order_by(PrognosisSnapshot.last_t))
    for prognosis in rows:
        if prognosis.get("status") == "end_of_life":
            return float(prognosis["usage_time_s"])
    return None


def ended_lives(session: Session, *, valve_ids: Iterable[str] | None = None) -> list[Row]:
    """Lives with a true end of life, with the valve's model: (ValveLife, site)."""
    stmt = (select(ValveLife, Valve.site).join(Valve, Valve.valve_id == ValveLife.valve_id)
            .where(ValveLife.eol_usage_s.is_not(None)).order_by(ValveLife.valve_id, ValveLife.life))
    if valve_ids is not None:
        stmt = stmt.where(ValveLife.valve_id.in_(sorted(set(valve_ids))))
    return list(session.execute(stmt).all())


def life_predictions(session: Session, valve_id: str, life: int) -> list[tuple[float, dict[str, Any], float]]:
    """(usage_time_s, rul_s summary, lives_interval_scale) of every snapshot of the life, in time
    order (documents from before the lives' scale: 1, what applied then)."""
    rows = session.execute(select(PrognosisSnapshot.usage_time_s, PrognosisSnapshot.prognosis)
                           .where(PrognosisSnapshot.valve_id == valve_id, PrognosisSnapshot.life == life)
                           .order_by(PrognosisSnapshot.last_t))
    return [(float(u), p.get("rul_s") or {}, float(p.get("lives_interval_scale") or 1.0)) for u, p in rows]
