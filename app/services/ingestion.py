"""Telemetry ingestion: lock the valve rows -> ``prognostics`` ingest and predict -> store the
packed batch, the new estimate and a prognosis snapshot, all in one transaction.

Batches arrive validated (app/services/telemetry_body.py). Checks that need the database happen
here, before anything is written: the valve exists, the batch is not a repeat (same batch_id:
reported as a duplicate, counted once), and it starts after the valve's last accepted sample
(else StaleBatch, 409). Any failure rolls the whole request back, so a fleet request is atomic.
"""

from __future__ import annotations

import time
from concurrent.futures import Executor
from dataclasses import dataclass, field
from datetime import datetime, timedelta
from typing import Any

import numpy as np
from prognostics import (
    FilterTuning, PrognosticsError, SurrogateFit, ValveEstimate, ValveParams, ingest, ingest_and_predict_many,
)
from sqlalchemy.orm import Session

from app.db.engine import Database
from app.errors import InvalidInput, Loc, NotFound, StaleBatch
from app.events import publish_prognoses
from app.models.types import utcnow
from app.observability.metrics import observe_filter
from app.repositories import telemetry as telemetry_repo
from app.repositories import valve_models as models_repo
from app.repositories import valves as valves_repo
from app.repositories.samples import pack
from app.schemas.prognosis import prognosis_document
from app.services import alarms as alarms_service
from app.services import model_objects
from app.services.ne107 import Ne107Status, Observation, StatusRules, TravelState, check_travel, classify
from app.services.prognosis_summary import summary_columns
from app.services.telemetry_body import ParsedBatch
from app.services.usage_rate import UsageRate, calendar_projection


@dataclass
class _Valve:
    """One valve through a request: its locked row, its new batches in order, and the estimate
    and prognosis as they advance batch by batch."""

    row: Any  # the locked row (valves_repo.lock_states)
    estimate: ValveEstimate | None
    last_t: float | None
    prognosis: dict[str, Any] | None
    new: list[ParsedBatch] = field(default_factory=list)
    # set for valves with new batches (_attach_models)
    model_version: int = 0
    params: ValveParams | None = None
    tuning: FilterTuning | None = None
    fit: SurrogateFit | None = None
    surrogate_version: int | None = None
    # per new batch: the estimate and prognosis after it (None while no sample has reached the
    # filter: every one a loop fault) and its NE 107 status
    computed: list[tuple[ValveEstimate | None, dict[str, Any] | None, Ne107Status]] = field(default_factory=list)
    rate: UsageRate | None = None  # this life's usage-rate statistics, advanced batch by batch
    rules: StatusRules = field(default_factory=StatusRules)
    ne107: Ne107Status | None = None  # after the valve's last new batch (_rows)
    alarm_conditions: list[str] = field(default_factory=list)  # with an active alarm (_follow_alarms)
    travel: TravelState = field(default_factory=TravelState)  # advanced batch by batch


# (batch, duplicate) in request order
Plan = list[tuple[ParsedBatch, bool]]


def _lock_valves(session: Session, batches: list[ParsedBatch], valve_loc: Loc | None) -> dict[str, _Valve]:
    rows = valves_repo.lock_states(session, (b.valve_id for b in batches))
    for b in batches:
        if b.valve_id not in rows:
            raise NotFound(f"valve {b.valve_id!r} is not registered; PUT /valves/{b.valve_id} first",
                           loc=valve_loc or (*b.loc, "valve_id"))
    return {vid: _Valve(row=row, last_t=row.last_t, prognosis=row.prognosis,
                        estimate=ValveEstimate.from_dict(row.estimate) if row.estimate else None,
                        rate=UsageRate.from_dict(row.usage_rate), travel=TravelState.from_dict(row.travel))
            for vid, row in rows.items()}


