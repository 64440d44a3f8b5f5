"""Telemetry ingestion: lock the valve rows -> ``prognostics.ingest`` -> ``predict`` -> store the
packed batch, the new estimate and a prognosis snapshot, all in one transaction.

Batches arrive validated (app/services/telemetry_body.py). Checks that need the database happen here,
before anything is written: the valve exists, the batch is not a repeat (same batch_id: reported
as a duplicate, counted once), and it starts after the valve's last accepted sample (else
StaleBatch, 409). Any failure rolls the whole request back, so a fleet request is atomic.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from prognostics import PrognosticsError, ValveEstimate, ingest, ingest_and_predict_many, initial_estimate

from app.db.engine import Database
from app.errors import InvalidInput, NotFound, StaleBatch
from app.events import publish_prognoses
from app.models.types import utcnow
from app.repositories import telemetry as telemetry_repo
from app.repositories import valve_models as models_repo
from app.repositories import valves as valves_repo
from app.services.telemetry_body import ParsedBatch
from app.services import model_objects
from app.services.prognosis_summary import summary_columns


@dataclass
class _ValveState:
    valve: Any  # the locked row (valves_repo.lock_states)
    estimate: ValveEstimate | None
    last_t: float | None
    prognosis: dict[str, Any] | None
    changed: bool = False


def pack(array: np.ndarray) -> bytes:
    """float64 little-endian bytes, the storage form of a sample column."""
    return np.ascontiguousarray(array, dtype="<f8").tobytes()


def unpack(blob: bytes) -> np.ndarray:
    return np.frombuffer(blob, dtype="<f8")


def _ingest_one(batch: ParsedBatch, item: tuple):
    try:
        return ingest(*item)
    except PrognosticsError as exc:
        raise InvalidInput(f"telemetry rejected by the filter: {exc}", loc=batch.loc) from exc


def ingest_batches(db: Database, batches: list[ParsedBatch], *,
                   valve_loc: tuple[str | int, ...] | None = None) -> list[dict[str, Any]]:
    """Apply ``batches`` (in request order) -> one result per batch:
    ``{"valve_id", "batch_id", "accepted", "duplicate", "prognosis"}``.

    ``valve_loc`` names where the valve id came from for a 404 (the path, for the single-valve
    endpoint); by default it is the batch's own ``valve_id`` field.
    """
    with db.write() as session:
        valves = valves_repo.lock_states(session, (b.valve_id for b in batches))
        for b in batches:
            if b.valve_id not in valves:
                raise NotFound(f"valve {b.valve_id!r} is not registered; PUT /valves/{b.valve_id} first",
                               loc=valve_loc or (*b.loc, "valve_id"))
        models, serving = models_repo.physics_with_serving(session, (v.model_id for v in valves.values()))
        fit_by_model = {mid: model_objects.surrogate_by_id(sid, lambda i: models_repo.surrogate_fit(session, i))
                        for mid, (sid, _) in serving.items()}
        seen = telemetry_repo.existing_batch_ids(
            session, ((b.valve_id, b.batch_id) for b in batches if b.batch_id is not None))
        states = {
            vid: _ValveState(valve=v, last_t=v.last_t, prognosis=v.prognosis,
                             estimate=ValveEstimate.from_dict(v.estimate) if v.estimate else None)
            for vid, v in valves.items()
        }
        now = utcnow()
        # 1. decide, in request order, what each batch is: a duplicate or the next batch of its
        #    valve (a stale one rejects the request before any work is done)
        plan: list[tuple[ParsedBatch, bool]] = []
        last_t = {vid: st.last_t for vid, st in states.items()}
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
            plan.append((b, False))
        # 2. filter and predict: round k takes the k-th new batch of every valve, so the
        #    filter loops and RUL draws of different valves run side by side on all cores
        chains: dict[str, list[ParsedBatch]] = {}
        for b, duplicate in plan:
            if not duplicate:
                chains.setdefault(b.valve_id, []).append(b)
        physics, fits, surrogate_versions, current = {}, {}, {}, {}
        for vid in chains:
            model = models[states[vid].valve.model_id]
            physics[vid] = model_objects.physics(model.model_id, model.version, model.params, model.tuning)
            fits[vid] = fit_by_model.get(model.model_id)
            surrogate_versions[vid] = serving[model.model_id][1] if fits[vid] is not None else None
            current[vid] = states[vid].estimate or initial_estimate(*physics[vid])
        computed: dict[str, list[tuple[ValveEstimate, dict[str, Any]]]] = {vid: [] for vid in chains}
        for k in range(max((len(c) for c in chains.values()), default=0)):
            round_batches = [c[k] for c in chains.values() if len(c) > k]
            items = [(*physics[b.valve_id], fits[b.valve_id], current[b.valve_id], b.t_s, b.command_ma,
                      b.position_deg) for b in round_batches]
            try:
                done = ingest_and_predict_many(items)
            except PrognosticsError:
                for b, (params, tuning, _, *rest) in zip(round_batches, items):
                    _ingest_one(b, (params, tuning, *rest))  # raises, naming the batch
                raise
            for b, (result, prognosis) in zip(round_batches, done):
                vid = b.valve_id
                current[vid] = result.estimate
                computed[vid].append((result.estimate, {
                    "valve_id": vid, "model_version": models[states[vid].valve.model_id].version,
                    "surrogate_version": surrogate_versions[vid],
                    **prognosis.as_dict(),  # JSON-ready
                }))
        # 3. rows and results in request order
        results: list[dict[str, Any]] = []
        batch_rows: list[dict[str, Any]] = []
        snapshot_rows: list[dict[str, Any]] = []
        position = {vid: 0 for vid in chains}
        for b, duplicate in plan:
            state = states[b.valve_id]
            if duplicate:
                results.append({"valve_id": b.valve_id, "batch_id": b.batch_id, "accepted": 0,
                                "duplicate": True, "prognosis": state.prognosis})
                continue
            estimate, prognosis = computed[b.valve_id][position[b.valve_id]]
            position[b.valve_id] += 1
            model_version = prognosis["model_version"]
            state.estimate, state.last_t, state.prognosis = estimate, float(b.t_s[-1]), prognosis
            state.changed = True
            batch_rows.append({
                "valve_id": b.valve_id, "batch_id": b.batch_id, "t0": float(b.t_s[0]),
                "t1": float(b.t_s[-1]), "n": b.n, "t_s": pack(b.t_s), "command_ma": pack(b.command_ma),
                "position_deg": pack(b.position_deg), "model_version": model_version, "received_at": now,
            })
            snapshot_rows.append({
                "valve_id": b.valve_id, "last_t": float(b.t_s[-1]),
                "usage_time_s": float(estimate.usage_time_s),
                "samples": int(estimate.samples), "model_version": model_version,
                "rul_p50_s": (prognosis.get("rul_s") or {}).get("p50"), "prognosis": prognosis,
                "created_at": now,
            })
            results.append({"valve_id": b.valve_id, "batch_id": b.batch_id, "accepted": b.n,
                            "duplicate": False, "prognosis": prognosis})

        telemetry_repo.insert_batches(session, batch_rows)
        telemetry_repo.insert_snapshots(session, snapshot_rows)
        valves_repo.save_states(session, [
            {"valve_id": vid, "estimate": st.estimate.to_dict(), "samples": int(st.estimate.samples),
             "usage_time_s": float(st.estimate.usage_time_s), "last_t": st.last_t, "prognosis": st.prognosis,
             "model_version": st.prognosis["model_version"], "batches": st.valve.batches + len(chains[vid]),
             "updated_at": now, **summary_columns(st.prognosis)}
            for vid, st in states.items() if st.changed
        ])
        publish_prognoses(session, results, valves)  # live dashboards; delivered on commit
        return results
