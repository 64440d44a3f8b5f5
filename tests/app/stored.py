"""What the database holds, read directly (the service has no use for these queries)."""

from __future__ import annotations

from sqlalchemy import select, update
from sqlalchemy.orm import Session

from app.models import PrognosisSnapshot, RefitJob, TelemetryBatch, TelemetryRollup, Valve


def jobs_of(session: Session, model_id: str) -> list[RefitJob]:
    return list(session.scalars(select(RefitJob).where(RefitJob.model_id == model_id).order_by(RefitJob.id)))


def batches_of(session: Session, valve_id: str) -> list[TelemetryBatch]:
    return list(session.scalars(
        select(TelemetryBatch).where(TelemetryBatch.valve_id == valve_id).order_by(TelemetryBatch.t0)))


def rollups_of(session: Session, valve_id: str) -> list[tuple]:
    """(minute_t, n, position min/max/mean, command_changes, moving_s) per stored minute, in order."""
    r = TelemetryRollup
    return [tuple(row) for row in session.execute(
        select(r.minute_t, r.n, r.position_min_deg, r.position_max_deg, r.position_mean_deg,
               r.command_changes, r.moving_s).where(r.valve_id == valve_id).order_by(r.minute_t))]


def age_batches(session: Session, valve_id: str, *, before_t: float, received_at) -> None:
    """Pretend the valve's batches that start before ``before_t`` were received at ``received_at``."""
    session.execute(update(TelemetryBatch)
                    .where(TelemetryBatch.valve_id == valve_id, TelemetryBatch.t0 < before_t)
                    .values(received_at=received_at))


def snapshots_of(session: Session, valve_id: str) -> list[PrognosisSnapshot]:
    return list(session.scalars(
        select(PrognosisSnapshot).where(PrognosisSnapshot.valve_id == valve_id).order_by(PrognosisSnapshot.last_t)))


def assert_stored_exactly(session: Session, valve_id: str, acknowledged: list[tuple[str, int]], *,
                          replays: int = 0) -> None:
    """The valve holds exactly the ``acknowledged`` batches ((batch_id, samples), in time order),
    each once with one prognosis snapshot, and its state counts them: nothing lost, nothing twice,
    nothing half-written. ``replays`` finished replays each add one snapshot at the last batch they
    covered."""
    batches = batches_of(session, valve_id)
    assert [(b.batch_id, b.n) for b in batches] == acknowledged
    snapshot_ts = [s.last_t for s in snapshots_of(session, valve_id)]
    assert len(snapshot_ts) == len(batches) + replays
    assert sorted(set(snapshot_ts)) == [b.t1 for b in batches]
    valve = session.get(Valve, valve_id)
    assert (valve.batches, valve.samples) == (len(batches), sum(n for _, n in acknowledged))
    assert valve.last_t == (batches[-1].t1 if batches else None)
