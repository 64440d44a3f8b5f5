"""Telemetry ingestion: lock the valve rows -> ``prognostics`` ingest and predict -> store the
packed batch, the new estimate and a prognosis snapshot, all in one transaction.

Batches arrive validated (app/services/telemetry_body.py). Checks that need the database happen
here, before anything is written: the valve exists, the batch is not a repeat (same batch_id:
reported as a duplicate, counted once), and it starts after the valve's last accepted sample
(else StaleBatch, 409). Any failure rolls the whole request back, so a fleet request is atomic.
"""

from __future__ import annotations

from concurrent.futures import Executor
from dataclasses import dataclass, field
from datetime import datetime
from typing import Any

from prognostics import (
    FilterTuning, PrognosticsError, SurrogateFit, ValveEstimate, ValveParams, ingest, ingest_and_predict_many,
    initial_estimate,
)
from sqlalchemy.orm import Session

from app.db.engine import Database
from app.errors import InvalidInput, Loc, NotFound, StaleBatch
from app.events import publish_prognoses
from app.models.types import utcnow
from app.repositories import telemetry as telemetry_repo
from app.repositories import valve_models as models_repo
from app.repositories import valves as valves_repo
from app.repositories.samples import pack
from app.schemas.prognosis import prognosis_document
from app.services import model_objects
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
    computed: list[tuple[ValveEstimate, dict[str, Any]]] = field(default_factory=list)
    rate: UsageRate | None = None  # this life's usage-rate statistics, advanced batch by batch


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
                        rate=UsageRate.from_dict(row.usage_rate))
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


def _reject(batch: ParsedBatch, item: tuple) -> None:
    """Re-run one batch alone to raise its filter error as InvalidInput naming the batch."""
    try:
        ingest(*item)
    except PrognosticsError as exc:
        raise InvalidInput(f"telemetry rejected by the filter: {exc}", loc=batch.loc) from exc


def _filter_and_predict(valves: dict[str, _Valve], executor: Executor | None) -> None:
    """Round k takes the k-th new batch of every valve, so the filter loops and RUL draws of
    different valves run side by side on the executor's threads."""
    chains = [v for v in valves.values() if v.new]
    current = {id(v): v.estimate or initial_estimate(v.params, v.tuning) for v in chains}
    for k in range(max((len(v.new) for v in chains), default=0)):
        round_valves = [v for v in chains if len(v.new) > k]
        items = [(v.params, v.tuning, v.fit, current[id(v)], v.new[k].t_s, v.new[k].command_ma,
                  v.new[k].position_deg) for v in round_valves]
        try:
            done = ingest_and_predict_many(items, executor=executor)
        except PrognosticsError:
            for v, (params, tuning, _, *rest) in zip(round_valves, items):
                _reject(v.new[k], (params, tuning, *rest))
            raise
        for v, (result, prognosis) in zip(round_valves, done):
            usage_before_s = float(current[id(v)].usage_time_s)
            current[id(v)] = result.estimate
            batch = v.new[k]
            document = prognosis_document(prognosis, rul_cap_s=v.tuning.rul_cap_s)
            usage_s, last_t = float(result.estimate.usage_time_s), float(batch.t_s[-1])
            v.rate = (v.rate or UsageRate.start(float(batch.t_s[0]), usage_before_s)).advance(last_t, usage_s)
            v.computed.append((result.estimate, {
                "valve_id": v.row.valve_id, "model_version": v.model_version,
                "surrogate_version": v.surrogate_version, "life": v.row.life, **document,
                **calendar_projection(v.rate, last_t=last_t, usage_s=usage_s, rul_s=document["rul_s"]),
            }))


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
        estimate, prognosis = v.computed[position[b.valve_id]]
        position[b.valve_id] += 1
        v.estimate, v.last_t, v.prognosis = estimate, float(b.t_s[-1]), prognosis
        batch_rows.append({
            "valve_id": b.valve_id, "batch_id": b.batch_id, "t0": float(b.t_s[0]),
            "t1": float(b.t_s[-1]), "n": b.n, "t_s": pack(b.t_s), "command_ma": pack(b.command_ma),
            "position_deg": pack(b.position_deg), "model_version": v.model_version, "received_at": now,
        })
        snapshot_rows.append({
            "valve_id": b.valve_id, "last_t": float(b.t_s[-1]),
            "usage_time_s": float(estimate.usage_time_s),
            "samples": int(estimate.samples), "model_version": v.model_version, "life": v.row.life,
            "rul_p50_s": (prognosis.get("rul_s") or {}).get("p50"), "prognosis": prognosis,
            "created_at": now,
        })
        results.append({"valve_id": b.valve_id, "batch_id": b.batch_id, "accepted": b.n,
                        "duplicate": False, "prognosis": prognosis})
    return results, batch_rows, snapshot_rows


def _valve_state_rows(valves: dict[str, _Valve], now: datetime) -> list[dict[str, Any]]:
    return [
        {"valve_id": vid, "estimate": v.estimate.to_dict(), "samples": int(v.estimate.samples),
         "usage_time_s": float(v.estimate.usage_time_s), "last_t": v.last_t, "prognosis": v.prognosis,
         "model_version": v.prognosis["model_version"], "batches": v.row.batches + len(v.new),
         "usage_rate": v.rate.to_dict(), "usage_rate_high": v.prognosis["usage_rate"]["high"],
         "updated_at": now, **summary_columns(v.prognosis)}
        for vid, v in valves.items() if v.new
    ]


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
        _filter_and_predict(valves, executor)
        now = utcnow()
        results, batch_rows, snapshot_rows = _rows(plan, valves, now)
        telemetry_repo.insert_batches(session, batch_rows)
        telemetry_repo.insert_snapshots(session, snapshot_rows)
        valves_repo.save_states(session, _valve_state_rows(valves, now))
        publish_prognoses(session, results, {vid: v.row for vid, v in valves.items()})  # delivered on commit
        return results
