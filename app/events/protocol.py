"""The live events, a prognosis after an accepted batch and an alarm transition: their NOTIFY
payload form (PostgreSQL) and the WebSocket message sent to clients."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import orjson

# PostgreSQL refuses NOTIFY payloads of 8000 bytes or more; larger prognoses travel by reference
NOTIFY_PAYLOAD_LIMIT = 7900


@dataclass(frozen=True)
class PrognosisEvent:
    """A prognosis after one accepted batch. ``prognosis`` is None when only the reference
    (valve_id, last_t) came through and the receiver must load the snapshot itself."""

    valve_id: str
    site: str | None
    last_t: float | None
    prognosis: dict[str, Any] | None

    @property
    def deliverable(self) -> bool:
        return self.prognosis is not None

    def notify_payload(self, limit: int | None = None) -> str:
        limit = NOTIFY_PAYLOAD_LIMIT if limit is None else limit
        full = orjson.dumps({"v": self.valve_id, "s": self.site, "t": self.last_t, "p": self.prognosis})
        if len(full) <= limit:
            return full.decode()
        return orjson.dumps({"v": self.valve_id, "s": self.site, "t": self.last_t}).decode()

    @classmethod
    def from_notify_payload(cls, payload: str) -> "PrognosisEvent":
        data = orjson.loads(payload)
        return cls(valve_id=data["v"], site=data.get("s"), last_t=data.get("t"), prognosis=data.get("p"))

    def message(self) -> str:
        """The WebSocket text frame: the same prognosis object as GET /valves/{id}/prognosis."""
        return orjson.dumps({"type": "prognosis", "valve_id": self.valve_id, "site": self.site,
                             "prognosis": self.prognosis}).decode()


@dataclass(frozen=True)
class AlarmEvent:
    """An alarm transition (``kind``: raised, acknowledged, silenced, cleared) with the alarm as
    it stands after it (the API view, JSON-ready)."""

    kind: str
    alarm: dict[str, Any]
    deliverable = True

    @property
    def valve_id(self) -> str:
        return self.alarm["valve_id"]

    @property
    def site(self) -> str | None:
        return self.alarm.get("site")

    def notify_payload(self) -> str:
        # an alarm view is small (its two texts at most 500 characters each): always in full
        return orjson.dumps({"type": "alarm", "k": self.kind, "a": self.alarm}).decode()

    def message(self) -> str:
        """The WebSocket text frame: the alarm as GET /alarms lists it."""
        return orjson.dumps({"type": "alarm", "transition": self.kind, "valve_id": self.valve_id,
                             "site": self.site, "alarm": self.alarm}).decode()


LiveEvent = PrognosisEvent | AlarmEvent


def event_from_notify_payload(payload: str) -> LiveEvent:
    data = orjson.loads(payload)
    if data.get("type") == "alarm":
        return AlarmEvent(kind=data["k"], alarm=data["a"])
    return PrognosisEvent(valve_id=data["v"], site=data.get("s"), last_t=data.get("t"), prognosis=data.get("p"))
