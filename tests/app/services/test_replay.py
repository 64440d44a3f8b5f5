"""Re-estimation after a model change: a valve streamed under version 1 and replayed under
version 2 ends exactly where a valve streamed from scratch under version 2 does, after a crash
mid-way too, with live batches arriving during the replay, within its current life only; pruned
raw telemetry is refused with the reason."""

from __future__ import annotations

from datetime import timedelta

import pytest

from app.models.types import utcnow
from app.services.replay import ReplayPolicy, run_next
from app.worker import run_once
from tests.app.conftest import API, Samples, model_body

CHUNK = ReplayPolicy(chunk_batches=4)
BATCH = 100  # samples per batch: the 300 s fixture is 31 batches


def _stream(client, valve_id, batches, *, model_id="m1"):
    if client.get(f"{API}/valves/{valve_id}").status_code == 404:
        assert client.put(f"{API}/valves/{valve_id}", json={"model_id": model_id}).status_code == 201
    for b in batches:
        r = client.post(f"{API}/valves/{valve_id}/telemetry", json=b.body())
        assert r.status_code == 200, r.text


def _change_model(client, db):
    """Version 2 (nominal friction 1.0 -> 1.1), its surrogate fitted: replays of the model's valves
    are queued."""
    r = client.put(f"{API}/models/m1", json=model_body(friction=1.1))
    assert r.status_code == 200 and r.json()["version"] == 2
    assert run_once(db) is not None


def _state(db, valve_id):
    """(estimate, usage-rate statistics, prognosis without valve_id and replay) of a valve."""
    from app.repositories import valves as valves_repo

    with db.read() as session:
        v = valves_repo.get(session, valve_id)
        prognosis = {k: x for k, x in (v.prognosis or {}).items() if k != "valve_id"}
        return v.estimate, v.usage_rate, prognosis, (v.samples, v.batches, v.last_t, v.travel, v.ne107, v.ne107_rank,
                                                   v.alarm_conditions)


def _assert_same(db, replayed, fresh):
    a, b = _state(db, replayed), _state(db, fresh)
    assert a[0] == b[0]  # the filter state, bit for bit
    assert a[1] == b[1]
    assert a[2] == b[2]
    assert a[3] == b[3]


def test_replayed_valve_equals_one_streamed_under_the_new_version(registered, db, samples):
    batches = samples.batches(BATCH)
    _stream(registered, "v1", batches)
    before = registered.get(f"{API}/valves/v1/prognosis").json()
    assert (before["model_version"], before["estimate_model_version"], before["replay"]) == (1, 1, None)
    _change_model(registered, db)
    queued = registered.get(f"{API}/valves/v1/prognosis").json()["replay"]
    assert (queued["state"], queued["model_version"], queued["reason"]) == ("queued", 2, "model_change")
    _stream(registered, "fresh", batches)
    assert _state(db, "v1")[0] != _state(db, "fresh")[0]  # what the replay has to correct
    assert run_next(db, worker_id="w", policy=CHUNK) is not None
    assert run_next(db, worker_id="w", policy=CHUNK) is None  # nothing else queued
    _assert_same(db, "v1", "fresh")
    after = registered.get(f"{API}/valves/v1/prognosis").json()
    assert (after["model_version"], after["estimate_model_version"]) == (2, 2)
    assert after["replay"]["state"] == "done" and after["replay"]["progress"] == 1.0
    job = registered.get(f"{API}/valves/v1/replay").json()
    assert (job["batches_done"], job["samples_done"], job["attempts"]) == (len(batches), samples.t.size, 1)
    # the old snapshots stay as predicted; the swap adds one under version 2
    history = registered.get(f"{API}/valves/v1/history").json()["items"]
    assert [s["model_version"] for s in history] == [1] * len(batches) + [2]


