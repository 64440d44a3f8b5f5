"""Webhook registration bodies and views, and the registry of event types a webhook may
subscribe to (the ``type`` of each delivered body)."""

from __future__ import annotations

from datetime import datetime
from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, Field

# every event the service emits, with what it means; a webhook names the ones it wants
EVENT_TYPES: dict[str, str] = {
    "alarm.raised": "an alarm became active",
    "alarm.acknowledged": "someone acknowledged an alarm",
    "alarm.silenced": "someone silenced an alarm until a time",
    "alarm.cleared": "the condition behind an alarm ended",
    "maintenance.recorded": "a maintenance event (repaired, replaced, inspected, failed) was recorded",
}
EventType = Literal[tuple(EVENT_TYPES)]  # type: ignore[valid-type]
DeliveryState = Literal["pending", "delivered", "dead"]


class WebhookIn(BaseModel):
    model_config = ConfigDict(extra="forbid", strict=True)

    url: str = Field(max_length=2048, description="http:// or https:// URL the deliveries are POSTed to; its "
                                                  "host must be in VALVE_HEALTH_WEBHOOK_HOSTS when that is set")
    # checked by the service, never echoed in an error
    secret: str = Field(description="whsec_ + base64 of 24-64 random bytes (Standard Webhooks); signs every "
                                    "delivery; never returned", json_schema_extra={"writeOnly": True, "pattern": r"^whsec_[A-Za-z0-9+/]{32,128}={0,2}$"})
    events: list[EventType] = Field(min_length=1, max_length=32,
                                    description="the event types to deliver")


class DeliveryOut(BaseModel):
    id: int
    message_id: str = Field(description="the webhook-id header: the same on every try")
    event_type: str
    state: DeliveryState
    attempts: int
    next_attempt_at: datetime | None = Field(description="when the next try is due (pending only)")
    last_attempt_at: datetime | None
    last_status: int | None = Field(description="HTTP status of the last try (null: no answer)")
    last_error: str | None
    delivered_at: datetime | None
    created_at: datetime
    payload: dict[str, Any] = Field(description="the body delivered: type, timestamp, data")


class DeliveryCounts(BaseModel):
    pending: int
    delivered: int
    dead: int


class WebhookOut(BaseModel):
    webhook_id: str
    url: str
    events: list[str]
    secret_hint: str = Field(description="whsec_… and the secret's last four characters")
    created_at: datetime
    updated_at: datetime
    deliveries: DeliveryCounts


class WebhookDetail(WebhookOut):
    recent: list[DeliveryOut] = Field(description="the latest deliveries, newest first")
    dead_letters: list[DeliveryOut] = Field(description="the latest deliveries that were given up, newest first")


class WebhookPage(BaseModel):
    items: list[WebhookOut]
    event_types: dict[str, str] = Field(description="every event type a webhook may subscribe to")
