"""Telemetry batches (packed samples) and prognosis snapshots."""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from typing import Any

from sqlalchemy import bindparam, delete, insert, select
from sqlalchemy.orm import Session

from app.db.driver_statement import driver_statement
from app.models import PrognosisSnapshot, TelemetryBatch, TelemetryRollup


def existing_batch_ids(session: Session, keys: Iterable[tuple[str, str]]) -> set[tuple[str, str]]:
    """Which (valve_id, batch_id) pairs are already stored (one query for the whole request:
    the unique (valve_id, batch_id) index answers both IN lists)."""
    wanted = set(keys)
    if not wanted:
        return set()
    rows = session.execute(
        select(TelemetryBatch.valve_id, TelemetryBatch.batch_id)
        .where(TelemetryBatch.valve_id.in_(sorted({v for v, _ in wanted})),
               TelemetryBatch.batch_id.in_(sorted({b for _, b in wanted})))
    )
    return {(r[0], r[1]) for r in rows} & wanted


def _insert(session: Session, table, rows: Sequence[dict[str, Any]]) -> None:
    """One executemany INSERT on the driver's cursor (rows all hold the same columns)."""
    if rows:
        columns = tuple(rows[0])
        stmt = driver_statement(session, ("insert", table.name, columns),
                                lambda: insert(table).values({c: bindparam(c) for c in columns}))
        stmt.execute_many(session, rows)


def insert_batches(session: Session, rows: Sequence[dict[str, Any]]) -> None:
    _insert(session, TelemetryBatch.__table__, rows)


def insert_snapshots(session: Session, rows: Sequence[dict[str, Any]]) -> None:
    _insert(session, PrognosisSnapshot.__table__, rows)


def snapshots(session: Session, valve_id: str, *, since: float | None, limit: int,
              life: int | None = None) -> list[PrognosisSnapshot]:
    stmt = select(PrognosisSnapshot).where(PrognosisSnapshot.valve_id == valve_id)
    if life is not None:
        stmt = stmt.where(PrognosisSnapshot.life == life)
    if since is not None:
        stmt = stmt.where(PrognosisSnapshot.last_t > since)
    return list(session.scalars(stmt.order_by(PrognosisSnapshot.last_t).limit(limit)))


def oldest_batches(session: Session, valve_id: str, *, limit: int) -> list[Any]:
    """(id, t0, t1, received_at) of a valve's ``limit`` earliest batches, in time order."""
    b = TelemetryBatch.__table__.c
    return list(session.execute(select(b.id, b.t0, b.t1, b.received_at).where(b.valve_id == valve_id)
                                .order_by(b.t0).limit(limit)))


def delete_batches(session: Session, valve_id: str, ids: Sequence[int]) -> None:
    b = TelemetryBatch.__table__.c
    session.execute(delete(TelemetryBatch).where(b.valve_id == valve_id, b.id.in_(list(ids))))


def delete_valve_history(session: Session, valve_id: str) -> tuple[int, int]:
    """Remove a valve's stored batches, their per-minute rollups and its prognosis snapshots ->
    (batches, snapshots) removed."""
    batches = session.execute(delete(TelemetryBatch).where(TelemetryBatch.valve_id == valve_id)).rowcount
    session.execute(delete(TelemetryRollup).where(TelemetryRollup.valve_id == valve_id))
    snapshots = session.execute(delete(PrognosisSnapshot).where(PrognosisSnapshot.valve_id == valve_id)).rowcount
    return int(batches or 0), int(snapshots or 0)