def test_a_replay_killed_mid_way_resumes_and_ends_the_same(registered, db, samples):
    batches = samples.batches(BATCH)
    _stream(registered, "v1", batches)
    _change_model(registered, db)
    job_id = run_next(db, worker_id="dead", policy=CHUNK, max_chunks=3)  # the worker "dies" here
    job = registered.get(f"{API}/valves/v1/replay").json()
    assert (job["state"], job["batches_done"], job["batches_total"]) == ("running", 12, len(batches))
    # its lease still holds: another worker leaves it alone
    assert run_next(db, worker_id="other", policy=CHUNK) is None
    # once the lease ran out, another worker resumes from the checkpoint
    assert run_next(db, worker_id="other", policy=ReplayPolicy(chunk_batches=4, lease_s=0.0)) == job_id
    _stream(registered, "fresh", batches)
    _assert_same(db, "v1", "fresh")
    job = registered.get(f"{API}/valves/v1/replay").json()
    assert (job["state"], job["attempts"], job["batches_done"]) == ("done", 2, len(batches))


def test_batches_arriving_during_the_replay_are_counted_once(registered, db, samples):
    batches = samples.batches(BATCH)
    _stream(registered, "v1", batches[:20])
    _change_model(registered, db)
    run_next(db, worker_id="w", policy=CHUNK, max_chunks=2)
    _stream(registered, "v1", batches[20:])  # filtered on the old estimate meanwhile
    assert registered.get(f"{API}/valves/v1/prognosis").json()["estimate_model_version"] == 1
    run_next(db, worker_id="w2", policy=ReplayPolicy(chunk_batches=4, lease_s=0.0))
    _stream(registered, "fresh", batches)
    _assert_same(db, "v1", "fresh")
    assert _state(db, "v1")[3][0] == samples.t.size
    # and a batch after the swap goes on from the replayed estimate
    tail = samples.slice(0, 50)
    later = Samples(tail.t + 400.0, tail.command_ma, tail.position_deg)
    _stream(registered, "v1", [later])
    _stream(registered, "fresh", [later])
    _assert_same(db, "v1", "fresh")


@pytest.mark.parametrize("arriving", [1, 5])
def test_batches_arriving_just_before_the_swap_are_replayed_under_the_lock(registered, db, samples, monkeypatch,
                                                                          arriving):
    """Live batches stored between the replay's last chunk and its swap: a few are replayed in the
    swap's transaction, more than a chunk send the replay back for another chunk first."""
    import app.services.replay as replay

    batches = samples.batches(BATCH)
    _stream(registered, "v1", batches[:-arriving])
    _change_model(registered, db)
    chunk = replay._chunk
    sent = []

    def chunk_then_live_batches(*args, **kwargs):
        step = chunk(*args, **kwargs)
        if step is True and not sent:
            sent.append(True)
            _stream(registered, "v1", batches[-arriving:])
        return step

    monkeypatch.setattr(replay, "_chunk", chunk_then_live_batches)
    run_next(db, worker_id="w", policy=CHUNK)
    assert sent
    _stream(registered, "fresh", batches)
    _assert_same(db, "v1", "fresh")
    assert registered.get(f"{API}/valves/v1/replay").json()["batches_done"] == len(batches)


def test_loop_fault_samples_stay_out_of_the_replay_as_out_of_ingestion(registered, db, samples):
    """NE 43: commands outside the loop band never reach the filter; a batch of nothing else
    leaves the estimate as it was, in the replay as in ingestion."""
    command = samples.command_ma.copy()
    command[250:260] = 2.0  # part of batch 2
    command[500:600] = 22.0  # all of batch 5
    command[-100:] = 2.5  # the last batch: nothing of it reaches the filter
    faulty = Samples(samples.t, command, samples.position_deg)
    batches = faulty.batches(BATCH)
    _stream(registered, "v1", batches)
    _change_model(registered, db)
    run_next(db, worker_id="w", policy=CHUNK)
    _stream(registered, "fresh", batches)
    _assert_same(db, "v1", "fresh")
    assert _state(db, "v1")[3][0] == samples.t.size - 10 - 100 - 100


