"""The hooks that announce live events from inside their transaction: each accepted batch's
prognosis (ingestion) and each alarm transition (app/services/alarms.py)."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

from sqlalchemy.orm import Session

from app.events.protocol import AlarmEvent, PrognosisEvent
from app.repositories import events as events_repo


def publish_prognoses(session: Session, results: Sequence[Mapping[str, Any]],
                      valves: Mapping[str, Any]) -> None:
    """``results`` of ``ingest_batches`` (duplicates skipped), ``valves`` by id (for the site).

    PostgreSQL: NOTIFY, which the server delivers to every listening API process on commit and
    drops on rollback. SQLite: nothing to do; the prognosis snapshot written in the same
    transaction is the outbox that each process polls (app/events/sources.py).
    """
    if session.get_bind().dialect.name != "postgresql":
        return
    payloads = [
        PrognosisEvent(valve_id=r["valve_id"], site=valves[r["valve_id"]].site,
                       last_t=(r["prognosis"] or {}).get("last_t"), prognosis=r["prognosis"]).notify_payload()
        for r in results if not r["duplicate"]
    ]
    events_repo.notify(session, payloads)


def publish_alarm(session: Session, *, kind: str, alarm: Mapping[str, Any]) -> None:
    """Announce an alarm transition from inside its transaction: NOTIFY on PostgreSQL (delivered
    on commit); on SQLite the transition's history row is the outbox each process polls."""
    if session.get_bind().dialect.name == "postgresql":
        events_repo.notify(session, [AlarmEvent(kind=kind, alarm=dict(alarm)).notify_payload()])
