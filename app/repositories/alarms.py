"""Alarms and their transitions: the listing, row locks for acknowledging and silencing, the
active alarm of a condition, and the history the live stream polls on SQLite."""

from __future__ import annotations

from collections.abc import Iterable
from datetime import datetime
from typing import Any

from sqlalchemy import ColumnElement, and_, case, func, or_, select, update
from sqlalchemy.orm import Session

from app.models import Alarm, AlarmTransition, Valve

# state= of the listing -> its condition at ``now``
STATES = ("open", "active", "cleared", "unacknowledged", "acknowledged", "silenced", "all")


def _state_filter(state: str, now: datetime) -> ColumnElement[bool] | None:
    return {
        "open": or_(Alarm.state == "active", Alarm.acknowledged.is_(False)),
        "active": Alarm.state == "active",
        "cleared": Alarm.state == "cleared",
        "unacknowledged": Alarm.acknowledged.is_(False),
        "acknowledged": Alarm.acknowledged.is_(True),
        "silenced": and_(Alarm.silenced_until.is_not(None), Alarm.silenced_until > now),
        "all": None,
    }[state]


def list_page(session: Session, *, state: str, valve_id: str | None, site: str | None, now: datetime,
              limit: int, offset: int) -> tuple[list[tuple[Alarm, str | None]], int]:
    """(alarm, site) pairs, active first, then most severe, then newest; and the total count."""
    where: list[ColumnElement[bool]] = []
    condition = _state_filter(state, now)
    if condition is not None:
        where.append(condition)
    if valve_id is not None:
        where.append(Alarm.valve_id == valve_id)
    if site is not None:
        where.append(Valve.site == site)
    joined = select(Alarm, Valve.site).join(Valve, Valve.valve_id == Alarm.valve_id).where(*where)
    rows = session.execute(
        joined.order_by(case((Alarm.state == "active", 0), else_=1), Alarm.severity_rank, Alarm.id.desc())
        .limit(limit).offset(offset)).all()
    total = session.scalar(select(func.count()).select_from(Alarm).join(Valve, Valve.valve_id == Alarm.valve_id)
                           .where(*where))
    return [(r[0], r[1]) for r in rows], int(total or 0)


def lock(session: Session, alarm_id: int) -> tuple[Alarm, str | None] | None:
    """The alarm, row-locked, with its valve's site."""
    alarm = session.scalars(select(Alarm).where(Alarm.id == alarm_id).with_for_update()).one_or_none()
    if alarm is None:
        return None
    return alarm, session.scalar(select(Valve.site).where(Valve.valve_id == alarm.valve_id))


def get(session: Session, alarm_id: int) -> tuple[Alarm, str | None] | None:
    row = session.execute(select(Alarm, Valve.site).join(Valve, Valve.valve_id == Alarm.valve_id)
                          .where(Alarm.id == alarm_id)).first()
    return None if row is None else (row[0], row[1])


def active_of(session: Session, valve_id: str, conditions: Iterable[str]) -> dict[str, Alarm]:
    """The valve's active alarms of ``conditions``, by condition."""
    wanted = sorted(set(conditions))
    if not wanted:
        return {}
    rows = session.scalars(select(Alarm).where(Alarm.valve_id == valve_id, Alarm.state == "active",
                                               Alarm.condition.in_(wanted)))
    return {a.condition: a for a in rows}


def add(session: Session, **fields: Any) -> Alarm:
    return _flushed(session, Alarm(**fields))


def add_transition(session: Session, **fields: Any) -> AlarmTransition:
    return _flushed(session, AlarmTransition(**fields))


def _flushed(session: Session, row: Any) -> Any:
    """``row`` added and flushed (its id assigned)."""
    session.add(row)
    session.flush()
    return row


def history(session: Session, alarm_id: int) -> list[AlarmTransition]:
    return list(session.scalars(select(AlarmTransition).where(AlarmTransition.alarm_id == alarm_id)
                                .order_by(AlarmTransition.id)))


def last_transition_id(session: Session) -> int:
    return int(session.scalar(select(func.coalesce(func.max(AlarmTransition.id), 0))) or 0)


def transitions_after(session: Session, after_id: int, *, limit: int) -> list[tuple[int, str, dict[str, Any]]]:
    """(id, kind, alarm view) of the transitions with id > ``after_id``, in id order (SQLite's
    serialized writers assign them in commit order, as for prognosis snapshots)."""
    rows = session.execute(select(AlarmTransition.id, AlarmTransition.kind, AlarmTransition.alarm)
                           .where(AlarmTransition.id > after_id).order_by(AlarmTransition.id).limit(limit))
    return [(int(r[0]), r[1], r[2]) for r in rows]


def stale_candidates(session: Session, now: datetime, *, limit: int) -> list[str]:
    """Valves whose telemetry turned stale and whose stale alarm is not raised yet."""
    return list(session.scalars(select(Valve.valve_id).where(
        Valve.ne107_stale_at.is_not(None), Valve.ne107_stale_at <= now, Valve.stale_alarmed.is_(False))
        .order_by(Valve.valve_id).limit(limit)))


def set_valve_alarms(session: Session, valve_id: str, *, conditions: list[str], stale_alarmed: bool) -> None:
    session.execute(update(Valve).where(Valve.valve_id == valve_id)
                    .values(alarm_conditions=conditions, stale_alarmed=stale_alarmed))
