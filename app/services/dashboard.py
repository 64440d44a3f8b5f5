"""What the dashboard reads beyond the REST basics: every valve's full latest prognosis in one
request, the recent position trace of one valve against its command, and its per-minute summaries
over a long range (rollups where the raw samples were pruned)."""

from __future__ import annotations

from typing import Any

import numpy as np
from prognostics.valve import DEG_PER_RAD, command_to_setpoint_rad

from app.db.engine import Database
from app.errors import NotFound
from app.repositories import samples as samples_repo
from app.repositories import valve_models as models_repo
from app.repositories import valves as valves_repo
from app.models.types import utcnow
from app.services.retention import MINUTE_COLUMNS, minute_summaries
from app.services.valves import ne107_now


def fleet_prognoses(db: Database, *, site: str | None, limit: int, offset: int) -> dict[str, Any]:
    """Valves with their full latest prognosis (null before the first batch), lowest RUL p50 first."""
    now = utcnow()
    with db.read() as session:
        rows, total = valves_repo.list_page(session, site=site, sort="rul", limit=limit, offset=offset,
                                            with_prognosis=True, now=now)
        items = []
        for v in rows:
            ne107 = ne107_now(v, now)
            items.append({"valve_id": v.valve_id, "model_id": v.model_id, "label": v.label, "site": v.site,
                          "life": v.life, "last_t": v.last_t, "ne107": ne107,
                          "prognosis": None if v.prognosis is None else {**v.prognosis, "ne107": ne107}})
    return {"items": items, "total": total, "limit": limit, "offset": offset}


def _registered(session, valve_id: str):
    valve = valves_repo.get(session, valve_id)
    if valve is None:
        raise NotFound(f"valve {valve_id!r} is not registered", loc=("path", "valve_id"))
    return valve


def recent_samples(db: Database, *, valve_id: str, seconds: float) -> dict[str, Any]:
    """The last ``seconds`` of telemetry (telemetry clock, ending at the last accepted sample)."""
    with db.read() as session:
        valve = _registered(session, valve_id)
        if valve.last_t is None:
            t = command = position = np.empty(0)
        else:
            t, command, position = samples_repo.recent(session, valve_id, since_t=valve.last_t - seconds)
    command_deg = command_to_setpoint_rad(command) * DEG_PER_RAD  # eq. 12
    return {"valve_id": valve_id, "seconds": seconds, "t": t.tolist(), "command_ma": command.tolist(),
            "command_deg": np.asarray(command_deg).tolist(), "position_deg": position.tolist()}


def minutes(db: Database, *, valve_id: str, seconds: float) -> dict[str, Any]:
    """Per-minute summaries of the last ``seconds`` of telemetry (telemetry clock, ending at the
    last accepted sample): from the rollups where raw samples were pruned, else from the raw ones."""
    with db.read() as session:
        valve = _registered(session, valve_id)
        if valve.last_t is None:
            columns = {c: [] for c in MINUTE_COLUMNS}
        else:
            columns = minute_summaries(session, valve_id, model=models_repo.get(session, valve.model_id),
                                       since_t=valve.last_t - seconds, until_t=valve.last_t)
    return {"valve_id": valve_id, "seconds": seconds, **columns}
