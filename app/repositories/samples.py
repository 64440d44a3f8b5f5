"""The storage form of sample columns (packed float64) and a valve's raw samples decoded from its
telemetry batches (the recent ones, those of given batches, or batch by batch for a replay)."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from sqlalchemy import func, select
from sqlalchemy.orm import Session

from app.models import TelemetryBatch

STORAGE_DTYPE = "<f8"  # how each sample column is stored (little-endian float64)


def pack(array: np.ndarray) -> bytes:
    """float64 little-endian bytes, the storage form of a sample column."""
    return np.ascontiguousarray(array, dtype=STORAGE_DTYPE).tobytes()


def unpack(blob: bytes) -> np.ndarray:
    return np.frombuffer(blob, dtype=STORAGE_DTYPE)


def recent(session: Session, valve_id: str, *, since_t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(t_s, command_ma, position_deg) of the samples with t >= ``since_t``, in time order."""
    rows = session.execute(
        select(TelemetryBatch.t_s, TelemetryBatch.command_ma, TelemetryBatch.position_deg)
        .where(TelemetryBatch.valve_id == valve_id, TelemetryBatch.t1 >= since_t)
        .order_by(TelemetryBatch.t0)
    ).all()
    t, command, position = _decode(rows)
    keep = t >= since_t
    return t[keep], command[keep], position[keep]


def of_batches(session: Session, ids: Sequence[int]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(t_s, command_ma, position_deg) of the batches ``ids``, in time order."""
    rows = session.execute(
        select(TelemetryBatch.t_s, TelemetryBatch.command_ma, TelemetryBatch.position_deg)
        .where(TelemetryBatch.id.in_(list(ids))).order_by(TelemetryBatch.t0)
    ).all()
    return _decode(rows)


def batches_after(session: Session, valve_id: str, *, after_t: float | None,
                  limit: int) -> list[tuple[float, np.ndarray, np.ndarray, np.ndarray]]:
    """The valve's next ``limit`` stored batches starting after ``after_t`` (all when None), in
    time order, each as (t1, t_s, command_ma, position_deg)."""
    b = TelemetryBatch.__table__.c
    stmt = select(b.t1, b.t_s, b.command_ma, b.position_deg).where(b.valve_id == valve_id)
    if after_t is not None:
        stmt = stmt.where(b.t0 > after_t)
    rows = session.execute(stmt.order_by(b.t0).limit(limit)).all()
    return [(float(r.t1), unpack(r.t_s), unpack(r.command_ma), unpack(r.position_deg)) for r in rows]


def first_t0(session: Session, valve_id: str, *, after_t: float | None) -> float | None:
    """Where the valve's first stored batch starting after ``after_t`` (all when None) starts."""
    b = TelemetryBatch.__table__.c
    stmt = select(func.min(b.t0)).where(b.valve_id == valve_id)
    if after_t is not None:
        stmt = stmt.where(b.t0 > after_t)
    return session.scalar(stmt)


def count_after(session: Session, valve_id: str, *, after_t: float | None) -> tuple[int, int]:
    """(batches, samples) stored for the valve starting after ``after_t`` (all when None)."""
    b = TelemetryBatch.__table__.c
    stmt = select(func.count(), func.coalesce(func.sum(b.n), 0)).where(b.valve_id == valve_id)
    if after_t is not None:
        stmt = stmt.where(b.t0 > after_t)
    batches, samples = session.execute(stmt).one()
    return int(batches), int(samples)


def _decode(rows) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    if not rows:
        empty = np.empty(0)
        return empty, empty, empty
    t, command, position = (np.concatenate([unpack(r[i]) for r in rows]) for i in range(3))
    return t, command, position
