"""Raw telemetry retention: batches received longer ago than the retention period are replaced by
per-minute rollups (``prognostics.minute_rollup``), in bounded transactions, one valve at a time.

What is never dropped: a batch the valve has not processed (its last sample after the valve's
``last_t``), a batch an active replay has not read yet (app/services/replay.py) and the valve's
last batch.
Minutes are only rolled up whole: a batch that shares a minute with a kept batch is kept too,
so every minute is either all rollup or all raw, and raw samples start where rollups end.
"""

from __future__ import annotations

from dataclasses import dataclass
from datetime import datetime, timedelta
from typing import Any

from prognostics.minute_rollup import MinuteRollups, minute_of, minute_rollups
from sqlalchemy.orm import Session

from app.db.engine import Database
from app.models.types import utcnow
from app.repositories import replays as replays_repo
from app.repositories import rollups as rollups_repo
from app.repositories import samples as samples_repo
from app.repositories import telemetry as telemetry_repo
from app.repositories import valve_models as models_repo
from app.repositories import valves as valves_repo
from app.services import model_objects
from app.settings import Settings

VALVE_PAGE = 500  # valve ids read per query while walking the fleet
# the columns of minute_summaries: the rollup columns and whether each minute is a stored rollup
MINUTE_COLUMNS = (*rollups_repo.COLUMNS, "rolled_up")


@dataclass(frozen=True)
class RetentionPolicy:
    """Keep raw batches ``days``; delete at most ``max_batches`` per transaction; the worker
    prunes every ``interval_s``."""

    days: float
    max_batches: int = 1000
    interval_s: float = 3600.0

    @classmethod
    def from_settings(cls, settings: Settings) -> "RetentionPolicy | None":
        """None when raw telemetry is kept forever (``raw_retention_days`` unset)."""
        if settings.raw_retention_days is None:
            return None
        return cls(days=settings.raw_retention_days, max_batches=settings.prune_max_batches,
                   interval_s=settings.prune_interval_s)


@dataclass
class PruneReport:
    valves: int = 0  # valves that lost raw batches
    batches: int = 0
    samples: int = 0
    minutes: int = 0  # rollup rows written

    def as_dict(self) -> dict[str, int]:
        return {"valves": self.valves, "batches": self.batches, "samples": self.samples,
                "minutes": self.minutes}


def _droppable(batches: list[Any], *, cutoff: datetime, last_t: float, replayed_until: float | None,
               max_batches: int) -> int:
    """-> k: drop ``batches[:k]`` (the valve's earliest, in time order). The cut falls between two
    batches that share no minute, so the minutes before it are complete; it is the latest such
    cut within ``max_batches``, else the first one (minutes longer than the bound go whole).
    ``batches[k]`` always exists: the last batch a window holds is never dropped."""
    eligible = 0
    for b in batches:
        if b.received_at >= cutoff or b.t1 > last_t or (replayed_until is not None and b.t1 > replayed_until):
            break
        eligible += 1
    cuts = [j for j in range(1, min(eligible, len(batches) - 1) + 1)
            if minute_of(batches[j].t0) > batches[j - 1].t1]
    within = [j for j in cuts if j <= max_batches]
    return within[-1] if within else (cuts[0] if cuts else 0)


def _rollup_rows(valve_id: str, rollups: MinuteRollups, model_version: int) -> list[dict[str, Any]]:
    columns = {c: getattr(rollups, c) for c in rollups_repo.COLUMNS}
    return [{"valve_id": valve_id, "model_version": model_version,
             **{c: values[i].item() for c, values in columns.items()}}
            for i in range(rollups.minute_t.size)]


def _prune_valve_step(session: Session, valve_id: str, *, cutoff: datetime,
                      max_batches: int) -> tuple[int, int, int]:
    """One bounded transaction for one valve -> (batches, samples, minutes) dropped/written."""
    valve = valves_repo.lock(session, [valve_id]).get(valve_id)  # no ingestion or replay meanwhile
    if valve is None or valve.last_t is None:
        return 0, 0, 0
    limit = max_batches + 1
    while True:
        batches = telemetry_repo.oldest_batches(session, valve_id, limit=limit)
        k = _droppable(batches, cutoff=cutoff, last_t=valve.last_t,
                       replayed_until=replays_repo.replayed_until(session, valve_id), max_batches=max_batches)
        if k or len(batches) < limit:
            break
        limit *= 2  # no whole minute within the window: it may end further on
    if k == 0:
        return 0, 0, 0
    drop_ids = [b.id for b in batches[:k]]
    t, command, position = samples_repo.of_batches(session, drop_ids)
    t_next, command_next, _ = samples_repo.of_batches(session, [batches[k].id])
    model = models_repo.get(session, valve.model_id)
    params, tuning = model_objects.physics(model.model_id, model.version, model.params, model.tuning)
    rollups = minute_rollups(t, command, position, deadband_rad=params.deadband, gap_s=tuning.gap_s,
                             next_sample=(float(t_next[0]), float(command_next[0])))
    rollups_repo.insert_rows(session, _rollup_rows(valve_id, rollups, model.version))
    telemetry_repo.delete_batches(session, valve_id, drop_ids)
    return k, int(t.size), int(rollups.minute_t.size)


def prune(db: Database, *, policy: RetentionPolicy, now: datetime | None = None) -> PruneReport:
    """Drop every raw batch received before ``now - policy.days`` that may go, writing its
    minutes' rollups first, at most ``policy.max_batches`` batches per transaction."""
    cutoff = (now or utcnow()) - timedelta(days=policy.days)
    report = PruneReport()
    after: str | None = None
    while True:
        with db.read() as session:
            ids = valves_repo.ids_after(session, after, limit=VALVE_PAGE)
        if not ids:
            return report
        after = ids[-1]
        for valve_id in ids:
            touched = False
            while True:
                with db.write() as session:
                    batches, samples, minutes = _prune_valve_step(
                        session, valve_id, cutoff=cutoff, max_batches=policy.max_batches)
                if batches == 0:
                    break
                touched = True
                report.batches += batches
                report.samples += samples
                report.minutes += minutes
            report.valves += touched


def minute_summaries(session: Session, valve_id: str, *, model: Any, since_t: float,
                     until_t: float) -> dict[str, Any]:
    """Per-minute summaries of [since_t, until_t]: rollups where raw batches were pruned,
    computed from the raw samples (under the valve's current model) where they remain."""
    first_minute = float(minute_of(since_t))
    stored = rollups_repo.in_range(session, valve_id, since_t=first_minute, until_t=until_t)
    t, command, position = samples_repo.recent(session, valve_id, since_t=first_minute)
    keep = t <= until_t
    params, tuning = model_objects.physics(model.model_id, model.version, model.params, model.tuning)
    raw = minute_rollups(t[keep], command[keep], position[keep], deadband_rad=params.deadband,
                         gap_s=tuning.gap_s)
    out: dict[str, Any] = {c: [getattr(r, c) for r in stored] + getattr(raw, c).tolist()
                           for c in rollups_repo.COLUMNS}
    out["rolled_up"] = [True] * len(stored) + [False] * int(raw.minute_t.size)
    return out

