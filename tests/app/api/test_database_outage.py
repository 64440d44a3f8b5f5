"""The database goes away under a running ``valve-health serve`` and comes back: PostgreSQL
stopped and restarted under load (a private server started for the test), a SQLite file
locked by another connection, a SQLite file that is read-only. While it is away every request
answers 503 with ``Retry-After`` and a JSON reason within a bounded time, nothing of a refused
request is stored, and the service recovers by itself: every acknowledged batch is stored
exactly once and the filter state is that of a sequential run."""

from __future__ import annotations

import os
import sqlite3
import threading
import time

import httpx
import pytest

from bench.processes import start_server
from tests import pg_cluster
from tests.app.conftest import API, model_body
from tests.app.loggers import Batch, LoggerThread, Record, post, replay_matches
from tests.app.stored import assert_stored_exactly

pytestmark = pytest.mark.slow

RETRY_AFTER_S = 2
ENV = {"VALVE_HEALTH_DATABASE_RETRY_AFTER_S": str(RETRY_AFTER_S), "VALVE_HEALTH_DATABASE_CONNECT_TIMEOUT_S": "2",
       "VALVE_HEALTH_WORKER_POLL_S": "0.2",
       # heartbeats keep writing (and reopening pooled connections) while the SQLite file is read-only
       "VALVE_HEALTH_WORKER_HEARTBEAT_S": "0.2"}
BOUND_S = 10.0  # no request may take longer, database or not
BATCH = 30


def _register(base_url: str, valve_ids: list[str]) -> None:
    with httpx.Client(base_url=base_url + API, timeout=30) as c:
        assert c.put("/models/m1", json=model_body()).status_code == 201
        deadline = time.monotonic() + 120
        while c.get("/models/m1").json()["surrogate"]["status"] != "ready":
            assert time.monotonic() < deadline, "the in-process worker did not fit the surrogate"
            time.sleep(0.2)
        for vid in valve_ids:
            assert c.put(f"/valves/{vid}", json={"model_id": "m1"}).status_code == 201


def _batches(samples, valve_id: str, count: int) -> list[Batch]:
    return [Batch(valve_id, f"{valve_id}-{k:04d}", s) for k, s in enumerate(samples.batches(BATCH)[:count])]


def _assert_unavailable(answer) -> None:
    """A 503 as the API documents it: Retry-After and a JSON detail naming the cause."""
    assert answer.status == 503, answer
    assert answer.retry_after == str(RETRY_AFTER_S)
    body = answer.body
    assert body["type"] == "database_unavailable" and "nothing was stored" in body["detail"], body
    assert "errors" not in body, body


class Reader(threading.Thread):
    """GETs a prognosis and the fleet page in a loop, recording status, Retry-After and time."""

    def __init__(self, base_url: str, valve_id: str, stop: threading.Event) -> None:
        super().__init__(daemon=True)
        self.base_url, self.valve_id, self.stop = base_url, valve_id, stop
        self.answers: list[tuple[int | None, str | None, float, float]] = []  # status, retry-after, at, elapsed

    def run(self) -> None:
        with httpx.Client(base_url=self.base_url + API, timeout=BOUND_S * 2) as c:
            while not self.stop.is_set():
                for path in (f"/valves/{self.valve_id}/prognosis", "/valves"):
                    started = time.monotonic()
                    try:
                        r = c.get(path)
                        status, retry = r.status_code, r.headers.get("retry-after")
                    except httpx.HTTPError:
                        status, retry = None, None
                    self.answers.append((status, retry, started, time.monotonic() - started))
                self.stop.wait(0.1)


@pytest.fixture(scope="module")
def cluster():
    reason = pg_cluster.available()
    if reason:
        pytest.skip(reason)
    c = pg_cluster.PgCluster()
    c.start()
    yield c
    c.destroy()


