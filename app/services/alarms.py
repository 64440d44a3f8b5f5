"""Alarms: raised once per valve and NE 107 condition while it holds, cleared when it no longer
does; acknowledged (who, when, a note) and silenced (until a time) by people; every transition
kept as history and announced live through ``record_transition``, the one function every
transition goes through, inside the transaction that changes the alarm."""

from __future__ import annotations

from collections.abc import Sequence
from datetime import datetime, timedelta
from typing import Any

from sqlalchemy.orm import Session

from app.db.engine import Database
from app.errors import Conflict, InvalidInput, NotFound
from app.events import publish_alarm
from app.models import Alarm, AlarmTransition
from app.models.types import utcnow
from app.repositories import alarms as alarms_repo
from app.repositories import valves as valves_repo
from app.schemas.alarm import AlarmOut
from app.services.ne107 import CONDITIONS, RANK, Ne107Status, Reason, StatusRules, stale_reason
from app.services.webhooks import enqueue as enqueue_webhooks

# conditions that raise an alarm: all but the estimate's own state (every valve starts a life
# learning and without data; that is no event a team acts on)
ALARMED_CONDITIONS = frozenset(CONDITIONS) - {"learning", "no_data"}
SYSTEM = "system"  # who raises and clears alarms
MAX_SILENCE = timedelta(days=366)


def alarm_view(alarm: Alarm, site: str | None, now: datetime | None = None) -> dict[str, Any]:
    now = now or utcnow()
    return {"id": alarm.id, "valve_id": alarm.valve_id, "site": site, "life": alarm.life,
            "condition": alarm.condition, "severity": alarm.severity, "message": alarm.message,
            "state": alarm.state, "acknowledged": alarm.acknowledged,
            "acknowledged_by": alarm.acknowledged_by, "acknowledged_at": alarm.acknowledged_at,
            "ack_note": alarm.ack_note, "silenced_until": alarm.silenced_until,
            "silenced": alarm.silenced_until is not None and alarm.silenced_until > now,
            "raised_at": alarm.raised_at, "cleared_at": alarm.cleared_at, "updated_at": alarm.updated_at}


def _transition_view(t: AlarmTransition) -> dict[str, Any]:
    return {"id": t.id, "kind": t.kind, "at": t.at, "by": t.by, "note": t.note, "silenced_until": t.silenced_until}


def record_transition(session: Session, alarm: Alarm, kind: str, *, site: str | None, at: datetime,
                      by: str | None = None, note: str | None = None,
                      silenced_until: datetime | None = None) -> AlarmTransition:
    """Record that ``alarm`` (already changed, in ``session``'s transaction) went through
    ``kind`` (raised | acknowledged | silenced | cleared): its history row, holding the alarm as
    it now stands, and the live ``{"type": "alarm"}`` event (NOTIFY on PostgreSQL, delivered on
    commit; SQLite processes poll the history rows), and the ``alarm.<kind>`` webhook deliveries
    in the outbox. Every alarm transition goes through here."""
    view = AlarmOut.model_validate(alarm_view(alarm, site, at)).model_dump(mode="json")
    row = alarms_repo.add_transition(session, alarm_id=alarm.id, kind=kind, at=at, by=by, note=note,
                                     silenced_until=silenced_until, alarm=view)
    publish_alarm(session, kind=kind, alarm=view)
    enqueue_webhooks(session, f"alarm.{kind}", view, occurred_at=at)
    return row


def _raise(session: Session, *, valve_id: str, life: int, site: str | None, reason: Reason, at: datetime) -> Alarm:
    alarm = alarms_repo.add(session, valve_id=valve_id, life=life, condition=reason.code, severity=reason.category,
                            severity_rank=RANK[reason.category], message=reason.message[:500], state="active",
                            acknowledged=False, raised_at=at, updated_at=at)
    record_transition(session, alarm, "raised", site=site, at=at, by=SYSTEM)
    return alarm


def _clear(session: Session, alarm: Alarm, *, site: str | None, at: datetime, note: str | None = None) -> None:
    alarm.state, alarm.cleared_at, alarm.updated_at = "cleared", at, at
    session.flush()
    record_transition(session, alarm, "cleared", site=site, at=at, by=SYSTEM, note=note)


def follow_conditions(session: Session, *, valve_id: str, life: int, site: str | None, active: Sequence[str],
                      statuses: Sequence[Ne107Status], at: datetime) -> list[str]:
    """Raise and clear the valve's alarms along the NE 107 statuses of its new batches (in
    order; the valve row is locked): a condition that appears raises one alarm, one that is
    gone clears it. ``active``: the conditions with an active alarm before -> after."""
    current = list(active)
    for status in statuses:
        holding = {r.code: r for r in status.reasons if r.code in ALARMED_CONDITIONS}
        gone = [c for c in current if c not in holding]
        if gone:
            for alarm in alarms_repo.active_of(session, valve_id, gone).values():
                _clear(session, alarm, site=site, at=at)
            current = [c for c in current if c in holding]
        for code, reason in holding.items():
            if code not in current:
                _raise(session, valve_id=valve_id, life=life, site=site, reason=reason, at=at)
                current.append(code)
    return current


