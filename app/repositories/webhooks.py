"""Webhooks and their delivery outbox. Claims use ``FOR UPDATE SKIP LOCKED`` on PostgreSQL so
any number of workers can poll; on SQLite the write transaction (BEGIN IMMEDIATE) serializes
claimers. A claim moves the row's ``next_attempt_at`` to the end of the claim, so a delivery
whose worker died is due again once the claim has run out."""

from __future__ import annotations

from collections.abc import Iterable
from datetime import datetime, timedelta
from typing import Any

from sqlalchemy import delete, func, insert, select, update
from sqlalchemy.orm import Session

from app.models import Webhook, WebhookDelivery
from app.models.types import utcnow


def get(session: Session, webhook_id: str) -> Webhook | None:
    return session.get(Webhook, webhook_id)


def all_webhooks(session: Session) -> list[Webhook]:
    return list(session.scalars(select(Webhook).order_by(Webhook.webhook_id)))


def subscribers(session: Session, event_type: str) -> list[str]:
    """Ids of the webhooks that subscribe to ``event_type`` (webhooks are few: filtered here)."""
    rows = session.execute(select(Webhook.webhook_id, Webhook.events).order_by(Webhook.webhook_id))
    return [webhook_id for webhook_id, events in rows if event_type in events]


def add(session: Session, *, webhook_id: str, url: str, secret: str, events: list[str]) -> Webhook:
    now = utcnow()
    webhook = Webhook(webhook_id=webhook_id, url=url, secret=secret, events=events, created_at=now, updated_at=now)
    session.add(webhook)
    session.flush()
    return webhook


def remove(session: Session, webhook_id: str) -> bool:
    """Delete a webhook and its deliveries; False when there was none."""
    session.execute(delete(WebhookDelivery).where(WebhookDelivery.webhook_id == webhook_id))
    return session.execute(delete(Webhook).where(Webhook.webhook_id == webhook_id)).rowcount == 1


def add_deliveries(session: Session, *, webhook_ids: Iterable[str], message_id: str, event_type: str,
                   body: str, due_at: datetime) -> int:
    rows = [{"webhook_id": w, "message_id": message_id, "event_type": event_type, "body": body,
             "state": "pending", "attempts": 0, "next_attempt_at": due_at, "created_at": due_at}
            for w in webhook_ids]
    if rows:
        session.execute(insert(WebhookDelivery), rows)
    return len(rows)


def state_counts(session: Session, webhook_ids: Iterable[str] | None = None) -> dict[str, dict[str, int]]:
    """{webhook_id: {state: deliveries}} (states without deliveries absent)."""
    stmt = select(WebhookDelivery.webhook_id, WebhookDelivery.state, func.count()).group_by(
        WebhookDelivery.webhook_id, WebhookDelivery.state)
    if webhook_ids is not None:
        stmt = stmt.where(WebhookDelivery.webhook_id.in_(list(webhook_ids)))
    counts: dict[str, dict[str, int]] = {}
    for webhook_id, state, n in session.execute(stmt):
        counts.setdefault(webhook_id, {})[state] = n
    return counts


def recent(session: Session, webhook_id: str, *, limit: int, state: str | None = None) -> list[WebhookDelivery]:
    """The webhook's latest deliveries (of one ``state``), newest first."""
    stmt = (select(WebhookDelivery).where(WebhookDelivery.webhook_id == webhook_id)
            .order_by(WebhookDelivery.id.desc()).limit(limit))
    if state is not None:
        stmt = stmt.where(WebhookDelivery.state == state)
    return list(session.scalars(stmt))


def any_due(session: Session, now: datetime | None = None) -> bool:
    """Whether a pending delivery is due (a read, so an idle worker takes no write lock)."""
    stmt = select(WebhookDelivery.id).where(WebhookDelivery.state == "pending",
                                            WebhookDelivery.next_attempt_at <= (now or utcnow())).limit(1)
    return session.execute(stmt).first() is not None


def claim_due(session: Session, *, worker_id: str, lease_s: float, limit: int,
              now: datetime | None = None) -> list[dict[str, Any]]:
    """Claim up to ``limit`` due pending deliveries for ``worker_id``, oldest due first: each
    try is counted now (so one that kills its worker every time still ends) and the row is not
    due again until ``lease_s`` has passed. Returns each with its webhook's url and secret."""
    now = now or utcnow()
    rows = session.execute(
        select(WebhookDelivery.id)
        .where(WebhookDelivery.state == "pending", WebhookDelivery.next_attempt_at <= now)
        .order_by(WebhookDelivery.next_attempt_at, WebhookDelivery.id)
        .limit(limit)
        .with_for_update(skip_locked=True)
    ).scalars().all()
    if not rows:
        return []
    session.execute(update(WebhookDelivery).where(WebhookDelivery.id.in_(rows)).values(
        attempts=WebhookDelivery.attempts + 1, claimed_by=worker_id,
        next_attempt_at=now + timedelta(seconds=lease_s), last_attempt_at=now))
    claimed = session.execute(
        select(WebhookDelivery.id, WebhookDelivery.webhook_id, WebhookDelivery.message_id, WebhookDelivery.body,
               WebhookDelivery.attempts, Webhook.url, Webhook.secret)
        .join(Webhook, Webhook.webhook_id == WebhookDelivery.webhook_id)
        .where(WebhookDelivery.id.in_(rows))
        .order_by(WebhookDelivery.next_attempt_at, WebhookDelivery.id))
    return [row._asdict() for row in claimed]


def record_attempt(session: Session, delivery_id: int, *, worker_id: str, attempts: int, state: str,
                   next_attempt_at: datetime, status: int | None, error: str | None, tries: int | None = None,
                   now: datetime | None = None) -> bool:
    """Store the outcome of the claim that made ``attempts`` while ``worker_id`` still holds it
    (False if not: its claim ran out and another worker took the delivery); ``tries`` corrects
    the count (a claim that found the last try unfinished sends nothing)."""
    now = now or utcnow()
    values: dict[str, Any] = {"state": state, "next_attempt_at": next_attempt_at, "claimed_by": None,
                              "last_status": status, "last_error": error}
    if tries is not None:
        values["attempts"] = tries
    if state == "delivered":
        values["delivered_at"] = now
    result = session.execute(
        update(WebhookDelivery)
        .where(WebhookDelivery.id == delivery_id, WebhookDelivery.state == "pending",
               WebhookDelivery.claimed_by == worker_id, WebhookDelivery.attempts == attempts)
        .values(**values))
    return result.rowcount == 1


def get_delivery(session: Session, webhook_id: str, delivery_id: int) -> WebhookDelivery | None:
    delivery = session.get(WebhookDelivery, delivery_id, with_for_update=True)
    return delivery if delivery is not None and delivery.webhook_id == webhook_id else None


def delete_finished(session: Session, *, before: datetime, limit: int) -> int:
    """Delete up to ``limit`` delivered or dead deliveries last tried before ``before``."""
    ids = select(WebhookDelivery.id).where(WebhookDelivery.state.in_(("delivered", "dead")),
                                           WebhookDelivery.last_attempt_at < before).limit(limit)
    return session.execute(delete(WebhookDelivery).where(WebhookDelivery.id.in_(ids.scalar_subquery()))).rowcount
