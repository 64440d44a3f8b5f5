"""The fleet-wide figures of ``GET /metrics`` (valves by status, oldest prognosis, refit jobs),
read in one short transaction at scrape time."""

from __future__ import annotations

from app.db.engine import Database
from app.models.types import utcnow
from app.observability.metrics import FleetFigures
from app.repositories import fleet_metrics as repo


def read(db: Database) -> FleetFigures:
    with db.read() as session:
        return FleetFigures(now=utcnow(), valves_by_status=repo.valves_by_status(session),
                            oldest_prognosis_at=repo.oldest_prognosis_at(session),
                            jobs_by_status=repo.jobs_by_status(session),
                            refit_durations_s=repo.recent_refit_durations_s(session))