def _plan(session: Session, batches: list[ParsedBatch], valves: dict[str, _Valve]) -> Plan:
    """Decide, in request order, what each batch is: a duplicate or the next batch of its valve
    (appended to the valve's ``new``). A stale batch rejects the request before any work."""
    seen = telemetry_repo.existing_batch_ids(
        session, ((b.valve_id, b.batch_id) for b in batches if b.batch_id is not None))
    last_t = {vid: v.last_t for vid, v in valves.items()}
    plan: Plan = []
    for b in batches:
        key = (b.valve_id, b.batch_id)
        if b.batch_id is not None and key in seen:
            plan.append((b, True))
            continue
        prev = last_t[b.valve_id]
        if prev is not None and not b.t_s[0] > prev:
            raise StaleBatch(
                f"t[0] = {float(b.t_s[0])!r} is not after the last accepted sample of valve "
                f"{b.valve_id!r}, t = {prev!r}; batches must arrive in time order",
                loc=(*b.loc, "t", 0))
        last_t[b.valve_id] = float(b.t_s[-1])
        if b.batch_id is not None:
            seen.add(key)
        valves[b.valve_id].new.append(b)
        plan.append((b, False))
    return plan


def _attach_models(session: Session, valves: dict[str, _Valve]) -> None:
    """The library objects of each valve's model and serving surrogate (cached across requests)."""
    models, serving = models_repo.physics_with_serving(session, (v.row.model_id for v in valves.values()))
    fit_by_model = {mid: model_objects.surrogate_by_id(sid, lambda i: models_repo.surrogate_fit(session, i))
                    for mid, (sid, _) in serving.items()}
    for v in valves.values():
        if not v.new:
            continue
        model = models[v.row.model_id]
        v.model_version = model.version
        v.params, v.tuning = model_objects.physics(model.model_id, model.version, model.params, model.tuning)
        v.fit = fit_by_model.get(model.model_id)
        v.surrogate_version = serving[model.model_id][1] if v.fit is not None else None
        v.rules = StatusRules.from_overrides(model.status_rules)


def _estimate_model_version(v: _Valve) -> int:
    """The oldest model version under which any sample of the valve's estimate was filtered: that
    of the life's estimate so far (documents written before it was recorded: their model
    version), else the version filtering the life's first batch now."""
    if v.estimate is None or not v.prognosis:
        return v.model_version
    return int(v.prognosis.get("estimate_model_version", v.prognosis["model_version"]))


def advance_rate(rate: UsageRate | None, *, t0: float, usage_before_s: float, t1: float,
                 usage_s: float) -> UsageRate:
    """The life's usage-rate statistics after one batch from ``t0`` to ``t1``."""
    return (rate or UsageRate.start(t0, usage_before_s)).advance(t1, usage_s)


def prognosis_record(*, valve_id: str, life: int, model_version: int, estimate_model_version: int,
                     surrogate_version: int | None, tuning: FilterTuning, rate: UsageRate | None,
                     usage_before_s: float, estimate: ValveEstimate, prognosis: Any, t0: float,
                     t1: float) -> tuple[UsageRate, dict[str, Any]]:
    """The usage rate and the stored prognosis document after one batch (t0..t1) whose filtering
    left ``estimate`` and whose prediction is ``prognosis``."""
    document = prognosis_document(prognosis, rul_cap_s=tuning.rul_cap_s)
    usage_s = float(estimate.usage_time_s)
    rate = advance_rate(rate, t0=t0, usage_before_s=usage_before_s, t1=t1, usage_s=usage_s)
    return rate, {
        "valve_id": valve_id, "model_version": model_version, "estimate_model_version": estimate_model_version,
        "surrogate_version": surrogate_version, "life": life, **document,
        **calendar_projection(rate, last_t=t1, usage_s=usage_s, rul_s=document["rul_s"]),
    }


def snapshot_row(*, valve_id: str, estimate: ValveEstimate, prognosis: dict[str, Any], now: datetime) -> dict[str, Any]:
    """The prognosis snapshot row of a valve's new ``prognosis`` (a ``prognosis_record``)."""
    return {"valve_id": valve_id, "last_t": prognosis["last_t"], "usage_time_s": float(estimate.usage_time_s),
            "samples": int(estimate.samples), "model_version": prognosis["model_version"],
            "life": prognosis["life"], "rul_p50_s": (prognosis.get("rul_s") or {}).get("p50"),
            "prognosis": prognosis, "created_at": now}


