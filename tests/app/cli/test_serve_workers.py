"""``valve-health serve --workers 2`` (two API processes under uvicorn's process manager, one
port) and one ``valve-health worker`` on PostgreSQL: valves streamed over fresh connections reach
both processes, a model change is refitted by the worker and used by both, every sample is
stored and counted once, every WebSocket client (on either process) sees every batch whichever
process took it, and ``/metrics`` sums both processes whichever one answers the scrape."""

from __future__ import annotations

import glob
import os
import subprocess
import sys
import threading
import time

import httpx
import orjson
import pytest
from prometheus_client.multiprocess import MultiProcessCollector
from websockets.sync.client import connect

from app.db.engine import Database
from bench.processes import start_server, start_worker
from tests.app.api.test_metrics import value
from tests.app.conftest import API, model_body
from tests.app.loggers import Batch, post
from tests.app.stored import assert_stored_exactly

pytestmark = [pytest.mark.slow, pytest.mark.postgres]

VALVES = [f"w{i}" for i in range(4)]
BATCHES, BATCH = 12, 25
ACCEPTED = ("valve_health_telemetry_batches_total", (("outcome", "accepted"), ("reason", "")))


def _per_process(metrics_dir: str, kind: str) -> dict[int, dict]:
    """Each API process's own samples, from its file in the multiprocess folder."""
    out = {}
    for path in glob.glob(os.path.join(metrics_dir, f"{kind}_*.db")):
        pid = int(path.rsplit("_", 1)[1].removesuffix(".db"))
        out[pid] = {(s.name, tuple(sorted(s.labels.items()))): s.value
                    for family in MultiProcessCollector.merge([path], accumulate=True) for s in family.samples}
    return out


class Listener(threading.Thread):
    def __init__(self, url: str) -> None:
        super().__init__(daemon=True)
        self.ws = connect(url, open_timeout=10, close_timeout=1)
        assert orjson.loads(self.ws.recv(timeout=10))["type"] == "hello"
        self.seen: dict[str, list[float]] = {}
        self.stop = threading.Event()

    def run(self) -> None:
        while not self.stop.is_set():
            try:
                message = orjson.loads(self.ws.recv(timeout=0.2))
            except TimeoutError:
                continue
            except Exception:
                return
            if message["type"] == "prognosis":
                seen = self.seen.setdefault(message["valve_id"], [])
                # a replay after the model change sends the valve's prognosis again at its last batch
                if not seen or seen[-1] != message["prognosis"]["last_t"]:
                    seen.append(message["prognosis"]["last_t"])


