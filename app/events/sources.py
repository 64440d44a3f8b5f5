"""Where a process hears about prognoses committed by any process: PostgreSQL LISTEN, or on
SQLite a poll of the prognosis snapshot table (the outbox every accepted batch already writes).
"""

from __future__ import annotations

import asyncio
import logging
from typing import Protocol

from app.db.engine import Database
from app.events.protocol import AlarmEvent, LiveEvent, PrognosisEvent, event_from_notify_payload
from app.repositories import alarms as alarms_repo
from app.repositories import events as events_repo

log = logging.getLogger("valve_health.events")

POLL_S = 0.2  # SQLite: how often each process looks for new snapshots
POLL_BATCH = 1000
RECONNECT_S = (0.5, 1.0, 2.0, 5.0)  # PostgreSQL: back-off between reconnection attempts


class Dispatcher(Protocol):
    @property
    def subscribers(self) -> int: ...

    def dispatch(self, event: LiveEvent) -> None: ...


class Source(Protocol):
    async def stop(self) -> None: ...


async def start_source(db: Database, hub: Dispatcher) -> Source:
    source: PostgresListener | SQLitePoller
    source = PostgresListener(db, hub) if db.dialect == "postgresql" else SQLitePoller(db, hub)
    await source.start()
    return source


class SQLitePoller:
    """Reads snapshots, and alarm transitions, with an id above its cursors every ``poll_s``.

    SQLite serializes writers (BEGIN IMMEDIATE), so snapshot ids grow in commit order and the
    cursor misses nothing; the rows are history anyway, so there is nothing to prune. While no
    client is subscribed only the cursor moves (no prognosis is loaded).
    """

    def __init__(self, db: Database, hub: Dispatcher, *, poll_s: float | None = None) -> None:
        self.db, self.hub = db, hub
        self.poll_s = poll_s or POLL_S
        self._cursor = 0
        self._alarm_cursor = 0
        self._task: asyncio.Task | None = None

    async def start(self) -> None:
        self._cursor = await asyncio.to_thread(self._last_id)
        self._alarm_cursor = await asyncio.to_thread(self._last_alarm_id)
        self._task = asyncio.create_task(self._run(), name="valve-health-sqlite-events")

    async def stop(self) -> None:
        if self._task is not None:
            self._task.cancel()
            await asyncio.gather(self._task, return_exceptions=True)

    def _last_id(self) -> int:
        with self.db.read() as session:
            return events_repo.last_snapshot_id(session)

    def _last_alarm_id(self) -> int:
        with self.db.read() as session:
            return alarms_repo.last_transition_id(session)

    def _fetch_alarms(self, cursor: int) -> list[tuple[int, str, dict]]:
        with self.db.read() as session:
            return alarms_repo.transitions_after(session, cursor, limit=POLL_BATCH)

    def _fetch(self, cursor: int) -> list[tuple[int, str, str | None, dict]]:
        with self.db.read() as session:
            return events_repo.snapshots_after(session, cursor, limit=POLL_BATCH)

    async def _run(self) -> None:
        while True:
            await asyncio.sleep(self.poll_s)
            try:
                if not self.hub.subscribers:
                    self._cursor = max(self._cursor, await asyncio.to_thread(self._last_id))
                    self._alarm_cursor = max(self._alarm_cursor, await asyncio.to_thread(self._last_alarm_id))
                    continue
                while True:
                    alarms = await asyncio.to_thread(self._fetch_alarms, self._alarm_cursor)
                    for row_id, kind, alarm in alarms:
                        self._alarm_cursor = row_id
                        self.hub.dispatch(AlarmEvent(kind=kind, alarm=alarm))
                    if len(alarms) < POLL_BATCH:
                        break
                while True:
                    rows = await asyncio.to_thread(self._fetch, self._cursor)
                    for row_id, valve_id, site, prognosis in rows:
                        self._cursor = row_id
                        self.hub.dispatch(PrognosisEvent(valve_id=valve_id, site=site,
                                                         last_t=prognosis.get("last_t"), prognosis=prognosis))
                    if len(rows) < POLL_BATCH:
                        break
            except Exception:  # a locked or briefly unavailable database: try again next tick
                log.exception("polling prognosis events failed")


class PostgresListener:
    """One dedicated autocommit connection LISTENing on the schema's channel.

    Notifications are delivered on commit, in commit order, to every listening process. A
    payload too large for NOTIFY carries only (valve_id, last_t) and the snapshot is loaded here.
    If the connection drops it reconnects with back-off; events committed meanwhile are missed
    (clients reload the fleet when their socket reconnects).
    """

    def __init__(self, db: Database, hub: Dispatcher) -> None:
        self.db, self.hub = db, hub
        self.conninfo = db.engine.url.set(drivername="postgresql").render_as_string(hide_password=False)
        self.channel: str | None = None
        self._connection = None
        self._task: asyncio.Task | None = None

    async def start(self) -> None:
        await self._connect()  # fail fast at startup if the database cannot be reached
        self._task = asyncio.create_task(self._run(), name="valve-health-pg-listen")

    async def stop(self) -> None:
        if self._task is not None:
            self._task.cancel()
            await asyncio.gather(self._task, return_exceptions=True)
        await self._close()

    async def _connect(self) -> None:
        import psycopg

        self._connection = await psycopg.AsyncConnection.connect(self.conninfo, autocommit=True)
        self.channel = await events_repo.listen(self._connection)

    async def _close(self) -> None:
        if self._connection is not None:
            try:
                await self._connection.close()
            except Exception:  # already broken
                pass
            self._connection = None

    async def _run(self) -> None:
        attempt = 0
        while True:
            try:
                if self._connection is None:
                    await self._connect()
                    log.info("listening for prognosis events again on %s", self.channel)
                attempt = 0
                async for notification in self._connection.notifies():
                    await self._handle(notification.payload)
            except asyncio.CancelledError:
                raise
            except Exception:
                log.exception("prognosis event listener failed; reconnecting")
                await self._close()
                await asyncio.sleep(RECONNECT_S[min(attempt, len(RECONNECT_S) - 1)])
                attempt += 1

    async def _handle(self, payload: str) -> None:
        if not self.hub.subscribers:  # nobody to tell: skip parsing (a fleet request sends hundreds)
            return
        try:
            event = event_from_notify_payload(payload)
        except (ValueError, KeyError, TypeError):
            log.warning("ignoring a malformed event notification: %.200s", payload)
            return
        if isinstance(event, PrognosisEvent) and event.prognosis is None and event.last_t is not None:
            found = await asyncio.to_thread(self._load, event.valve_id, event.last_t)
            if found is None:
                return
            event = PrognosisEvent(valve_id=event.valve_id, site=found[0], last_t=event.last_t,
                                   prognosis=found[1])
        self.hub.dispatch(event)

    def _load(self, valve_id: str, last_t: float) -> tuple[str | None, dict] | None:
        with self.db.read() as session:
            return events_repo.snapshot_prognosis(session, valve_id, last_t)
