"""Recent raw samples of a valve, decoded from its packed telemetry batches."""

from __future__ import annotations

import numpy as np
from sqlalchemy import select
from sqlalchemy.orm import Session

from app.models import TelemetryBatch

STORAGE_DTYPE = "<f8"  # how ingestion packs each sample column (little-endian float64)


def recent(session: Session, valve_id: str, *, since_t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(t_s, command_ma, position_deg) of the samples with t >= ``since_t``, in time order."""
    rows = session.execute(
        select(TelemetryBatch.t_s, TelemetryBatch.command_ma, TelemetryBatch.position_deg)
        .where(TelemetryBatch.valve_id == valve_id, TelemetryBatch.t1 >= since_t)
        .order_by(TelemetryBatch.t0)
    ).all()
    if not rows:
        empty = np.empty(0)
        return empty, empty, empty
    t, command, position = (np.concatenate([np.frombuffer(r[i], dtype=STORAGE_DTYPE) for r in rows])
                            for i in range(3))
    keep = t >= since_t
    return t[keep], command[keep], position[keep]