def estimate_columns(*, estimate: ValveEstimate, prognosis: dict[str, Any], rate: UsageRate) -> dict[str, Any]:
    """The valve columns that follow from a new estimate and its prognosis (``valves_repo.save_states``)."""
    return {"estimate": estimate.to_dict(), "samples": int(estimate.samples),
            "usage_time_s": float(estimate.usage_time_s), "prognosis": prognosis,
            "model_version": prognosis["model_version"], "usage_rate": rate.to_dict(),
            "usage_rate_high": prognosis["usage_rate"]["high"], **summary_columns(prognosis)}


def _reject(batch: ParsedBatch, item: tuple) -> None:
    """Re-run one batch alone to raise its filter error as InvalidInput naming the batch."""
    try:
        ingest(*item)
    except PrognosticsError as exc:
        raise InvalidInput(f"telemetry rejected by the filter: {exc}", loc=batch.loc) from exc


def _filter_samples(batch: ParsedBatch) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(t, command, position) of the samples the filter sees: loop-fault samples left out."""
    mask = batch.in_loop_band
    if mask is None:
        return batch.t_s, batch.command_ma, batch.position_deg
    return batch.t_s[mask], batch.command_ma[mask], batch.position_deg[mask]


def _filter_and_predict(valves: dict[str, _Valve], executor: Executor | None) -> None:
    """Round k takes the k-th new batch of every valve, so the filter loops and RUL draws of
    different valves run side by side on the executor's threads. A batch whose every sample is
    a loop fault leaves the estimate as it was; each batch is then classified (NE 107)."""
    chains = [v for v in valves.values() if v.new]
    current = {id(v): v.estimate or model_objects.first_estimate(v.params, v.tuning) for v in chains}
    for k in range(max((len(v.new) for v in chains), default=0)):
        round_valves = [v for v in chains if len(v.new) > k]
        arrays = {id(v): _filter_samples(v.new[k]) for v in round_valves}
        feeding = [v for v in round_valves if arrays[id(v)][0].size]
        items = [(v.params, v.tuning, v.fit, current[id(v)], *arrays[id(v)]) for v in feeding]
        try:
            # the body parser found every array finite and t strictly increasing
            # (app/services/telemetry_body.py); the loop-fault mask keeps both
            done = ingest_and_predict_many(items, executor=executor, checked=True)
        except PrognosticsError:
            for v, (params, tuning, _, *rest) in zip(feeding, items):
                _reject(v.new[k], (params, tuning, *rest))
            raise
        predicted = {id(v): d for v, d in zip(feeding, done)}
        for v in round_valves:
            batch = v.new[k]
            estimate, document = (v.computed[-1][:2] if v.computed else (v.estimate, v.prognosis))
            if id(v) in predicted:
                result, prognosis = predicted[id(v)]
                usage_before_s = float(current[id(v)].usage_time_s)
                estimate = current[id(v)] = result.estimate
                v.rate, document = prognosis_record(
                    valve_id=v.row.valve_id, life=v.row.life, model_version=v.model_version,
                    estimate_model_version=_estimate_model_version(v), surrogate_version=v.surrogate_version,
                    tuning=v.tuning, rate=v.rate, usage_before_s=usage_before_s, estimate=result.estimate,
                    prognosis=prognosis, t0=float(batch.t_s[0]), t1=float(batch.t_s[-1]))
            check = check_travel(v.travel, *arrays[id(v)], v.params.deadband, v.rules)
            v.travel = check.state
            status = classify(Observation(document, check, batch.loop_faults), v.rules)
            if document is not None:
                document = {**document, "ne107": status.as_dict()}
            v.computed.append((estimate, document, status))


def _rows(plan: Plan, valves: dict[str, _Valve], now: datetime) -> tuple[list, list, list]:
    """(results, batch rows, snapshot rows) in request order; each valve ends at its last batch."""
    results: list[dict[str, Any]] = []
    batch_rows: list[dict[str, Any]] = []
    snapshot_rows: list[dict[str, Any]] = []
    position = {vid: 0 for vid in valves}
    for b, duplicate in plan:
        v = valves[b.valve_id]
        if duplicate:
            results.append({"valve_id": b.valve_id, "batch_id": b.batch_id, "accepted": 0,
                            "duplicate": True, "prognosis": v.prognosis})
            continue
        estimate, prognosis, v.ne107 = v.computed[position[b.valve_id]]
        position[b.valve_id] += 1
        v.estimate, v.last_t, v.prognosis = estimate, float(b.t_s[-1]), prognosis
        batch_rows.append({
            "valve_id": b.valve_id, "batch_id": b.batch_id, "t0": float(b.t_s[0]),
            "t1": float(b.t_s[-1]), "n": b.n, "t_s": pack(b.t_s), "command_ma": pack(b.command_ma),
            "position_deg": pack(b.position_deg), "model_version": v.model_version, "received_at": now,
        })
        if estimate is not None and prognosis is not None:
            snapshot_rows.append(snapshot_row(valve_id=b.valve_id, estimate=estimate, prognosis=prognosis, now=now))
        results.append({"valve_id": b.valve_id, "batch_id": b.batch_id, "accepted": b.n,
                        "duplicate": False, "prognosis": prognosis})
    return results, batch_rows, snapshot_rows


def _valve_state_rows(valves: dict[str, _Valve], now: datetime) -> list[list[dict[str, Any]]]:
    """The valves' new state, in groups of rows with the same columns (one UPDATE each): those
    with an estimate, and those whose every sample so far was a loop fault."""
    with_estimate, without = [], []
    # one datetime per stale limit, shared by the rows (its conversion for the driver is then
    # made once per statement, not once per valve)
    stale_at: dict[float, datetime] = {}
    for vid, v in valves.items():
        if not v.new:
            continue
        limit_s = v.rules.stale_after_s
        if limit_s not in stale_at:
            stale_at[limit_s] = now + timedelta(seconds=limit_s)
        row = {"valve_id": vid, "last_t": v.last_t, "batches": v.row.batches + len(v.new), "updated_at": now,
               "ne107": v.ne107.as_dict(), "ne107_rank": v.ne107.rank, "received_at": now,
               "ne107_stale_at": stale_at[limit_s], "travel": v.travel.as_dict(),
               "alarm_conditions": v.alarm_conditions, "stale_alarmed": False}
        if v.estimate is None or v.prognosis is None:
            without.append(row)
            continue
        with_estimate.append({**row, **estimate_columns(estimate=v.estimate, prognosis=v.prognosis, rate=v.rate)})
    return [rows for rows in (with_estimate, without) if rows]


def _follow_alarms(session: Session, valves: dict[str, _Valve], now: datetime) -> None:
    """Raise and clear each valve's alarms along the NE 107 statuses of its new batches (a new
    batch also ends stale telemetry); no query while no condition comes or goes."""
    for vid, v in valves.items():
        if v.new:
            v.alarm_conditions = alarms_service.follow_conditions(
                session, valve_id=vid, life=v.row.life, site=v.row.site, active=v.row.alarm_conditions or [],
                statuses=[status for _, _, status in v.computed], at=now)


def ingest_batches(db: Database, batches: list[ParsedBatch], *, valve_loc: Loc | None = None,
                   executor: Executor | None = None) -> list[dict[str, Any]]:
    """Apply ``batches`` (in request order) -> one result per batch:
    ``{"valve_id", "batch_id", "accepted", "duplicate", "prognosis"}``.

    ``valve_loc`` names where the valve id came from for a 404 (the path, for the single-valve
    endpoint); by default it is the batch's own ``valve_id`` field. ``executor`` runs the
    filter and prediction of different valves in parallel (serial when None).
    """
    with db.write() as session:
        valves = _lock_valves(session, batches, valve_loc)
        plan = _plan(session, batches, valves)
        _attach_models(session, valves)
        started = time.perf_counter()
        _filter_and_predict(valves, executor)
        observe_filter(time.perf_counter() - started, sum(b.n for v in valves.values() for b in v.new))
        now = utcnow()
        results, batch_rows, snapshot_rows = _rows(plan, valves, now)
        _follow_alarms(session, valves, now)
        telemetry_repo.insert_batches(session, batch_rows)
        telemetry_repo.insert_snapshots(session, snapshot_rows)
        for rows in _valve_state_rows(valves, now):
            valves_repo.save_states(session, rows)
        publish_prognoses(session, results, {vid: v.row for vid, v in valves.items()})  # delivered on commit
        return results
