"""Webhook delivery loop: claim due outbox rows (short transaction) -> POST each, signed as the
Standard Webhooks specification says, outside any transaction -> record delivered, the next try
after an exponential backoff, or dead after the last try.

At least once: a row is claimed for ``lease_s``; a worker that dies mid-try leaves it to be
claimed again once the claim runs out (the try counts, so a row that kills workers still ends).
Several workers share the outbox (``FOR UPDATE SKIP LOCKED`` on PostgreSQL).
"""

from __future__ import annotations

import logging
import random
import threading
import time
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from datetime import datetime, timedelta
from email.utils import parsedate_to_datetime
from typing import Any
from urllib.parse import urlsplit

import httpx

from app.db.engine import Database
from app.models.types import utcnow
from app.repositories import webhooks as webhooks_repo
from app.services import webhook_signature
from app.services.webhooks import host_allowed
from app.settings import Settings

log = logging.getLogger("valve_health.webhooks")

JITTER = 0.2  # each backoff is shortened by up to this share, at random, so retries spread out
USER_AGENT = "valve-health-webhooks/0.1"


@dataclass(frozen=True)
class DeliveryPolicy:
    """How deliveries are tried: the ``webhook_*`` settings (``from_settings``)."""

    max_attempts: int
    backoff_base_s: float
    backoff_cap_s: float
    timeout_s: float
    lease_s: float
    poll_s: float
    concurrency: int
    hosts: tuple[str, ...] = ()  # empty: any host
    keep_days: float = 30.0  # finished deliveries last tried longer ago are deleted
    prune_interval_s: float = 3600.0

    @classmethod
    def from_settings(cls, settings: Settings) -> "DeliveryPolicy":
        return cls(max_attempts=settings.webhook_max_attempts, backoff_base_s=settings.webhook_backoff_base_s,
                   backoff_cap_s=settings.webhook_backoff_cap_s, timeout_s=settings.webhook_timeout_s,
                   lease_s=settings.webhook_lease_s, poll_s=settings.webhook_poll_s,
                   concurrency=settings.webhook_concurrency, hosts=settings.webhook_host_list,
                   keep_days=settings.webhook_keep_days, prune_interval_s=settings.prune_interval_s)

    def backoff_s(self, attempts: int, rng: random.Random) -> float:
        """The wait after failed try ``attempts`` (1-based): min(cap, base 2^(n-1)), less up to 20%."""
        full = min(self.backoff_cap_s, self.backoff_base_s * 2.0 ** min(attempts - 1, 60))
        return full * (1.0 - JITTER * rng.random())


@dataclass(frozen=True)
class Outcome:
    delivered: bool
    status: int | None = None
    error: str | None = None
    retry_after_s: float | None = None  # the receiver's Retry-After
    final: bool = False  # no further try (410 Gone)


def _retry_after_s(value: str | None, now: datetime) -> float | None:
    if not value:
        return None
    try:
        return max(0.0, float(value))
    except ValueError:
        pass
    try:
        return max(0.0, (parsedate_to_datetime(value) - now).total_seconds())
    except (TypeError, ValueError):
        return None


def attempt(client: httpx.Client, delivery: dict[str, Any], policy: DeliveryPolicy,
            clock: Callable[[], float] = time.time) -> Outcome:
    """POST one delivery, signed at the time of this try; the response body is not read."""
    url = delivery["url"]
    host = urlsplit(url).hostname or ""
    if not host_allowed(host, policy.hosts):
        return Outcome(False, error=f"host {host!r} is not in VALVE_HEALTH_WEBHOOK_HOSTS; not sent")
    body = delivery["body"].encode()
    headers = webhook_signature.headers(webhook_signature.secret_key(delivery["secret"]), delivery["message_id"],
                                        int(clock()), body)
    try:
        with client.stream("POST", url, content=body, headers=headers) as response:
            status = response.status_code
            retry_after = response.headers.get("retry-after")
    except httpx.TimeoutException as exc:
        return Outcome(False, error=f"timed out ({type(exc).__name__}, {policy.timeout_s:g} s a phase)")
    except httpx.HTTPError as exc:
        return Outcome(False, error=f"{type(exc).__name__}: {exc}"[:500])
    if 200 <= status < 300:
        return Outcome(True, status=status)
    if status == 410:
        return Outcome(False, status=status, error="410 Gone: the receiver wants no more deliveries", final=True)
    reason = f"HTTP {status}" + (" (redirects are not followed)" if 300 <= status < 400 else "")
    return Outcome(False, status=status, error=reason, retry_after_s=_retry_after_s(retry_after, utcnow()))


def _next_state(outcome: Outcome, attempts: int, policy: DeliveryPolicy, now: datetime,
                rng: random.Random) -> tuple[str, datetime]:
    if outcome.delivered:
        return "delivered", now
    if outcome.final or attempts >= policy.max_attempts:
        return "dead", now
    wait_s = policy.backoff_s(attempts, rng)
    if outcome.retry_after_s is not None:
        wait_s = max(wait_s, min(outcome.retry_after_s, policy.backoff_cap_s))
    return "pending", now + timedelta(seconds=wait_s)