def clear_all(session: Session, valve: Any, *, note: str) -> None:
    """Clear every active alarm of a (locked) valve: it was replaced, repaired or reset."""
    conditions = list(valve.alarm_conditions or [])
    if not conditions:
        return
    at = utcnow()
    for alarm in alarms_repo.active_of(session, valve.valve_id, conditions).values():
        _clear(session, alarm, site=valve.site, at=at, note=note)
    valve.alarm_conditions, valve.stale_alarmed = [], False


def raise_stale_alarms(db: Database, *, now: datetime | None = None, limit: int = 1000) -> int:
    """Raise the stale-telemetry alarm of every valve whose telemetry turned stale (no batch
    received for its model's ``stale_after_s``, server clock) -> how many were raised. The
    worker runs it periodically; a batch received later clears the alarm."""
    now = now or utcnow()
    raised = 0
    with db.write() as session:
        ids = alarms_repo.stale_candidates(session, now, limit=limit)
        for valve in valves_repo.lock(session, ids).values():
            if valve.stale_alarmed or valve.ne107_stale_at is None or valve.ne107_stale_at > now:
                continue  # another worker got there first, or a batch came in meanwhile
            limit_s = (valve.ne107_stale_at - valve.received_at).total_seconds()
            reason = stale_reason((now - valve.received_at).total_seconds(), StatusRules(stale_after_s=limit_s))
            _raise(session, valve_id=valve.valve_id, life=valve.life, site=valve.site, reason=reason, at=now)
            valve.alarm_conditions = [*(valve.alarm_conditions or []), reason.code]
            valve.stale_alarmed = True
            raised += 1
        session.flush()
    return raised


def list_alarms(db: Database, *, state: str, valve_id: str | None, site: str | None, limit: int,
                offset: int) -> dict[str, Any]:
    now = utcnow()
    with db.read() as session:
        rows, total = alarms_repo.list_page(session, state=state, valve_id=valve_id, site=site, now=now,
                                            limit=limit, offset=offset)
        return {"items": [alarm_view(a, s, now) for a, s in rows], "total": total, "limit": limit,
                "offset": offset}


def _not_found(alarm_id: int) -> NotFound:
    return NotFound(f"alarm {alarm_id} does not exist", loc=("path", "alarm_id"))


def get_alarm(db: Database, *, alarm_id: int) -> dict[str, Any]:
    with db.read() as session:
        found = alarms_repo.get(session, alarm_id)
        if found is None:
            raise _not_found(alarm_id)
        return {**alarm_view(*found), "history": [_transition_view(t) for t in alarms_repo.history(session, alarm_id)]}


def acknowledge(db: Database, *, alarm_id: int, by: str, note: str | None) -> dict[str, Any]:
    """Acknowledge an alarm, active or cleared -> its view; 409 when it already is."""
    with db.write() as session:
        found = alarms_repo.lock(session, alarm_id)
        if found is None:
            raise _not_found(alarm_id)
        alarm, site = found
        if alarm.acknowledged:
            raise Conflict(f"alarm {alarm_id} was already acknowledged by {alarm.acknowledged_by} at "
                           f"{alarm.acknowledged_at.isoformat()}", loc=("path", "alarm_id"),
                           type_="already_acknowledged")
        now = utcnow()
        alarm.acknowledged, alarm.acknowledged_by, alarm.acknowledged_at = True, by, now
        alarm.ack_note, alarm.updated_at = note, now
        session.flush()
        record_transition(session, alarm, "acknowledged", site=site, at=now, by=by, note=note)
        return alarm_view(alarm, site, now)


def silence(db: Database, *, alarm_id: int, by: str, until: datetime | None = None, for_s: float | None = None,
            note: str | None) -> dict[str, Any]:
    """Silence an active alarm until ``until``, or for ``for_s`` from now (later than now, at
    most 366 days ahead; a new silence replaces the last) -> its view; 409 for a cleared alarm."""
    now = utcnow()
    if until is None:
        until = now + timedelta(seconds=for_s or 0.0)
    if until <= now:
        raise InvalidInput(f"until must be in the future, was {until.isoformat()} (now {now.isoformat()})",
                           loc=("body", "until"), type_="past_time")
    if until > now + MAX_SILENCE:
        raise InvalidInput(f"until may be at most 366 days ahead, was {until.isoformat()}",
                           loc=("body", "until"), type_="too_far")
    with db.write() as session:
        found = alarms_repo.lock(session, alarm_id)
        if found is None:
            raise _not_found(alarm_id)
        alarm, site = found
        if alarm.state != "active":
            raise Conflict(f"alarm {alarm_id} was cleared at {alarm.cleared_at.isoformat()}; only an active "
                           "alarm can be silenced", loc=("path", "alarm_id"), type_="alarm_cleared")
        alarm.silenced_until, alarm.updated_at = until, now
        session.flush()
        record_transition(session, alarm, "silenced", site=site, at=now, by=by, note=note, silenced_until=until)
        return alarm_view(alarm, site, now)
