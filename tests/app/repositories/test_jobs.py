"""The refit job queue on its own: claim order, what is claimable, leases and attempts."""

from __future__ import annotations

from datetime import timedelta

from app.models.types import utcnow
from app.repositories import jobs as jobs_repo
from app.repositories import valve_models as models_repo
from tests.app.stored import jobs_of


def _queue(db, versions):
    with db.write() as session:
        models_repo.add(session, model_id="m1", params={}, tuning={})
        return [jobs_repo.enqueue(session, model_id="m1", model_version=v).id for v in versions]


def test_claims_take_the_oldest_queued_job_first(db):
    ids = _queue(db, [1, 2, 3])
    with db.write() as session:
        job = jobs_repo.claim_next(session, worker_id="w", lease_s=600)
        assert (job.id, job.status, job.claimed_by, job.attempts) == (ids[0], "running", "w", 1)
    with db.write() as session:
        assert jobs_repo.claim_next(session, worker_id="w", lease_s=600).id == ids[1]


def test_superseded_and_finished_jobs_are_not_claimed(db):
    first, second, third = _queue(db, [1, 2, 3])
    with db.write() as session:
        jobs_repo.supersede_queued(session, "m1", below_version=3)
        jobs_repo.finish(session, third, status="done")
    with db.write() as session:
        assert jobs_repo.claim_next(session, worker_id="w", lease_s=600) is None
    with db.read() as session:
        assert [(j.model_version, j.status) for j in jobs_of(session, "m1")] == [
            (1, "superseded"), (2, "superseded"), (3, "done")]


def test_an_expired_lease_is_claimed_again_with_one_more_attempt(db):
    (job_id,) = _queue(db, [1])
    now = utcnow()
    with db.write() as session:
        jobs_repo.claim_next(session, worker_id="dead", lease_s=60, now=now)
    with db.write() as session:
        assert jobs_repo.claim_next(session, worker_id="w2", lease_s=60, now=now + timedelta(seconds=59)) is None
    with db.write() as session:
        job = jobs_repo.claim_next(session, worker_id="w2", lease_s=60, now=now + timedelta(seconds=61))
        assert (job.id, job.claimed_by, job.attempts) == (job_id, "w2", 2)