def test_a_life_started_from_a_given_prior_is_replayed_from_it(registered, db, samples):
    batches = samples.batches(BATCH)
    _stream(registered, "v1", batches[:10])
    _stream(registered, "fresh", batches[:10])
    event = {"kind": "repaired", "t": float(batches[9].t[-1]) + 0.05, "start": {"friction": 1.3, "wear_rate": 1e-4}}
    for valve_id in ("v1", "fresh"):
        assert registered.post(f"{API}/valves/{valve_id}/events", json=event).status_code == 201
    _stream(registered, "v1", batches[10:])
    _change_model(registered, db)
    run_next(db, worker_id="w", policy=CHUNK)
    _stream(registered, "fresh", batches[10:])
    _assert_same(db, "v1", "fresh")


def test_replay_re_estimates_the_current_life_only(registered, db, samples):
    batches = samples.batches(BATCH)
    _stream(registered, "v1", batches[:10])
    t_event = float(batches[9].t[-1]) + 0.05
    assert registered.post(f"{API}/valves/v1/events", json={"kind": "replaced", "t": t_event}).status_code == 201
    _stream(registered, "v1", batches[10:])
    _change_model(registered, db)
    run_next(db, worker_id="w", policy=CHUNK)
    _stream(registered, "fresh", batches[10:])
    replayed, fresh = _state(db, "v1"), _state(db, "fresh")
    assert replayed[0] == fresh[0] and replayed[1] == fresh[1]
    assert replayed[2] == {**fresh[2], "life": 2}
    assert registered.get(f"{API}/valves/v1/replay").json()["batches_done"] == len(batches) - 10


def test_a_new_life_supersedes_a_running_replay(registered, db, samples):
    batches = samples.batches(BATCH)
    _stream(registered, "v1", batches[:20])
    _change_model(registered, db)
    run_next(db, worker_id="w", policy=CHUNK, max_chunks=1)
    estimate_before = _state(db, "v1")[0]
    t_event = float(batches[19].t[-1]) + 0.05
    assert registered.post(f"{API}/valves/v1/events", json={"kind": "repaired", "t": t_event}).status_code == 201
    # nothing left to resume
    assert run_next(db, worker_id="w2", policy=ReplayPolicy(chunk_batches=4, lease_s=0.0)) is None
    job = registered.get(f"{API}/valves/v1/replay").json()
    assert job["state"] == "superseded" and "life 2" in job["message"]
    assert estimate_before is not None and _state(db, "v1")[3][0] == 0  # the new life is untouched


def test_pruned_raw_telemetry_is_refused_with_the_reason(registered, db, samples):
    from app.services.retention import RetentionPolicy, prune

    batches = samples.batches(BATCH)
    _stream(registered, "v1", batches)
    report = prune(db, policy=RetentionPolicy(days=1), now=utcnow() + timedelta(days=2))
    assert report.batches > 0
    r = registered.post(f"{API}/valves/v1/replay")
    assert r.status_code == 409
    body = r.json()
    assert body["type"] == "telemetry_pruned" and "the raw samples of life 1 from its start at t = " in body["detail"]
    # the automatic replay after a model change is refused the same way, visibly
    _change_model(registered, db)
    run_next(db, worker_id="w", policy=CHUNK)
    status = registered.get(f"{API}/valves/v1/prognosis").json()["replay"]
    assert status["state"] == "refused" and "pruned by raw telemetry retention" in status["message"]
    assert registered.get(f"{API}/valves/v1/prognosis").json()["estimate_model_version"] == 1


def test_retention_keeps_the_batches_an_active_replay_has_not_read(registered, db, samples):
    from app.services.retention import RetentionPolicy, prune

    batches = samples.batches(BATCH)
    _stream(registered, "v1", batches)
    _change_model(registered, db)
    run_next(db, worker_id="w", policy=CHUNK, max_chunks=2)  # 8 batches read
    report = prune(db, policy=RetentionPolicy(days=1), now=utcnow() + timedelta(days=2))
    assert report.batches <= 8
    run_next(db, worker_id="w2", policy=ReplayPolicy(chunk_batches=4, lease_s=0.0))
    assert registered.get(f"{API}/valves/v1/replay").json()["state"] == "done"
    _stream(registered, "fresh", batches)
    assert _state(db, "v1")[0] == _state(db, "fresh")[0]


