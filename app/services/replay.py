"""Re-estimation after a model change: a valve's current life replayed from its stored raw
telemetry under the model's new version, chunk by chunk, then swapped in atomically.

A replay starts where the life started (the model's nominal state, or the prior its repair gave)
and treats each stored batch as ingestion did: loop-fault samples left out, the NE 107 travel
check run again, so its end state is the one a valve streamed from scratch under the version has.

Each chunk of ``chunk_batches`` stored batches is filtered outside any transaction and its
partial estimate checkpointed (the job row holds the estimate, the usage-rate statistics and the
end of the last batch replayed), so a replay whose worker died resumes where it stopped and ends
with the same estimate. Live telemetry keeps being filtered on the valve's old estimate meanwhile;
every accepted batch is stored, and the replay reads stored batches until it reaches the tail.
The last batches (at most one chunk) are replayed inside the transaction that swaps the valve's
estimate, under the valve's row lock, which ingestion takes too: every batch accepted before the
swap is in the replayed estimate, every batch after it is filtered on the replayed estimate, and
none is counted twice. The swap writes one prognosis snapshot; earlier snapshots stay as they
were predicted (the scorecard scores what was said at the time).

A life whose raw samples were partly pruned by retention (app/services/retention.py) is refused
naming the pruned span: per-minute rollups cannot drive the filter, and starting it mid-life
from the nominal state would forget the wear before the pruned span. Retention drops no
batch an active replay has not read yet. A maintenance event that starts a new life, a reset, a
new model version or a change of the valve's model supersedes an active replay.
"""

from __future__ import annotations

import threading
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from prognostics import FilterTuning, SurrogateFit, ValveEstimate, ValveParams, ingest_and_predict_many
from prognostics import initial_estimate
from sqlalchemy.orm import Session

from app.db.engine import Database
from app.errors import Conflict, NotFound
from app.events import publish_prognoses
from app.models.types import utcnow
from app.repositories import maintenance as maintenance_repo
from app.repositories import replays as replays_repo
from app.repositories import samples as samples_repo
from app.repositories import telemetry as telemetry_repo
from app.repositories import valve_models as models_repo
from app.repositories import valves as valves_repo
from app.services import alarms as alarms_service
from app.services import model_objects
from app.services.ingestion import advance_rate, estimate_columns, prognosis_record, snapshot_row
from app.services.ne107 import Observation, StatusRules, TravelCheck, TravelState, check_travel, classify
from app.services.telemetry_body import loop_band
from app.services.usage_rate import UsageRate
from app.settings import Settings

Batch = tuple[float, Any, Any, Any]  # samples_repo.batches_after: (t1, t_s, command_ma, position_deg)
Progress = Callable[[dict[str, Any]], None]


@dataclass(frozen=True)
class ReplayPolicy:
    """Stored batches replayed per checkpoint; how long a running replay may go without one
    before another worker takes it over."""

    chunk_batches: int = 200
    lease_s: float = 300.0
    # the NAMUR NE 43 band: samples outside it never reached the filter (as in ingestion)
    loop_fault_ma_low: float = 3.6
    loop_fault_ma_high: float = 21.0

    @classmethod
    def from_settings(cls, settings: Settings) -> "ReplayPolicy":
        return cls(chunk_batches=settings.replay_chunk_batches, lease_s=settings.replay_lease_s,
                   loop_fault_ma_low=settings.loop_fault_ma_low, loop_fault_ma_high=settings.loop_fault_ma_high)


@dataclass(frozen=True)
class _Model:
    """What replaying a valve's life needs of its model and life: the physics, serving surrogate,
    status rules, the life's start (batches after it; None: all) and its starting estimate."""

    params: ValveParams
    tuning: FilterTuning
    fit: SurrogateFit | None
    surrogate_version: int | None
    rules: StatusRules
    life_start_t: float | None
    start: ValveEstimate


