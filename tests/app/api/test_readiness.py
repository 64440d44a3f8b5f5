"""``GET /readyz``: 200 with every check when the database answers, the schema is at head, the
surrogates of the models in use are ready or being fitted and a worker's heartbeat is recent;
503 naming the first failing check otherwise. ``GET /healthz`` stays a liveness probe."""

from __future__ import annotations

import threading
import time
from datetime import timedelta

import pytest
from fastapi.testclient import TestClient

from app.db.engine import Database
from app.db.migrate import head_revision, upgrade
from app.main import create_app
from app.models.types import utcnow
from app.repositories import valve_models as models_repo
from app.repositories import worker_heartbeats as heartbeats_repo
from app.services import readiness
from app.settings import Settings
from app.worker import run_forever
from tests.app.conftest import API, model_body


def _beat(db: Database, *, age_s: float = 0.0, worker_id: str = "host:1:1") -> None:
    now = utcnow() - timedelta(seconds=age_s)
    with db.write() as session:
        heartbeats_repo.beat(session, worker_id, now=now, started_at=now)


def test_ready_with_every_check(registered, db):
    _beat(db, age_s=5)
    r = registered.get("/readyz")
    assert r.status_code == 200, r.text
    body = r.json()
    assert body["status"] == "ready" and "reason" not in body
    checks = body["checks"]
    assert checks["database"] == {"ok": True, "dialect": db.dialect}
    assert checks["schema"] == {"ok": True, "revision": head_revision(), "head": head_revision()}
    assert checks["surrogates"] == {"ok": True, "models_in_use": 1}
    assert checks["worker"]["ok"] is True and 5 <= checks["worker"]["last_seen_s_ago"] < 30
    assert checks["worker"]["max_age_s"] == 60.0
    assert registered.get("/healthz").json() == {"status": "ok", "database": db.dialect}


def test_no_worker_ever_seen_is_503_naming_the_worker(client):
    r = client.get("/readyz")
    assert r.status_code == 503
    body = r.json()
    assert body["status"] == "not ready" and body["failing"] == ["worker"]
    assert body["reason"] == "worker: no refit worker has ever written a heartbeat"
    assert client.get("/healthz").status_code == 200  # alive all the same


def test_stale_heartbeat_is_503(make_client, db):
    client = make_client(worker_max_age_s=30)
    _beat(db, age_s=45)
    body = client.get("/readyz").json()
    assert body["failing"] == ["worker"]
    assert body["reason"].startswith("worker: no refit worker seen for 45 s (more than 30 s)")
    _beat(db, age_s=1, worker_id="host:2:1")  # another worker, alive: one is enough
    assert client.get("/readyz").status_code == 200


def test_failed_surrogate_of_a_model_in_use_is_503(registered, db):
    _beat(db)
    assert registered.put(f"{API}/models/m1", json=model_body(friction=1.1)).status_code == 200
    assert registered.get("/readyz").status_code == 200  # version 2 pending: being fitted
    with db.write() as session:
        surrogate = models_repo.get_surrogate(session, "m1", 2)
        models_repo.set_surrogate_status(session, surrogate.id, "failed", message="fit diverged")
    body = registered.get("/readyz").json()
    assert body["failing"] == ["surrogates"]
    assert body["reason"] == "surrogates: model 'm1' version 2 has a failed surrogate"
    assert body["checks"]["surrogates"]["not_ready"] == [{"model_id": "m1", "version": 2, "status": "failed"}]


def test_failed_surrogate_of_a_model_no_valve_uses_does_not_count(client, db):
    _beat(db)
    assert client.put(f"{API}/models/idle", json=model_body()).status_code == 201
    with db.write() as session:
        surrogate = models_repo.get_surrogate(session, "idle", 1)
        models_repo.set_surrogate_status(session, surrogate.id, "failed", message="fit diverged")
    assert client.get("/readyz").json()["checks"]["surrogates"] == {"ok": True, "models_in_use": 0}


def test_schema_behind_head_is_503_and_names_the_revisions(tmp_path):
    from alembic.script import ScriptDirectory

    from app.db.migrate import alembic_config

    url = f"sqlite:///{tmp_path / 'old.db'}"
    previous = ScriptDirectory.from_config(alembic_config(url)).get_revision(head_revision()).down_revision
    upgrade(url, previous)  # the schema of the version before
    with TestClient(create_app(Settings(database_url=url))) as c:
        body = c.get("/readyz").json()
    assert body["failing"] == ["schema", "surrogates", "worker"]
    assert body["checks"]["schema"] == {
        "ok": False, "revision": previous, "head": head_revision(),
        "reason": f"the database is at revision {previous}, this version needs {head_revision()}; "
                  "run `valve-health migrate`"}
    assert body["reason"].startswith(f"schema: the database is at revision {previous}")


@pytest.mark.parametrize("url, reason", [
    ("sqlite:///{tmp}/no-such-dir/x.db", "SQLite: unable to open database file"),
    ("postgresql://postgres@127.0.0.1:{port}/x", "PostgreSQL: OperationalError"),  # nothing listens
])
def test_unreachable_database_fails_the_database_check(url, reason, tmp_path):
    from bench.processes import free_port

    db = Database.from_url(url.format(tmp=tmp_path, port=free_port()), connect_timeout_s=2)
    try:
        result = readiness.check(db, head_revision=head_revision(), worker_max_age_s=60)
    finally:
        db.dispose()
    assert result.failing == ["database", "schema", "surrogates", "worker"]
    assert result.document()["reason"] == f"database: {reason}"
    assert result.checks == {"database": {"ok": False, "dialect": db.dialect, "reason": reason}}


def test_worker_loop_writes_its_heartbeat_and_removes_it_on_stop(db):
    stop = threading.Event()
    thread = threading.Thread(target=run_forever, args=(db,),
                              kwargs={"stop": stop, "poll_s": 0.05, "worker_id": "w-test", "heartbeat_s": 0.05})
    thread.start()
    try:
        deadline = time.monotonic() + 10
        seen = []
        while len(set(seen)) < 3 and time.monotonic() < deadline:  # it keeps beating
            with db.read() as session:
                last = heartbeats_repo.last_seen(session)
            if last is not None:
                seen.append(last)
            time.sleep(0.05)
        assert len(set(seen)) >= 3, seen
    finally:
        stop.set()
        thread.join(10)
    with db.read() as session:
        assert heartbeats_repo.last_seen(session) is None