def test_two_api_processes_and_a_worker_count_every_sample_once(postgres_url, samples, tmp_path):
    metrics_dir = str(tmp_path / "metrics")
    worker = start_worker(postgres_url, log_dir=tmp_path, env={"VALVE_HEALTH_WORKER_HEARTBEAT_S": "1"})
    server = start_server(postgres_url, worker=False, log_dir=tmp_path, log_level="info",
                          args=["--workers", "2"], env={"VALVE_HEALTH_METRICS_DIR": metrics_dir})
    listeners: list[Listener] = []
    try:
        with httpx.Client(base_url=server.base_url + API, timeout=30) as c:
            assert c.put("/models/m1", json=model_body()).status_code == 201
            deadline = time.monotonic() + 120
            while c.get("/models/m1").json()["surrogate"]["status"] != "ready":
                assert time.monotonic() < deadline, worker.log_tail()
                time.sleep(0.2)
            for vid in VALVES:
                assert c.put(f"/valves/{vid}", json={"model_id": "m1"}).status_code == 201
        deadline = time.monotonic() + 60
        while httpx.get(server.base_url + "/readyz", timeout=10).status_code != 200:
            assert time.monotonic() < deadline, httpx.get(server.base_url + "/readyz").json()
            time.sleep(0.5)

        probe = [sys.executable, "-m", "app.cli", "probe", "--url", server.base_url]
        assert subprocess.run([*probe, "/healthz", "/readyz"], capture_output=True).returncode == 0
        refused = subprocess.run([*probe, "/healthz", "/nope"], capture_output=True, text=True)
        assert (refused.returncode, refused.stderr.strip()) == (1, "valve-health probe: /nope answered 404")

        # WebSocket clients until both processes hold some (each connection lands on either)
        ws_url = server.base_url.replace("http://", "ws://") + f"{API}/ws"
        while True:
            listeners.append(Listener(ws_url))
            listeners[-1].start()
            clients = {pid: value(m, "valve_health_websocket_clients")
                       for pid, m in _per_process(metrics_dir, "gauge_livesum").items()}
            if len([pid for pid, n in clients.items() if n > 0]) == 2:
                break
            assert len(listeners) < 40, clients

        streams = {vid: [Batch(vid, f"{vid}-{k:03d}", s) for k, s in enumerate(samples.batches(BATCH)[:BATCHES])]
                   for vid in VALVES}
        for k in range(BATCHES):
            if k == BATCHES // 2:  # the model changes mid-stream; the worker refits it
                with httpx.Client(base_url=server.base_url + API, timeout=30) as c:
                    assert c.put("/models/m1", json=model_body(friction=1.1)).json()["version"] == 2
                    deadline = time.monotonic() + 120
                    while c.get("/models/m1").json()["serving_surrogate_version"] != 2:
                        assert time.monotonic() < deadline, worker.log_tail()
                        time.sleep(0.2)
            for vid in VALVES:
                with httpx.Client(timeout=30) as fresh:  # a new connection: either process may take it
                    answer = post(fresh, server.base_url, streams[vid][k])
                assert (answer.status, answer.body["accepted"], answer.body["duplicate"]) == (200, BATCH, False)
                if k >= BATCHES // 2:
                    assert answer.body["prognosis"]["surrogate_version"] == 2

        # the model change re-estimates every valve by a replay (one more snapshot each) once its
        # surrogate is ready; wait for them to finish
        deadline = time.monotonic() + 120
        with httpx.Client(base_url=server.base_url + API, timeout=30) as c:
            for vid in VALVES:
                while (replay := c.get(f"/valves/{vid}/replay")).status_code != 200 or \
                        replay.json()["state"] != "done":
                    assert time.monotonic() < deadline, (replay.status_code, replay.text, worker.log_tail())
                    time.sleep(0.2)
        db = Database.from_url(postgres_url)
        try:
            with db.read() as session:
                for vid in VALVES:
                    assert_stored_exactly(session, vid, [(b.batch_id, BATCH) for b in streams[vid]], replays=1)
        finally:
            db.dispose()

        expected_t = {vid: [float(b.samples.t[-1]) for b in streams[vid]] for vid in VALVES}
        deadline = time.monotonic() + 10
        while any(lst.seen != expected_t for lst in listeners) and time.monotonic() < deadline:
            time.sleep(0.1)
        for lst in listeners:  # every batch, in order, whichever process took it
            assert lst.seen == expected_t

        per_process = _per_process(metrics_dir, "counter")
        accepted = {pid: m.get(ACCEPTED, 0.0) for pid, m in per_process.items()}
        assert len([n for n in accepted.values() if n > 0]) == 2, accepted  # both processes ingested
        assert sum(accepted.values()) == len(VALVES) * BATCHES
        for _ in range(6):  # any process answers a scrape with the sum of both
            with httpx.Client(timeout=30) as fresh:
                text = fresh.get(server.base_url + "/metrics").text
            line = next(ln for ln in text.splitlines()
                        if ln.startswith('valve_health_telemetry_batches_total{outcome="accepted",reason=""}'))
            assert float(line.rsplit(" ", 1)[1]) == len(VALVES) * BATCHES
    finally:
        for lst in listeners:
            lst.stop.set()
            lst.ws.close()
        server.stop()
        worker.stop()