@dataclass(frozen=True)
class _Progress:
    """A replay's state after the batches replayed so far (what a checkpoint stores)."""

    estimate: ValveEstimate
    rate: UsageRate | None
    travel: TravelState
    prognosis: dict[str, Any] | None  # after the last batch that reached the filter, once predicted

    @classmethod
    def of(cls, job: Any, start: ValveEstimate) -> "_Progress":
        return cls(estimate=ValveEstimate.from_dict(job.estimate) if job.estimate else start,
                   rate=UsageRate.from_dict(job.usage_rate), travel=TravelState.from_dict(job.travel),
                   prognosis=job.prognosis)


def replay_view(row: Any) -> dict[str, Any]:
    """A replay job as the API shows it (``app.schemas.replay.ReplayOut``)."""
    total = row.batches_total
    progress = 1.0 if row.status == "done" else (min(1.0, row.batches_done / total) if total else None)
    return {"id": row.id, "valve_id": row.valve_id, "life": row.life, "state": row.status,
            "model_id": row.model_id, "model_version": row.model_version, "reason": row.reason,
            "batches_done": row.batches_done, "batches_total": total, "samples_done": row.samples_done,
            "progress": progress, "attempts": row.attempts, "message": row.message,
            "created_at": row.created_at, "started_at": row.started_at, "finished_at": row.finished_at}


def status_view(row: Any) -> dict[str, Any]:
    """The short form the prognosis carries (``app.schemas.prognosis.ReplayStatus``)."""
    view = replay_view(row)
    return {k: view[k] for k in ("id", "state", "model_version", "reason", "batches_done", "batches_total",
                                 "progress", "message", "created_at", "finished_at")}


def _model(session: Session, job: Any) -> _Model:
    models, serving = models_repo.physics_with_serving(session, [job.model_id])
    model = models[job.model_id]
    params, tuning = model_objects.physics(model.model_id, model.version, model.params, model.tuning)
    fit = surrogate_version = None
    if job.model_id in serving:
        surrogate_id, surrogate_version = serving[job.model_id]
        fit = model_objects.surrogate_by_id(surrogate_id, lambda i: models_repo.surrogate_fit(session, i))
    life = maintenance_repo.get_life(session, job.valve_id, job.life)
    start = initial_estimate(params, tuning, friction=getattr(life, "start_friction", None),
                             wear_rate=getattr(life, "start_wear_rate", None))
    return _Model(params=params, tuning=tuning, fit=fit, surrogate_version=surrogate_version,
                  rules=StatusRules.from_overrides(model.status_rules),
                  life_start_t=life.started_t if life is not None else None, start=start)


def _pruned_reason(session: Session, valve: Any) -> str | None:
    """Why the life cannot be replayed from raw samples, or None when every batch that reached
    the filter is stored. Retention drops a valve's batches oldest first, so the life's batches
    are all there when its first one that reached the filter (where its usage rate started) is."""
    rate = UsageRate.from_dict(valve.usage_rate)
    life = maintenance_repo.get_life(session, valve.valve_id, valve.life)
    after = life.started_t if life is not None else None
    first = samples_repo.first_t0(session, valve.valve_id, after_t=after)
    if rate is None or first == rate.start_t:
        return None
    version = (valve.prognosis or {}).get("estimate_model_version", valve.model_version)
    return (f"the raw samples of life {valve.life} from its start at t = {rate.start_t!r} up to "
            f"t = {first!r} were pruned by raw telemetry retention and survive only as per-minute rollups, "
            f"which cannot drive the filter; the estimate stays as it is (model version {version} and later)")


def _obsolete(job: Any, valve: Any, model: Any) -> str | None:
    """Why the job no longer applies (it is superseded), or None."""
    if valve is None:
        return "the valve is no longer registered"
    if valve.life != job.life:
        return f"the valve started life {valve.life}, which begins from the model's nominal state"
    if valve.model_id != job.model_id:
        return f"the valve moved to model {valve.model_id!r}"
    if model is None or model.version != job.model_version:
        version = model.version if model is not None else "?"
        return f"model {job.model_id!r} changed to version {version}; the replay under it follows its surrogate"
    if not valve.samples:
        return "the valve was reset: its telemetry starts over"
    return None


