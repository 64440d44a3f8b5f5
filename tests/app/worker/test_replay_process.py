"""A real ``valve-health worker`` process SIGKILLed in the middle of a replay: the next worker
resumes it from its checkpoint once its lease has run out, and the valve ends exactly where one
streamed from scratch under the new model version does."""

from __future__ import annotations

import os
import signal
import time

import pytest

from app.repositories import replays as replays_repo
from bench.processes import start_worker
from tests.app.conftest import API, model_body
from tests.app.services.test_replay import BATCH, _assert_same, _stream

ENV = {"VALVE_HEALTH_REPLAY_CHUNK_BATCHES": "1", "VALVE_HEALTH_REPLAY_LEASE_S": "2"}


def _job(db):
    with db.read() as session:
        job = replays_repo.latest(session, "v1")
        return None if job is None else (job.status, job.batches_done, job.claimed_by, job.attempts)


@pytest.mark.slow
def test_a_killed_worker_replay_resumes_from_its_checkpoint(registered, db, database_url, samples, tmp_path):
    batches = samples.batches(BATCH)
    _stream(registered, "v1", batches)
    assert registered.put(f"{API}/models/m1", json=model_body(friction=1.1)).json()["version"] == 2
    worker = start_worker(database_url, log_dir=tmp_path, poll_s=0.05, env=ENV)
    tag = f":{worker.pid}:"
    killed = None
    deadline = time.monotonic() + 120
    try:
        while killed is None and time.monotonic() < deadline:  # fits version 2, then replays v1
            os.kill(worker.pid, signal.SIGSTOP)
            job = _job(db)
            if job is not None and job[0] == "running" and tag in job[2] and job[1] >= 2:
                worker.kill()
                killed = job
                break
            assert job is None or job[0] in ("queued", "running"), job
            os.kill(worker.pid, signal.SIGCONT)
            time.sleep(0.002)
            assert worker.alive(), worker.log_tail()
    finally:
        if worker.alive():
            os.kill(worker.pid, signal.SIGCONT)
            worker.kill()
    assert killed is not None, "the worker never got into the replay"
    assert 2 <= killed[1] < len(batches)
    second = start_worker(database_url, log_dir=tmp_path, poll_s=0.05, env=ENV)
    try:
        deadline = time.monotonic() + 120
        while (job := _job(db))[0] != "done":
            assert time.monotonic() < deadline and second.alive(), (job, second.log_tail())
            time.sleep(0.1)
    finally:
        second.stop()
    status, done, _, attempts = job
    assert (done, attempts) == (len(batches), 2)
    _stream(registered, "fresh", batches)
    _assert_same(db, "v1", "fresh")
