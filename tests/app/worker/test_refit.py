"""The refit worker and its job queue: disjoint claims under concurrency, SKIP LOCKED on
PostgreSQL, failures, abandoned-job leases, and the in-process worker thread."""

from __future__ import annotations

import threading
import time
from datetime import timedelta

from prognostics import ValveModelError, fit_surrogate

from app.models import RefitJob
from app.models.types import utcnow
from app.repositories import jobs as jobs_repo
from app.repositories import valve_models as models_repo
from app.worker import run_once
from tests.app.conftest import API, model_body
from tests.app.stored import jobs_of


def _enqueue(db, count):
    with db.write() as session:
        models_repo.add(session, model_id="m1", params={}, tuning={})
        return [jobs_repo.enqueue(session, model_id="m1", model_version=v).id for v in range(1, count + 1)]


def test_concurrent_claimers_never_share_a_job(db):
    ids = _enqueue(db, 24)
    claimed: list[list[int]] = [[] for _ in range(4)]
    barrier = threading.Barrier(4)

    def claimer(slot):
        barrier.wait()
        while True:
            with db.write() as session:
                job = jobs_repo.claim_next(session, worker_id=f"w{slot}", lease_s=600)
                if job is None:
                    return
                claimed[slot].append(job.id)
                time.sleep(0.002)  # hold the claim open so the others must pass it by

    threads = [threading.Thread(target=claimer, args=(i,)) for i in range(4)]
    for t in threads:
        t.start()
    for t in threads:
        t.join(60)
    flat = [j for c in claimed for j in c]
    assert sorted(flat) == ids  # every job once, none twice
    with db.read() as session:
        assert {j.status for j in jobs_of(session, "m1")} == {"running"}


def test_postgres_skip_locked_lets_a_second_worker_pass(postgres_url):
    from app.db.engine import Database

    db = Database.from_url(postgres_url)
    try:
        first_id, second_id = _enqueue(db, 2)
        holding = threading.Event()
        release = threading.Event()
        got: dict[str, int | None] = {}

        def slow_worker():
            with db.write() as session:
                got["a"] = jobs_repo.claim_next(session, worker_id="a", lease_s=600).id
                holding.set()
                release.wait(10)

        t = threading.Thread(target=slow_worker)
        t.start()
        assert holding.wait(10)
        started = time.monotonic()
        with db.write() as session:  # must not wait for the first transaction's row lock
            got["b"] = jobs_repo.claim_next(session, worker_id="b", lease_s=600).id
        waited = time.monotonic() - started
        release.set()
        t.join(10)
        assert (got["a"], got["b"]) == (first_id, second_id)
        assert waited < 2.0
    finally:
        db.dispose()


def test_abandoned_job_is_reclaimed_after_its_lease(db):
    (job_id,) = _enqueue(db, 1)
    with db.write() as session:
        jobs_repo.claim_next(session, worker_id="dead", lease_s=60)
    with db.write() as session:
        assert jobs_repo.claim_next(session, worker_id="w2", lease_s=60) is None  # lease still held
    with db.write() as session:
        later = utcnow() + timedelta(seconds=61)
        job = jobs_repo.claim_next(session, worker_id="w2", lease_s=60, now=later)
        assert (job.id, job.claimed_by, job.attempts) == (job_id, "w2", 2)


def test_failed_fit_marks_failed_and_old_surrogate_keeps_serving(registered, db, samples):
    client = registered  # version 1 fitted
    client.put(f"{API}/models/m1", json=model_body(friction=1.1))

    def broken(params):
        raise ValveModelError(f"friction grid is degenerate, was {params.friction!r}")

    assert run_once(db, fit=broken) is not None
    model = client.get(f"{API}/models/m1").json()
    assert model["surrogate"]["status"] == "failed"
    assert "degenerate" in model["surrogate"]["message"] and "1.1" in model["surrogate"]["message"]
    assert model["serving_surrogate_version"] == 1
    with db.read() as session:
        statuses = [(j.model_version, j.status) for j in jobs_of(session, "m1")]
    assert statuses == [(1, "done"), (2, "failed")]
    p = client.post(f"{API}/valves/v1/telemetry", json=samples.slice(0, 100).body()).json()["prognosis"]
    assert p["surrogate_version"] == 1