def enqueue_for_model(session: Session, *, model_id: str, model_version: int) -> int:
    """Queue a replay under ``model_version`` of every valve of the model that has an estimate
    (the version's surrogate just became ready), superseding older ones -> how many."""
    lives = valves_repo.lives_with_estimate(session, model_id)
    replays_repo.supersede_active(session, [vid for vid, _ in lives],
                                  message=f"superseded by the replay under model version {model_version}")
    for valve_id, life in lives:
        replays_repo.add(session, valve_id=valve_id, model_id=model_id, model_version=model_version, life=life,
                         reason="model_change")
    return len(lives)


def request_replay(db: Database, *, valve_id: str) -> tuple[dict[str, Any], bool]:
    """Queue a replay of the valve's current life under its model's current version ->
    (job view, created). A replay already queued or running under that version is returned as is."""
    with db.write() as session:
        valve = valves_repo.lock(session, [valve_id]).get(valve_id)
        if valve is None:
            raise NotFound(f"valve {valve_id!r} is not registered", loc=("path", "valve_id"))
        if not valve.samples:
            raise Conflict(f"valve {valve_id!r} has no telemetry in its current life (life {valve.life}): "
                           "nothing to replay", loc=("path", "valve_id"), type_="no_telemetry")
        model = models_repo.get(session, valve.model_id)
        current = replays_repo.active(session, valve_id)
        if current is not None and current.model_version == model.version and current.life == valve.life:
            return replay_view(current), False
        pruned = _pruned_reason(session, valve)
        if pruned is not None:
            raise Conflict(f"valve {valve_id!r} cannot be replayed: {pruned}", loc=("path", "valve_id"),
                           type_="telemetry_pruned")
        replays_repo.supersede_active(session, [valve_id],
                                      message=f"superseded by a requested replay under model version {model.version}")
        row = replays_repo.add(session, valve_id=valve_id, model_id=valve.model_id, model_version=model.version,
                               life=valve.life, reason="request")
        return replay_view(row), True


def get_replay(db: Database, *, valve_id: str) -> dict[str, Any]:
    with db.read() as session:
        if valves_repo.get(session, valve_id) is None:
            raise NotFound(f"valve {valve_id!r} is not registered", loc=("path", "valve_id"))
        row = replays_repo.latest(session, valve_id)
        if row is None:
            raise NotFound(f"valve {valve_id!r} has never been replayed", loc=("path", "valve_id"),
                           type_="no_replay")
        return replay_view(row)


def current_status(session: Session, *, valve_id: str, life: int) -> dict[str, Any] | None:
    """The latest replay of the valve's life, for its prognosis (None: never replayed)."""
    row = replays_repo.latest_status(session, valve_id, life=life)
    return status_view(row) if row is not None else None


