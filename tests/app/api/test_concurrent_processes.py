"""Two ``valve-health serve`` processes on one PostgreSQL database, clients posting from threads
at the same time: to the same valve through both processes, to different valves, and the same
``batch_id`` to both processes at once. Nothing is lost or counted twice, each valve's batches
apply in time order, and every valve ends in the state of a sequential run of what was accepted."""

from __future__ import annotations

import threading

import httpx
import pytest

from app.db.engine import Database
from app.worker import run_once
from bench.processes import server
from tests.app.conftest import API, model_body
from tests.app.loggers import Batch, LoggerThread, Record, post, prognosis_without_id, replay_matches
from tests.app.stored import assert_stored_exactly

pytestmark = pytest.mark.slow

BATCH = 30
COUNT = 40


def _stream(samples, valve_id: str) -> list[Batch]:
    return [Batch(valve_id, f"{valve_id}-{k:04d}", s) for k, s in enumerate(samples.batches(BATCH)[:COUNT])]


class SameBatchOnBoth(threading.Thread):
    """Each batch posted to both processes at the same instant, with the same batch_id."""

    def __init__(self, base_urls: list[str], batches: list[Batch]) -> None:
        super().__init__(daemon=True)
        self.base_urls, self.batches = base_urls, batches
        self.outcomes: list[list[tuple[int, int, bool]]] = []

    def run(self) -> None:
        barrier = threading.Barrier(len(self.base_urls))
        with httpx.Client(timeout=30) as client:
            for batch in self.batches:
                answers: list = [None] * len(self.base_urls)

                def send(i: int) -> None:
                    barrier.wait()
                    answers[i] = post(client, self.base_urls[i], batch)

                threads = [threading.Thread(target=send, args=(i,)) for i in range(len(self.base_urls))]
                for t in threads:
                    t.start()
                for t in threads:
                    t.join(60)
                self.outcomes.append(sorted((a.status, a.body.get("accepted"), a.body.get("duplicate"))
                                            for a in answers))


def test_two_processes_same_and_different_valves_and_retried_batch_ids(postgres_url, samples, tmp_path):
    shared, different, retried = "shared", [f"d{i}" for i in range(3)], "retried"
    with server(postgres_url, worker=False, log_dir=tmp_path) as a, \
            server(postgres_url, worker=False, log_dir=tmp_path) as b:
        urls = [a.base_url, b.base_url]
        with httpx.Client(base_url=a.base_url + API, timeout=30) as c:
            assert c.put("/models/m1", json=model_body()).status_code == 201
            db = Database.from_url(postgres_url)
            assert run_once(db) is not None
            for vid in (shared, *different, retried):
                assert c.put(f"/valves/{vid}", json={"model_id": "m1"}).status_code == 201

        record, stop = Record(), threading.Event()
        shared_stream = _stream(samples, shared)
        threads = [
            # one valve, two loggers: even batches through process a, odd ones through b, unsynchronized
            LoggerThread([a.base_url], shared_stream[0::2], record, stop),
            LoggerThread([b.base_url], shared_stream[1::2], record, stop),
            *(LoggerThread(urls[i % 2:] + urls[:i % 2], _stream(samples, vid), record, stop)
              for i, vid in enumerate(different)),
        ]
        same_batch = SameBatchOnBoth(urls, _stream(samples, retried))
        for t in (*threads, same_batch):
            t.start()
        for t in (*threads, same_batch):
            t.join(300)
            assert not t.is_alive()
        assert a.alive() and b.alive()

        final = record.final()
        assert {ans.status for ans in final.values()} <= {200, 409}, record.statuses()
        accepted = sorted((ans.batch for ans in final.values() if ans.batch.valve_id == shared and ans.status == 200),
                          key=lambda bt: bt.batch_id)
        for (vid, _), ans in final.items():
            if ans.status == 409:  # only the shared valve can see a batch that lost the race
                assert vid == shared and ans.body["type"] == "stale_batch", ans.body
            else:
                assert (ans.body["accepted"], ans.body["duplicate"]) == (BATCH, False), ans.body
        assert len(accepted) >= COUNT // 2  # each logger's own batches are in order: at least half go in
        # the same batch at the same instant on both processes: accepted once, a duplicate once
        assert same_batch.outcomes == [[(200, 0, True), (200, BATCH, False)]] * COUNT

        with db.read() as session:
            assert_stored_exactly(session, shared, [(bt.batch_id, BATCH) for bt in accepted])
            for vid in (*different, retried):
                assert_stored_exactly(session, vid, [(bt.batch_id, BATCH) for bt in _stream(samples, vid)])
        db.dispose()
        # the same telemetry in the same order: the same state, whichever process took which batch
        reference = prognosis_without_id(a.base_url, different[0])
        for vid in (*different[1:], retried):
            assert prognosis_without_id(b.base_url, vid) == reference
        replay_matches(b.base_url, different[0], _stream(samples, different[0]))
        replay_matches(a.base_url, shared, accepted)
