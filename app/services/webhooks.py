"""Outbound webhooks: registration (URL, secret and events checked, the host against
``VALVE_HEALTH_WEBHOOK_HOSTS``), the views, and ``enqueue``, which writes one outbox row per
subscribed webhook inside the caller's transaction, so an event is queued exactly when the change
it reports commits. The worker delivers them (app/worker/webhook_delivery.py)."""

from __future__ import annotations

import uuid
from datetime import datetime
from typing import Any
from urllib.parse import urlsplit

import orjson
from sqlalchemy.exc import IntegrityError
from sqlalchemy.orm import Session

from app.db.engine import Database
from app.errors import Conflict, InvalidInput, NotFound
from app.models.types import utcnow
from app.repositories import webhooks as webhooks_repo
from app.schemas.webhook import EVENT_TYPES
from app.services.webhook_signature import InvalidSecret, secret_hint, secret_key
from app.settings import Settings

RECENT_DELIVERIES = 50  # deliveries (and dead letters) a webhook's view shows


def host_allowed(host: str, allowed: tuple[str, ...]) -> bool:
    """Whether a URL's host may be called: any host when the allow-list is empty."""
    return not allowed or host.lower() in allowed


def check_url(url: str, settings: Settings) -> str:
    """The URL if it is http(s) with a host the allow-list admits; InvalidInput naming ``url``."""

    def bad(problem: str, type_: str = "invalid_url") -> InvalidInput:
        return InvalidInput(f"url: {problem}", loc=("body", "url"), type_=type_)

    if any(c.isspace() or not c.isprintable() for c in url):
        raise bad("must not hold spaces or control characters")
    try:
        parts = urlsplit(url)
        port = parts.port
    except ValueError as exc:
        raise bad(f"is not a URL ({exc})") from None
    if parts.scheme not in ("http", "https"):
        raise bad(f"scheme must be http or https, was {parts.scheme!r}")
    if not parts.hostname:
        raise bad("has no host")
    if parts.username is not None or parts.password is not None:
        raise bad("must not carry credentials (user:password@); the signature authenticates the deliveries")
    if parts.fragment:
        raise bad("must not have a #fragment")
    if port == 0:
        raise bad("port must be 1-65535")
    allowed = settings.webhook_host_list
    if not host_allowed(parts.hostname, allowed):
        raise bad(f"host {parts.hostname!r} is not in VALVE_HEALTH_WEBHOOK_HOSTS ({', '.join(allowed)})",
                  type_="host_not_allowed")
    return url


def check_secret(secret: str) -> str:
    try:
        secret_key(secret)
    except InvalidSecret as exc:  # the message never repeats the secret
        raise InvalidInput(f"secret: {exc}", loc=("body", "secret"), type_="invalid_secret") from None
    return secret


def _delivery_view(d) -> dict[str, Any]:
    return {"id": d.id, "message_id": d.message_id, "event_type": d.event_type, "state": d.state,
            "attempts": d.attempts, "next_attempt_at": d.next_attempt_at if d.state == "pending" else None,
            "last_attempt_at": d.last_attempt_at, "last_status": d.last_status, "last_error": d.last_error,
            "delivered_at": d.delivered_at, "created_at": d.created_at, "payload": orjson.loads(d.body)}


def _view(webhook, counts: dict[str, int]) -> dict[str, Any]:
    return {"webhook_id": webhook.webhook_id, "url": webhook.url, "events": list(webhook.events),
            "secret_hint": secret_hint(webhook.secret), "created_at": webhook.created_at,
            "updated_at": webhook.updated_at,
            "deliveries": {state: counts.get(state, 0) for state in ("pending", "delivered", "dead")}}


def _detail(session: Session, webhook) -> dict[str, Any]:
    counts = webhooks_repo.state_counts(session, [webhook.webhook_id]).get(webhook.webhook_id, {})
    return {**_view(webhook, counts),
            "recent": [_delivery_view(d) for d in webhooks_repo.recent(session, webhook.webhook_id,
                                                                       limit=RECENT_DELIVERIES)],
            "dead_letters": [_delivery_view(d) for d in webhooks_repo.recent(
                session, webhook.webhook_id, limit=RECENT_DELIVERIES, state="dead")]}


