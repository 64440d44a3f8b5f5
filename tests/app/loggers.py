"""Data loggers as threads against a running service (the outage and concurrency tests): each
posts its batches in order, each with a ``batch_id``, and retries one that got 503 or no answer
with the same ``batch_id`` until it is acknowledged (200) or refused (4xx), recording every answer."""

from __future__ import annotations

import threading
import time
from dataclasses import dataclass, field

import httpx

from tests.app.conftest import API, Samples


@dataclass(frozen=True)
class Batch:
    valve_id: str
    batch_id: str
    samples: Samples

    def body(self) -> dict:
        return self.samples.body(batch_id=self.batch_id)


@dataclass
class Answer:
    batch: Batch
    base_url: str
    status: int | None  # None: no answer (connection refused, reset, or the client's timeout)
    elapsed_s: float
    retry_after: str | None = None
    body: dict | None = None
    error: str | None = None


@dataclass
class Record:
    """Everything the loggers saw, shared between their threads."""

    answers: list[Answer] = field(default_factory=list)
    lock: threading.Lock = field(default_factory=threading.Lock)

    def add(self, answer: Answer) -> None:
        with self.lock:
            self.answers.append(answer)

    def final(self) -> dict[tuple[str, str], Answer]:
        """The last answer per (valve_id, batch_id): the one that ended its retries."""
        with self.lock:
            return {(a.batch.valve_id, a.batch.batch_id): a for a in self.answers}

    def statuses(self) -> dict[int | None, int]:
        with self.lock:
            out: dict[int | None, int] = {}
            for a in self.answers:
                out[a.status] = out.get(a.status, 0) + 1
            return out


def post(client: httpx.Client, base_url: str, batch: Batch) -> Answer:
    started = time.monotonic()
    try:
        r = client.post(f"{base_url}{API}/valves/{batch.valve_id}/telemetry", json=batch.body())
    except httpx.HTTPError as exc:
        return Answer(batch, base_url, None, time.monotonic() - started, error=f"{type(exc).__name__}: {exc}")
    body = r.json() if r.headers.get("content-type", "").startswith("application/json") else None
    return Answer(batch, base_url, r.status_code, time.monotonic() - started, r.headers.get("retry-after"), body)


def send_until_answered(client: httpx.Client, base_urls: list[str], batch: Batch, record: Record, *,
                        stop: threading.Event, retry_s: float = 0.2, first: int = 0) -> Answer | None:
    """Post ``batch`` (to each of ``base_urls`` in turn, from ``first``) until it is acknowledged
    or refused."""
    attempt = first
    while not stop.is_set():
        answer = post(client, base_urls[attempt % len(base_urls)], batch)
        record.add(answer)
        if answer.status is not None and answer.status != 503:
            return answer
        attempt += 1
        stop.wait(retry_s)
    return None


class LoggerThread(threading.Thread):
    """Posts ``batches`` one after the other, ``pause_s`` apart; batch k goes to ``base_urls[k % n]``
    first (so with several processes, consecutive batches of a valve go to different ones)."""

    def __init__(self, base_urls: list[str], batches: list[Batch], record: Record, stop: threading.Event,
                 *, pause_s: float = 0.0, timeout_s: float = 20.0) -> None:
        super().__init__(daemon=True, name=f"logger-{batches[0].valve_id if batches else 'none'}")
        self.base_urls, self.batches, self.record, self.stop = base_urls, batches, record, stop
        self.pause_s, self.timeout_s = pause_s, timeout_s
        self.acknowledged = 0  # batches answered 200 so far

    def run(self) -> None:
        with httpx.Client(timeout=self.timeout_s) as client:
            for k, batch in enumerate(self.batches):
                if send_until_answered(client, self.base_urls, batch, self.record, stop=self.stop, first=k) is None:
                    return
                self.acknowledged += 1
                if self.pause_s:
                    self.stop.wait(self.pause_s)


def prognosis_without_id(base_url: str, valve_id: str) -> dict:
    p = httpx.get(f"{base_url}{API}/valves/{valve_id}/prognosis", timeout=30).json()
    p.pop("valve_id")
    return p


def replay_matches(base_url: str, valve_id: str, batches: list[Batch], *, model_id: str = "m1") -> None:
    """The same batches posted one by one to a fresh valve end in the same filter state and
    prognosis as ``valve_id`` did."""
    replay = f"replay-{valve_id}"
    with httpx.Client(base_url=base_url + API, timeout=30) as c:
        assert c.put(f"/valves/{replay}", json={"model_id": model_id}).status_code == 201
        for b in batches:
            assert c.post(f"/valves/{replay}/telemetry", json=b.samples.body()).status_code == 200
    assert prognosis_without_id(base_url, replay) == prognosis_without_id(base_url, valve_id)