@pytest.mark.parametrize("status_path", ["replay", "prognosis"])
def test_replay_on_request(registered, db, samples, status_path):
    assert registered.post(f"{API}/valves/nope/replay").status_code == 404
    r = registered.post(f"{API}/valves/v1/replay")
    assert r.status_code == 409 and r.json()["type"] == "no_telemetry"
    assert registered.get(f"{API}/valves/v1/replay").status_code == 404
    _stream(registered, "v1", samples.batches(BATCH)[:6])
    r = registered.post(f"{API}/valves/v1/replay")
    assert r.status_code == 202
    job = r.json()
    assert (job["state"], job["reason"], job["model_version"], job["life"]) == ("queued", "request", 1, 1)
    again = registered.post(f"{API}/valves/v1/replay")  # a retry: the same job
    assert again.status_code == 202 and again.json()["id"] == job["id"]
    estimate = _state(db, "v1")[0]
    run_next(db, worker_id="w", policy=CHUNK)
    body = registered.get(f"{API}/valves/v1/{status_path}").json()
    state = body["state"] if status_path == "replay" else body["replay"]["state"]
    assert state == "done"
    assert _state(db, "v1")[0] == estimate  # the same version: the same estimate


def test_a_tuning_change_queues_replays_at_once(registered, db, samples):
    _stream(registered, "v1", samples.batches(BATCH)[:3])
    r = registered.put(f"{API}/models/m1", json={**model_body(), "tuning": {"gap_s": 3.0}})
    assert r.status_code == 200 and r.json()["surrogate"]["status"] == "ready"
    job = registered.get(f"{API}/valves/v1/replay").json()
    assert (job["state"], job["model_version"], job["reason"]) == ("queued", 2, "model_change")


def test_the_worker_loop_runs_queued_replays(registered, db, samples):
    import threading

    from app.worker import run_forever

    batches = samples.batches(BATCH)
    _stream(registered, "v1", batches)
    registered.put(f"{API}/models/m1", json=model_body(friction=1.1))
    stop = threading.Event()
    thread = threading.Thread(target=run_forever, kwargs={"db": db, "stop": stop, "poll_s": 0.05, "replay": CHUNK})
    thread.start()
    try:
        for _ in range(400):
            r = registered.get(f"{API}/valves/v1/replay")
            if r.status_code == 200 and r.json()["state"] == "done":
                break
            stop.wait(0.05)
    finally:
        stop.set()
        thread.join(30)
    assert registered.get(f"{API}/valves/v1/replay").json()["state"] == "done"
    _stream(registered, "fresh", batches)
    _assert_same(db, "v1", "fresh")


def test_the_status_a_prognosis_carries_is_that_of_the_lifes_latest_replay(registered, db):
    from app.repositories import replays as replays_repo
    from app.services.replay import status_view

    with db.write() as session:
        for life, status in ((1, "done"), (2, "failed"), (1, "refused"), (2, "queued"), (1, "superseded")):
            row = replays_repo.add(session, valve_id="v1", model_id="m1", model_version=1, life=life,
                                   reason="request")
            row.status, row.batches_total, row.batches_done, row.message = status, 7, 3, f"{status} {life}"
            row.finished_at = utcnow() if status != "queued" else None
    with db.read() as session:
        for life in (1, 2, 3):
            fast = replays_repo.latest_status(session, "v1", life=life)
            entity = replays_repo.latest(session, "v1", life=life)
            assert (fast is None) == (entity is None) == (life == 3)
            if entity is not None:
                assert status_view(fast) == status_view(entity)
                assert status_view(fast)["state"] == ("superseded" if life == 1 else "queued")