def _replay_batches(m: _Model, policy: ReplayPolicy, at: _Progress, batches: list[Batch], *,
                    job: tuple[str, int, int]) -> tuple[_Progress, TravelCheck | None, int]:
    """Batch by batch, exactly as ingestion filtered them (the same batch boundaries; loop-fault
    samples left out; a batch none of whose samples reached the filter leaves the estimate as it
    was), each predicted as ingestion predicted it (its forecast joins the estimate's record), the
    prognosis kept from the last batch that reached the filter -> the progress, the last
    batch's travel check and its loop-fault samples. ``job`` is (valve_id, life, model_version)."""
    valve_id, life, model_version = job
    fed = []
    for _, t, command, position in batches:
        mask = loop_band(command, low_ma=policy.loop_fault_ma_low, high_ma=policy.loop_fault_ma_high)
        fed.append((t, command, position) if mask is None else (t[mask], command[mask], position[mask]))
    last_fed = max((i for i, f in enumerate(fed) if f[0].size), default=-1)
    estimate, rate, travel, prognosis = at.estimate, at.rate, at.travel, at.prognosis
    check, faults = None, 0
    for i, ((_, t, _, _), arrays) in enumerate(zip(batches, fed)):
        if arrays[0].size:
            before_s = float(estimate.usage_time_s)
            # every batch predicted, as it was live: each tracking forecast joins the estimate's
            # record, which calibrates the next prognosis's intervals (prognostics.calibration)
            (result, predicted), = ingest_and_predict_many([(m.params, m.tuning, m.fit, estimate, *arrays)])
            if i == last_fed:
                rate, prognosis = prognosis_record(
                    valve_id=valve_id, life=life, model_version=model_version,
                    estimate_model_version=model_version, surrogate_version=m.surrogate_version,
                    tuning=m.tuning, rate=rate, usage_before_s=before_s, estimate=result.estimate,
                    prognosis=predicted, t0=float(t[0]), t1=float(t[-1]))
            else:
                rate = advance_rate(rate, t0=float(t[0]), usage_before_s=before_s, t1=float(t[-1]),
                                    usage_s=float(result.estimate.usage_time_s))
            estimate = result.estimate
        check = check_travel(travel, *arrays, m.params.deadband, m.rules)
        travel, faults = check.state, int(t.size - arrays[0].size)
    return _Progress(estimate=estimate, rate=rate, travel=travel, prognosis=prognosis), check, faults


def _close(db: Database, job_id: int, worker_id: str, *, status: str, message: str | None) -> None:
    with db.write() as session:
        job = replays_repo.held(session, job_id, worker_id=worker_id)
        if job is not None:
            replays_repo.finish(job, status=status, message=message)


def _swap(db: Database, job_id: int, worker_id: str, *, policy: ReplayPolicy) -> bool | None:
    """Replay the valve's last stored batches and switch it to the replayed estimate, under its row
    lock -> True when swapped, False when more than a chunk remains (replay another chunk first),
    None when the job is gone (superseded, or taken over by another worker)."""
    with db.write() as session:
        job = replays_repo.get(session, job_id)
        rows = valves_repo.lock_states(session, [job.valve_id]) if job is not None else {}
        job = replays_repo.held(session, job_id, worker_id=worker_id)
        if job is None or job.valve_id not in rows:
            return None
        row = rows[job.valve_id]
        problem = _obsolete(job, valves_repo.get(session, job.valve_id), models_repo.get(session, job.model_id))
        if problem is not None:
            replays_repo.finish(job, status="superseded", message=problem)
            return None
        m = _model(session, job)
        after = job.through_t if job.through_t is not None else m.life_start_t
        tail = samples_repo.batches_after(session, job.valve_id, after_t=after, limit=policy.chunk_batches + 1)
        if len(tail) > policy.chunk_batches:
            return False
        if not tail or tail[-1][0] != row.last_t:
            replays_repo.finish(job, status="failed", message=(
                f"the stored batches end at t = {tail[-1][0] if tail else None!r}, the valve's last sample is at "
                f"t = {row.last_t!r}"))
            return None
        done, check, faults = _replay_batches(m, policy, _Progress.of(job, m.start), tail,
                                              job=(job.valve_id, job.life, job.model_version))
        status = classify(Observation(done.prognosis, check, faults), m.rules)
        document = {**done.prognosis, "ne107": status.as_dict()}
        now = utcnow()
        # the replayed status raises and clears alarms as a new batch's would
        conditions = alarms_service.follow_conditions(session, valve_id=job.valve_id, life=job.life, site=row.site,
                                                      active=row.alarm_conditions or [], statuses=[status], at=now)
        valves_repo.save_states(session, [{
            "valve_id": job.valve_id, **estimate_columns(estimate=done.estimate, prognosis=document, rate=done.rate),
            "ne107": status.as_dict(), "ne107_rank": status.rank, "travel": done.travel.as_dict(),
            "alarm_conditions": conditions, "updated_at": now}])
        telemetry_repo.insert_snapshots(session, [snapshot_row(valve_id=job.valve_id, estimate=done.estimate,
                                                               prognosis=document, now=now)])
        publish_prognoses(session, [{"valve_id": job.valve_id, "duplicate": False, "prognosis": document}],
                          {job.valve_id: row})
        job.batches_done += len(tail)
        job.samples_done += sum(int(b[1].size) for b in tail)
        job.batches_total = job.batches_done
        job.through_t = tail[-1][0]
        replays_repo.finish(job, status="done")
        return True


