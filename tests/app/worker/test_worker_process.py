"""Real ``valve-health worker`` processes killed (SIGKILL) in the middle of a surrogate fit: the
job is claimed again once its lease has run out and the version becomes ready; a job whose
workers keep dying is marked failed with the reason; meanwhile the previous surrogate serves."""

from __future__ import annotations

import os
import signal
import time
from datetime import timedelta

import pytest

from app.repositories import valve_models as models_repo
from app.worker import run_once
from bench.processes import Process, start_worker
from tests.app.conftest import API, model_body
from tests.app.stored import jobs_of

LEASE_S = 2.0


def _worker(database_url: str, tmp_path, **env) -> Process:
    return start_worker(database_url, log_dir=tmp_path, poll_s=0.05,
                        env={"VALVE_HEALTH_JOB_LEASE_S": str(LEASE_S), **env})


def _kill_mid_fit(worker: Process, db, version: int, timeout_s: float = 120.0):
    """Let ``worker`` run in slices of a few milliseconds, looking at the database while it is
    stopped; once it has marked ``version`` as being fitted by itself, SIGKILL it (still stopped,
    so it is certainly between its claim and its result) -> the job row at that moment."""
    deadline = time.monotonic() + timeout_s
    tag = f":{worker.pid}:"
    try:
        while time.monotonic() < deadline:
            os.kill(worker.pid, signal.SIGSTOP)
            with db.read() as session:
                surrogate = models_repo.get_surrogate(session, "m1", version)
                job = next((j for j in jobs_of(session, "m1") if j.model_version == version), None)
                if surrogate.status == "fitting" and tag in (surrogate.message or "") and job.status == "running":
                    worker.kill()
                    return job.id, job.claimed_at
                assert surrogate.status in ("pending", "fitting"), (surrogate.status, surrogate.message)
            os.kill(worker.pid, signal.SIGCONT)
            time.sleep(0.003)
            assert worker.alive(), worker.log_tail()
        raise AssertionError(f"the worker never started fitting version {version}: {worker.log_tail()}")
    finally:
        if worker.alive():
            os.kill(worker.pid, signal.SIGCONT)


def _wait_for_status(client, status: str, version: int, timeout_s: float = 120.0) -> dict:
    deadline = time.monotonic() + timeout_s
    while True:
        model = client.get(f"{API}/models/m1").json()
        if model["version"] == version and model["surrogate"]["status"] == status:
            return model
        assert time.monotonic() < deadline, model
        time.sleep(0.1)


def _served_by(client, samples, start: int) -> int | None:
    r = client.post(f"{API}/valves/v1/telemetry", json=samples.slice(start, start + 50).body())
    assert r.status_code == 200, r.text
    return r.json()["prognosis"]["surrogate_version"]


@pytest.mark.slow
def test_killed_worker_job_is_picked_up_after_its_lease_then_fails_after_max_attempts(
        client, db, database_url, samples, tmp_path):
    assert client.put(f"{API}/models/m1", json=model_body()).status_code == 201
    assert run_once(db) is not None  # version 1 fitted: the surrogate that keeps serving
    assert client.put(f"{API}/valves/v1", json={"model_id": "m1"}).status_code == 201
    assert client.put(f"{API}/models/m1", json=model_body(friction=1.1)).json()["version"] == 2

    killed_id, killed_claimed_at = _kill_mid_fit(_worker(database_url, tmp_path), db, version=2)
    model = client.get(f"{API}/models/m1").json()
    assert (model["surrogate"]["status"], model["serving_surrogate_version"]) == ("fitting", 1)
    assert _served_by(client, samples, 0) == 1

    second = _worker(database_url, tmp_path, VALVE_HEALTH_JOB_MAX_ATTEMPTS="2")
    try:
        model = _wait_for_status(client, "ready", 2)
        assert model["serving_surrogate_version"] == 2
        with db.read() as session:
            (job,) = [j for j in jobs_of(session, "m1") if j.model_version == 2]
            assert (job.id, job.status, job.attempts) == (killed_id, "done", 2)
            assert f":{second.pid}:" in job.claimed_by
            assert job.claimed_at >= killed_claimed_at + timedelta(seconds=LEASE_S)  # not before the lease ran out
        assert _served_by(client, samples, 50) == 2

        # version 3's fit kills its worker every time: after two attempts it is failed, with the reason
        assert client.put(f"{API}/models/m1", json=model_body(friction=1.2)).json()["version"] == 3
        _kill_mid_fit(second, db, version=3)
    finally:
        second.stop()
    third = _worker(database_url, tmp_path, VALVE_HEALTH_JOB_MAX_ATTEMPTS="1")
    try:
        model = _wait_for_status(client, "failed", 3)
    finally:
        third.stop()
    assert model["surrogate"]["message"] == (
        f"the fit was started 1 time and never finished (its worker died or stalled past the {LEASE_S:g} s "
        "lease each time); not retried")
    assert model["serving_surrogate_version"] == 2
    assert _served_by(client, samples, 100) == 2
    with db.read() as session:
        assert [(j.model_version, j.status) for j in jobs_of(session, "m1")] == [
            (1, "done"), (2, "done"), (3, "failed")]