def put_webhook(db: Database, settings: Settings, *, webhook_id: str, url: str, secret: str,
                events: list[str]) -> tuple[dict[str, Any], bool]:
    """Register or change a webhook -> (view, created). Deliveries still pending go to the new
    URL, signed with the new secret."""
    url, secret = check_url(url, settings), check_secret(secret)
    events = sorted(set(events))
    try:
        with db.write() as session:
            webhook = webhooks_repo.get(session, webhook_id)
            created = webhook is None
            if webhook is None:
                webhook = webhooks_repo.add(session, webhook_id=webhook_id, url=url, secret=secret, events=events)
            else:
                webhook.url, webhook.secret, webhook.events, webhook.updated_at = url, secret, events, utcnow()
                session.flush()
            return _detail(session, webhook), created
    except IntegrityError as exc:
        raise Conflict(f"webhook {webhook_id!r} was registered concurrently; retry the request") from exc


def get_webhook(db: Database, *, webhook_id: str) -> dict[str, Any]:
    with db.read() as session:
        webhook = webhooks_repo.get(session, webhook_id)
        if webhook is None:
            raise NotFound(f"webhook {webhook_id!r} is not registered", loc=("path", "webhook_id"))
        return _detail(session, webhook)


def list_webhooks(db: Database) -> dict[str, Any]:
    with db.read() as session:
        webhooks = webhooks_repo.all_webhooks(session)
        counts = webhooks_repo.state_counts(session)
        return {"items": [_view(w, counts.get(w.webhook_id, {})) for w in webhooks], "event_types": EVENT_TYPES}


def delete_webhook(db: Database, *, webhook_id: str) -> None:
    """Remove a webhook; its deliveries, pending ones included, go with it."""
    with db.write() as session:
        if not webhooks_repo.remove(session, webhook_id):
            raise NotFound(f"webhook {webhook_id!r} is not registered", loc=("path", "webhook_id"))


def retry_delivery(db: Database, *, webhook_id: str, delivery_id: int) -> dict[str, Any]:
    """Send a dead (or delivered) delivery again from its first try: same webhook-id and body, the
    try count from 0, due now -> its view. A pending one is 409 (it is still being tried)."""
    with db.write() as session:
        delivery = webhooks_repo.get_delivery(session, webhook_id, delivery_id)
        if delivery is None:
            raise NotFound(f"webhook {webhook_id!r} has no delivery {delivery_id}", loc=("path", "delivery_id"))
        if delivery.state == "pending":
            raise Conflict(f"delivery {delivery_id} is pending ({delivery.attempts} tries so far); the worker "
                           "tries it again by itself", loc=("path", "delivery_id"), type_="delivery_pending")
        delivery.state, delivery.attempts, delivery.next_attempt_at = "pending", 0, utcnow()
        delivery.claimed_by = delivery.delivered_at = None
        session.flush()
        return _delivery_view(delivery)


def new_message_id() -> str:
    """A webhook-id: ``msg_`` and 32 hex digits (no '.', which the signed content delimits with)."""
    return f"msg_{uuid.uuid4().hex}"


def _iso(at: datetime) -> str:
    return at.isoformat(timespec="microseconds").replace("+00:00", "Z")


def enqueue(session: Session, event_type: str, data: dict[str, Any], *,
            occurred_at: datetime | None = None) -> int:
    """Queue ``event_type`` with ``data`` for every webhook subscribed to it, in the caller's
    transaction (nothing is queued if it rolls back). Every subscriber gets the same body
    ``{"type", "timestamp", "data"}`` and the same webhook-id. Returns the deliveries queued."""
    if event_type not in EVENT_TYPES:
        raise ValueError(f"event type {event_type!r} is not in the registry (app/schemas/webhook.py)")
    webhook_ids = webhooks_repo.subscribers(session, event_type)
    if not webhook_ids:
        return 0
    now = utcnow()
    body = orjson.dumps({"type": event_type, "timestamp": _iso(occurred_at or now), "data": data}).decode()
    return webhooks_repo.add_deliveries(session, webhook_ids=webhook_ids, message_id=new_message_id(),
                                        event_type=event_type, body=body, due_at=now)