def test_postgresql_stopped_and_restarted_under_load(cluster, samples, tmp_path):
    valve_ids = [f"v{i}" for i in range(4)]
    server = start_server(cluster.url, env=ENV, log_dir=tmp_path)
    try:
        _register(server.base_url, valve_ids)
        record, stop = Record(), threading.Event()
        streams = {vid: _batches(samples, vid, 100) for vid in valve_ids}
        loggers = [LoggerThread([server.base_url], streams[vid], record, stop, pause_s=0.02, timeout_s=BOUND_S * 2)
                   for vid in valve_ids]
        for t in loggers:
            t.start()
        deadline = time.monotonic() + 60
        while min(lg.acknowledged for lg in loggers) < 10:
            assert time.monotonic() < deadline, record.statuses()
            time.sleep(0.05)
        reader = Reader(server.base_url, "v0", stop)  # v0 has a prognosis by now
        reader.start()
        time.sleep(0.5)

        cluster.stop("fast")  # every session is ended mid-request, then the server is gone
        down_at = time.monotonic()
        time.sleep(3 * RETRY_AFTER_S)
        up_at = time.monotonic()
        cluster.start()
        for lg in loggers:
            lg.join(120)
            assert not lg.is_alive(), "a logger did not get all its batches acknowledged"
        stop.set()
        reader.join(30)

        assert server.alive()  # recovered by itself, no restart
        statuses = record.statuses()
        assert set(statuses) <= {200, 503}, (statuses, server.log_tail())
        refused = [a for a in record.answers if a.status == 503]
        assert refused, "no POST was refused while PostgreSQL was down"
        for a in refused:
            _assert_unavailable(a)
        assert max(a.elapsed_s for a in record.answers) < BOUND_S, sorted(a.elapsed_s for a in record.answers)[-5:]
        while_down = [a for a in reader.answers if down_at + 1 < a[2] < up_at]
        assert while_down and all(s == 503 and r == str(RETRY_AFTER_S) for s, r, _, _ in while_down), while_down
        assert {s for s, *_ in reader.answers} <= {200, 503}, reader.answers
        assert max(e for *_, e in reader.answers) < BOUND_S, sorted(e for *_, e in reader.answers)[-5:]
        assert any(s == 200 for s, _, at, _ in reader.answers if at > up_at)  # reads recovered too

        final = record.final()
        assert all(final[(b.valve_id, b.batch_id)].status == 200 for vid in valve_ids for b in streams[vid])
        from app.db.engine import Database

        db = Database.from_url(cluster.url)
        try:
            with db.read() as session:
                for vid in valve_ids:
                    assert_stored_exactly(session, vid, [(b.batch_id, BATCH) for b in streams[vid]])
        finally:
            db.dispose()
        replay_matches(server.base_url, "v0", streams["v0"])
    finally:
        server.stop()


def _without_file_permission_override() -> list[str]:
    """As root, file modes do not bind; run the server without CAP_DAC_OVERRIDE so they do."""
    return ["setpriv", "--bounding-set", "-dac_override,-dac_read_search"] if os.geteuid() == 0 else []


def _registered_sqlite_file(path) -> str:
    """A migrated SQLite file with model m1 (surrogate fitted) and valve v1, made in-process."""
    from fastapi.testclient import TestClient

    from app.db.engine import Database
    from app.db.migrate import upgrade
    from app.main import create_app
    from app.settings import Settings
    from app.worker import run_once

    url = f"sqlite:///{path}"
    upgrade(url)
    with TestClient(create_app(Settings(database_url=url))) as c:
        assert c.put(f"{API}/models/m1", json=model_body()).status_code == 201
        db = Database.from_url(url)
        assert run_once(db) is not None
        db.dispose()
        assert c.put(f"{API}/valves/v1", json={"model_id": "m1"}).status_code == 201
    return url


def test_read_only_then_locked_sqlite_file_answers_503_then_recovers(samples, tmp_path):
    path = tmp_path / "valve_health.db"
    url = _registered_sqlite_file(path)
    batches = _batches(samples, "v1", 5)
    for f in tmp_path.glob(f"{path.name}*"):
        os.chmod(f, 0o444)  # e.g. the volume mounted read-only, or the wrong owner after a restore
    server = start_server(url, env={**ENV, "VALVE_HEALTH_SQLITE_BUSY_TIMEOUT_MS": "500"}, log_dir=tmp_path,
                          wrapper=_without_file_permission_override())
    try:
        with httpx.Client(timeout=BOUND_S * 2) as c:
            assert c.get(f"{server.base_url}{API}/valves").json()["total"] == 1  # reads work
            answer = post(c, server.base_url, batches[0])
            _assert_unavailable(answer)
            assert "readonly" in answer.body["detail"]
            r = c.put(f"{server.base_url}{API}/valves/v2", json={"model_id": "m1"})
            assert (r.status_code, r.headers.get("retry-after")) == (503, str(RETRY_AFTER_S))
            for f in tmp_path.glob(f"{path.name}*"):  # the file and the -wal/-shm SQLite made like it
                os.chmod(f, 0o644)
            for b in batches[:2]:  # no restart needed
                a = post(c, server.base_url, b)
                assert (a.status, a.body["accepted"], a.body["duplicate"]) == (200, BATCH, False), a

            locker = sqlite3.connect(path, isolation_level=None)
            try:
                locker.execute("BEGIN EXCLUSIVE")  # another process's writer holding the lock
                answer = post(c, server.base_url, batches[2])
                _assert_unavailable(answer)
                assert "locked" in answer.body["detail"]
                assert answer.elapsed_s < BOUND_S
                assert c.get(f"{server.base_url}{API}/valves/v1/prognosis").status_code == 200  # WAL: reads go on
            finally:
                locker.execute("ROLLBACK")
                locker.close()
            for b in batches[2:]:
                a = post(c, server.base_url, b)
                assert (a.status, a.body["accepted"], a.body["duplicate"]) == (200, BATCH, False), a
        with sqlite3.connect(path) as check:
            assert check.execute("SELECT batch_id, n FROM telemetry_batches ORDER BY t0").fetchall() == [
                (b.batch_id, BATCH) for b in batches]
        replay_matches(server.base_url, "v1", batches)
    finally:
        server.stop()
