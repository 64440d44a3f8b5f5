"""Concurrent batches for one valve are serialized: no lost updates, no interleaving, and a
batch_id raced by several clients is stored once."""

from __future__ import annotations

import threading

from prognostics import FilterTuning, ValveParams, ingest, initial_estimate

from app.repositories import valves as valves_repo
from tests.app.conftest import API
from tests.app.stored import batches_of


def _race(client, bodies, path=f"{API}/valves/v1/telemetry"):
    barrier = threading.Barrier(len(bodies))
    responses = [None] * len(bodies)

    def post(i):
        barrier.wait()
        responses[i] = client.post(path, json=bodies[i])

    threads = [threading.Thread(target=post, args=(i,)) for i in range(len(bodies))]
    for t in threads:
        t.start()
    for t in threads:
        t.join(120)
    return responses


def test_concurrent_batches_are_serialized(registered, db, samples):
    parts = samples.slice(0, 1600).batches(200)
    responses = _race(registered, [p.body(batch_id=f"b{i}") for i, p in enumerate(parts)])
    codes = [r.status_code for r in responses]
    assert set(codes) <= {200, 409}, codes
    accepted = [i for i, c in enumerate(codes) if c == 200]
    assert accepted
    with db.read() as session:
        stored = [(r.batch_id, r.t0, r.t1) for r in batches_of(session, "v1")]
        valve = valves_repo.get(session, "v1")
        samples_count, batches_count, estimate = valve.samples, valve.batches, valve.estimate
    # every accepted batch is stored once, in time order, and the counters saw every one of them
    assert sorted(b for b, _, _ in stored) == sorted(f"b{i}" for i in accepted)
    assert all(a[2] < b[1] for a, b in zip(stored, stored[1:], strict=False))
    assert samples_count == 200 * len(accepted) and batches_count == len(accepted)
    # and the filter state is the sequential result of exactly those batches
    params, tuning = ValveParams(), FilterTuning()
    est = initial_estimate(params, tuning)
    for i in sorted(accepted):
        p = parts[i]
        est = ingest(params, tuning, est, p.t, p.command_ma, p.position_deg).estimate
    assert estimate["samples"] == est.samples
    assert estimate["filter"] == est.to_dict()["filter"]


def test_raced_batch_id_is_stored_once(registered, db, samples):
    body = samples.slice(0, 300).body(batch_id="same")
    responses = _race(registered, [body] * 5)
    assert [r.status_code for r in responses] == [200] * 5
    assert sorted(r.json()["duplicate"] for r in responses) == [False, True, True, True, True]
    with db.read() as session:
        assert len(batches_of(session, "v1")) == 1
        assert valves_repo.get(session, "v1").samples == 300


def test_concurrent_fleet_requests_do_not_deadlock(registered, samples):
    registered.put(f"{API}/valves/v2", json={"model_id": "m1"})
    parts = samples.slice(0, 800).batches(200)
    # opposite valve orders in the two requests: row locks are taken in id order
    a = {"batches": [{"valve_id": "v1", **parts[0].body()}, {"valve_id": "v2", **parts[0].body()}]}
    b = {"batches": [{"valve_id": "v2", **parts[1].body()}, {"valve_id": "v1", **parts[1].body()}]}
    responses = _race(registered, [a, b], path=f"{API}/telemetry")
    assert {r.status_code for r in responses} <= {200, 409}
    assert 200 in {r.status_code for r in responses}
