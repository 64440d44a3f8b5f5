"""SQL of the live prognosis stream: NOTIFY on PostgreSQL, the snapshot outbox poll on SQLite."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from sqlalchemy import func, select, text
from sqlalchemy.orm import Session

from app.db.driver_statement import driver_statement
from app.models import PrognosisSnapshot, Valve

# One channel per schema, so databases that hold several deployments (or test runs) in separate
# schemas do not hear each other; both sides derive it from current_schema() in SQL.
CHANNEL_PREFIX = "vh_prognosis_"


def notify(session: Session, payloads: Sequence[str]) -> None:
    """``pg_notify`` each payload on this schema's channel; delivered when the transaction commits
    (on the driver's cursor: this runs for every telemetry request)."""
    if payloads:
        stmt = driver_statement(session, "events.notify", lambda: text(
            "SELECT pg_notify(:prefix || current_schema(), p) FROM unnest(CAST(:payloads AS text[])) AS p"))
        stmt.execute_many(session, [{"prefix": CHANNEL_PREFIX, "payloads": list(payloads)}])


async def listen(connection: Any) -> str:
    """LISTEN on this schema's channel with a psycopg ``AsyncConnection`` (autocommit) -> the channel."""
    from psycopg import sql

    cursor = await connection.execute("SELECT %s || current_schema()", (CHANNEL_PREFIX,))
    (name,) = await cursor.fetchone()
    await connection.execute(sql.SQL("LISTEN {}").format(sql.Identifier(name)))
    return str(name)


def last_snapshot_id(session: Session) -> int:
    return int(session.scalar(select(func.coalesce(func.max(PrognosisSnapshot.id), 0))) or 0)


def snapshots_after(session: Session, after_id: int, *, limit: int) -> list[tuple[int, str, str | None, dict]]:
    """Snapshots with id > ``after_id`` in id order -> (id, valve_id, site, prognosis).

    On SQLite writers are serialized, so ids are assigned in commit order and a cursor over them
    misses nothing (on PostgreSQL a sequence is not commit-ordered; there NOTIFY is used instead).
    """
    rows = session.execute(
        select(PrognosisSnapshot.id, PrognosisSnapshot.valve_id, Valve.site, PrognosisSnapshot.prognosis)
        .join(Valve, Valve.valve_id == PrognosisSnapshot.valve_id)
        .where(PrognosisSnapshot.id > after_id)
        .order_by(PrognosisSnapshot.id)
        .limit(limit)
    )
    return [(int(r[0]), r[1], r[2], r[3]) for r in rows]


def snapshot_prognosis(session: Session, valve_id: str, last_t: float) -> tuple[str | None, dict] | None:
    """(site, prognosis) of the valve's snapshot that ends at ``last_t``, or None if it is gone."""
    row = session.execute(
        select(Valve.site, PrognosisSnapshot.prognosis)
        .join(Valve, Valve.valve_id == PrognosisSnapshot.valve_id)
        .where(PrognosisSnapshot.valve_id == valve_id, PrognosisSnapshot.last_t == last_t)
        .order_by(PrognosisSnapshot.id.desc())
        .limit(1)
    ).first()
    return None if row is None else (row[0], row[1])