def _chunk(db: Database, job_id: int, worker_id: str, *, policy: ReplayPolicy) -> bool | None:
    """Replay the next chunk and checkpoint it -> True when the swap is next (at most a chunk left),
    False when more chunks follow, None when the job is gone or was closed."""
    with db.read() as session:
        job = replays_repo.get(session, job_id)
        if job is None or job.status != "running" or job.claimed_by != worker_id:
            return None
        valve = valves_repo.get(session, job.valve_id)
        problem = _obsolete(job, valve, models_repo.get(session, job.model_id))
        pruned = skip = None
        if problem is None and job.through_t is None:
            pruned = _pruned_reason(session, valve)
            if job.reason == "model_change" and (valve.prognosis or {}).get("estimate_model_version") == job.model_version:
                skip = f"the life's estimate is already under model version {job.model_version}"
        if problem or pruned or skip:
            batches = []
        else:
            m = _model(session, job)
            after = job.through_t if job.through_t is not None else m.life_start_t
            batches = samples_repo.batches_after(session, job.valve_id, after_t=after, limit=policy.chunk_batches + 1)
            remaining, _ = samples_repo.count_after(session, job.valve_id, after_t=after)
            at, batches_done = _Progress.of(job, m.start), job.batches_done
            ident = (job.valve_id, job.life, job.model_version)
    if problem or pruned or skip:
        status = "superseded" if problem else ("refused" if pruned else "done")
        _close(db, job_id, worker_id, status=status, message=problem or pruned or skip)
        return None
    if len(batches) <= policy.chunk_batches:
        return True
    chunk = batches[:policy.chunk_batches]
    done, _, _ = _replay_batches(m, policy, at, chunk, job=ident)
    with db.write() as session:
        job = replays_repo.held(session, job_id, worker_id=worker_id)
        if job is None:
            return None
        job.estimate, job.travel, job.prognosis = done.estimate.to_dict(), done.travel.as_dict(), done.prognosis
        job.usage_rate = done.rate.to_dict() if done.rate is not None else None
        job.through_t = chunk[-1][0]
        job.batches_done = batches_done + len(chunk)
        job.samples_done += sum(int(b[1].size) for b in chunk)
        job.batches_total = batches_done + remaining
        job.claimed_at = utcnow()  # the checkpoint renews the lease
    return False


def run_next(db: Database, *, worker_id: str, policy: ReplayPolicy, valve_id: str | None = None,
             max_chunks: int | None = None, stop: threading.Event | None = None,
             progress: Progress | None = None) -> int | None:
    """Claim the oldest claimable replay (of ``valve_id`` if given) and run it to its end, a chunk
    per checkpoint -> its id, or None when there was none. ``max_chunks`` stops after that many
    checkpoints (the job stays running; after ``policy.lease_s`` any worker resumes it), as does
    ``stop``; ``progress`` is called with the job's view after each step."""
    with db.write() as session:
        job = replays_repo.claim_next(session, worker_id=worker_id, lease_s=policy.lease_s, valve_id=valve_id)
        if job is None:
            return None
        job_id = job.id
    chunks = 0
    while not (stop is not None and stop.is_set()):
        if max_chunks is not None and chunks >= max_chunks:
            break
        step = _chunk(db, job_id, worker_id, policy=policy)
        if step is True:
            swapped = _swap(db, job_id, worker_id, policy=policy)
            step = False if swapped is False else None  # swapped or gone: the job has ended
        chunks += 1
        if progress is not None:
            with db.read() as session:
                progress(replay_view(replays_repo.get(session, job_id)))
        if step is None:
            break
    return job_id
