"""Per-minute telemetry rollups: written when raw batches are pruned, read by the dashboard."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from sqlalchemy import insert, select
from sqlalchemy.orm import Session

from app.models import TelemetryRollup

COLUMNS = ("minute_t", "n", "position_min_deg", "position_max_deg", "position_mean_deg",
           "command_changes", "moving_s")


def insert_rows(session: Session, rows: Sequence[dict[str, Any]]) -> None:
    if rows:
        session.execute(insert(TelemetryRollup), list(rows))


def in_range(session: Session, valve_id: str, *, since_t: float, until_t: float) -> list[Any]:
    """Rows (``COLUMNS``) of the minutes starting in [since_t, until_t], in time order."""
    r = TelemetryRollup.__table__.c
    return list(session.execute(
        select(*(r[c] for c in COLUMNS))
        .where(r.valve_id == valve_id, r.minute_t >= since_t, r.minute_t <= until_t)
        .order_by(r.minute_t)))