def test_unsuccessful_fit_result_is_failed(client, db):
    client.put(f"{API}/models/m1", json=model_body())

    def inaccurate(params):
        from dataclasses import replace

        return replace(fit_surrogate(params), success=False, message="fit error 0.3 exceeds 2%")

    run_once(db, fit=inaccurate)
    model = client.get(f"{API}/models/m1").json()
    assert model["surrogate"]["status"] == "failed"
    assert model["surrogate"]["message"] == "fit error 0.3 exceeds 2%"
    assert model["serving_surrogate_version"] is None


def test_in_process_worker_thread_fits_new_models(database_url):
    from fastapi.testclient import TestClient

    from app.main import create_app
    from app.settings import Settings

    app = create_app(Settings(database_url=database_url, worker_poll_s=0.05), start_worker=True)
    with TestClient(app) as client:
        client.put(f"{API}/models/m1", json=model_body())
        deadline = time.monotonic() + 60
        while client.get(f"{API}/models/m1").json()["surrogate"]["status"] != "ready":
            assert time.monotonic() < deadline, "the worker thread did not fit the surrogate"
            time.sleep(0.05)


def test_job_rows_have_the_expected_columns():
    assert {"id", "model_id", "model_version", "status", "attempts", "claimed_by", "claimed_at"} <= set(
        RefitJob.__table__.columns.keys())


def test_worker_loop_prunes_raw_telemetry_when_retention_is_set(registered, db):
    from app.services.retention import RetentionPolicy
    from app.worker import run_forever
    from tests.app.known_telemetry import KNOWN_ROLLUPS, M, OLD, post_known
    from tests.app.stored import age_batches, rollups_of

    post_known(registered)
    with db.write() as session:
        age_batches(session, "v1", before_t=M + 150, received_at=utcnow() - OLD)
    stop = threading.Event()
    worker = threading.Thread(target=run_forever, kwargs={
        "db": db, "stop": stop, "poll_s": 0.05, "retention": RetentionPolicy(days=1.0, interval_s=0.05)})
    worker.start()
    try:
        deadline = time.monotonic() + 30
        while True:
            with db.read() as session:
                if rollups_of(session, "v1"):
                    break
            assert time.monotonic() < deadline, "the worker did not prune"
            time.sleep(0.05)
    finally:
        stop.set()
        worker.join(10)
    with db.read() as session:
        assert rollups_of(session, "v1") == KNOWN_ROLLUPS


def test_a_fit_longer_than_the_lease_keeps_its_job(client, db):
    client.put(f"{API}/models/m1", json=model_body())
    fitting = threading.Event()

    def slow(params):  # the real fit, after three leases' worth of time
        fitting.set()
        time.sleep(1.5)
        return fit_surrogate(params)

    worker = threading.Thread(target=run_once, args=(db,), kwargs={"worker_id": "slow", "lease_s": 0.5, "fit": slow})
    worker.start()
    assert fitting.wait(30)
    for _ in range(4):  # the lease keeps being renewed: nobody else may claim the job
        time.sleep(0.3)
        assert run_once(db, worker_id="other", lease_s=0.5) is None
    worker.join(60)
    with db.read() as session:
        assert [(j.status, j.attempts, j.claimed_by) for j in jobs_of(session, "m1")] == [("done", 1, "slow")]
    assert client.get(f"{API}/models/m1").json()["surrogate"]["status"] == "ready"


def test_a_worker_that_lost_its_lease_drops_its_result(client, db):
    client.put(f"{API}/models/m1", json=model_body())

    def overtaken(params):  # meanwhile the lease ran out (the worker stalled) and another worker took over
        with db.write() as session:
            later = utcnow() + timedelta(seconds=1801)
            assert jobs_repo.claim_next(session, worker_id="successor", lease_s=1800, now=later) is not None
        return fit_surrogate(params)

    assert run_once(db, worker_id="stalled", lease_s=1800, fit=overtaken) is not None
    with db.read() as session:
        assert [(j.status, j.attempts, j.claimed_by) for j in jobs_of(session, "m1")] == [("running", 2, "successor")]
    assert client.get(f"{API}/models/m1").json()["surrogate"]["status"] == "fitting"  # the successor's to finish