def run_once(db: Database, policy: DeliveryPolicy, *, client: httpx.Client, worker_id: str,
             executor: ThreadPoolExecutor | None = None, rng: random.Random | None = None,
             batch: int | None = None) -> int:
    """Try every due delivery claimed in one pass (up to ``batch``, default ``concurrency``: one
    round of requests, so a stopping worker waits for one round at most); returns how many were
    claimed (0: nothing due)."""
    rng = rng or random.Random()
    with db.read() as session:
        if not webhooks_repo.any_due(session):
            return 0
    with db.write() as session:
        claimed = webhooks_repo.claim_due(session, worker_id=worker_id, lease_s=policy.lease_s,
                                          limit=batch or policy.concurrency)
    if not claimed:
        return 0

    def one(delivery: dict[str, Any]) -> Outcome:
        if delivery["attempts"] > policy.max_attempts:  # its last try never finished
            return Outcome(False, error=f"the worker stopped during try {policy.max_attempts}", final=True)
        try:
            return attempt(client, delivery, policy)
        except Exception as exc:  # never lose the row's bookkeeping to a bug in one try
            log.exception("webhook %s: delivery %s failed unexpectedly", delivery["webhook_id"], delivery["id"])
            return Outcome(False, error=f"{type(exc).__name__} while sending")

    outcomes = list(executor.map(one, claimed)) if executor is not None else [one(d) for d in claimed]
    now = utcnow()
    with db.write() as session:
        for delivery, outcome in zip(claimed, outcomes):
            attempts = min(delivery["attempts"], policy.max_attempts)
            state, next_at = _next_state(outcome, attempts, policy, now, rng)
            kept = webhooks_repo.record_attempt(session, delivery["id"], worker_id=worker_id,
                                                attempts=delivery["attempts"], state=state, next_attempt_at=next_at,
                                                status=outcome.status, error=outcome.error, tries=attempts, now=now)
            if not kept:
                log.warning("webhook %s: delivery %s was claimed by another worker meanwhile; outcome of "
                            "try %d dropped", delivery["webhook_id"], delivery["id"], delivery["attempts"])
            elif state == "dead":
                log.warning("webhook %s: delivery %s (%s) is dead after %d tries: %s", delivery["webhook_id"],
                            delivery["id"], delivery["message_id"], attempts, outcome.error)
            elif state == "pending":
                log.info("webhook %s: delivery %s try %d failed (%s); next in %.1f s", delivery["webhook_id"],
                         delivery["id"], attempts, outcome.error, (next_at - now).total_seconds())
    return len(claimed)


PRUNE_BATCH = 10_000  # finished deliveries deleted per transaction


def prune_finished(db: Database, policy: DeliveryPolicy, *, now: datetime | None = None) -> int:
    """Delete delivered and dead deliveries last tried more than ``keep_days`` ago -> how many."""
    before = (now or utcnow()) - timedelta(days=policy.keep_days)
    deleted = 0
    while True:
        with db.write() as session:
            n = webhooks_repo.delete_finished(session, before=before, limit=PRUNE_BATCH)
        deleted += n
        if n < PRUNE_BATCH:
            return deleted


def make_client(policy: DeliveryPolicy) -> httpx.Client:
    """Redirects are not followed (the specification counts a 3xx as a failure)."""
    return httpx.Client(timeout=httpx.Timeout(policy.timeout_s), follow_redirects=False,
                        headers={"user-agent": USER_AGENT},
                        limits=httpx.Limits(max_connections=policy.concurrency))


def run_forever(db: Database, policy: DeliveryPolicy, *, stop: threading.Event, worker_id: str) -> None:
    """Deliver until ``stop`` is set: passes back to back while rows are due, else every ``poll_s``."""
    with make_client(policy) as client, ThreadPoolExecutor(policy.concurrency,
                                                           thread_name_prefix="webhook") as executor:
        next_prune = time.monotonic()
        while not stop.is_set():
            try:
                if time.monotonic() >= next_prune:
                    next_prune = time.monotonic() + policy.prune_interval_s
                    if pruned := prune_finished(db, policy):
                        log.info("deleted %d finished webhook deliveries older than %g days", pruned,
                                 policy.keep_days)
                claimed = run_once(db, policy, client=client, worker_id=worker_id, executor=executor)
            except Exception:  # a database hiccup: the claims run out and the rows are tried again
                log.exception("webhook delivery pass failed")
                claimed = 0
            if not claimed:
                stop.wait(policy.poll_s)


class DeliveryThread:
    """The delivery loop beside the refit loop of a worker (its own thread, so a long fit never
    holds deliveries back); stops with the worker's ``stop`` event."""

    def __init__(self, db: Database, policy: DeliveryPolicy, *, stop: threading.Event, worker_id: str) -> None:
        self._thread = threading.Thread(target=run_forever, name="webhook-delivery", daemon=True,
                                        args=(db, policy), kwargs={"stop": stop, "worker_id": f"{worker_id}:webhooks"})

    def start(self) -> None:
        self._thread.start()

    def join(self, timeout: float | None = None) -> None:
        self._thread.join(timeout)
