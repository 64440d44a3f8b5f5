"""In-process fan-out of prognosis and alarm events to WebSocket subscribers, each with a bounded queue.

The hub never waits for a client: a subscriber whose queue is full is dropped (its socket is
closed by its handler), so a slow or stuck browser cannot hold up the others or ingestion.
"""

from __future__ import annotations

import asyncio
import logging
from collections import Counter
from dataclasses import dataclass, field

from app.db.engine import Database
from app.events.protocol import LiveEvent
from app.observability.metrics import WEBSOCKET_CLIENTS

log = logging.getLogger("valve_health.events")

QUEUE_SIZE = 256  # messages a client may fall behind before it is dropped


@dataclass(eq=False)
class Subscription:
    """One WebSocket client's filter and queue of serialized messages."""

    valve_id: str | None
    site: str | None
    queue: asyncio.Queue[str]
    owner: str = ""  # whose connection it is, for the per-key connection cap
    dropped: asyncio.Event = field(default_factory=asyncio.Event)
    # why the server ends the stream: RFC 6455 code and reason
    close: tuple[int, str] = (1013, "client too slow")

    def matches(self, event: LiveEvent) -> bool:
        return ((self.valve_id is None or event.valve_id == self.valve_id)
                and (self.site is None or event.site == self.site))


class EventHub:
    """Subscribers of one API process and the database source that feeds them (see sources.py).

    Every method runs on the event loop that serves the WebSockets.
    """

    def __init__(self, db: Database, *, queue_size: int | None = None) -> None:
        self.db = db
        self.queue_size = queue_size or QUEUE_SIZE
        self.dropped_clients = 0
        self.delivered = 0
        self._subscriptions: set[Subscription] = set()
        self._per_owner: Counter[str] = Counter()
        self._source = None
        self.loop: asyncio.AbstractEventLoop | None = None  # the loop every method runs on

    async def start(self) -> None:
        from app.events.sources import start_source

        self.loop = asyncio.get_running_loop()
        self._source = await start_source(self.db, self)

    async def stop(self) -> None:
        if self._source is not None:
            await self._source.stop()
            self._source = None
        for sub in list(self._subscriptions):
            sub.close = (1012, "server restarting")
            sub.dropped.set()
        WEBSOCKET_CLIENTS.dec(len(self._subscriptions))
        self._subscriptions.clear()
        self._per_owner.clear()

    @property
    def subscribers(self) -> int:
        return len(self._subscriptions)

    def subscribers_of(self, owner: str) -> int:
        return self._per_owner[owner]

    def subscribe(self, *, valve_id: str | None = None, site: str | None = None,
                  owner: str = "") -> Subscription:
        sub = Subscription(valve_id=valve_id, site=site, queue=asyncio.Queue(self.queue_size), owner=owner)
        self._subscriptions.add(sub)
        self._per_owner[owner] += 1
        WEBSOCKET_CLIENTS.inc()
        return sub

    def unsubscribe(self, sub: Subscription) -> None:
        if sub in self._subscriptions:
            self._subscriptions.discard(sub)
            WEBSOCKET_CLIENTS.dec()
            self._per_owner[sub.owner] -= 1
            if self._per_owner[sub.owner] <= 0:
                del self._per_owner[sub.owner]

    def dispatch(self, event: LiveEvent) -> None:
        """Queue ``event`` for every matching subscriber; drop those that are full."""
        if not event.deliverable:
            return
        message: str | None = None
        for sub in list(self._subscriptions):
            if not sub.matches(event):
                continue
            if message is None:
                message = event.message()  # serialized once, shared by every client
            try:
                sub.queue.put_nowait(message)
                self.delivered += 1
            except asyncio.QueueFull:
                self.unsubscribe(sub)
                self.dropped_clients += 1
                sub.dropped.set()
                log.warning("dropped a WebSocket client %d messages behind (filter valve_id=%s site=%s)",
                            sub.queue.qsize(), sub.valve_id, sub.site)
