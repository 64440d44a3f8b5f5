"""Refit loop: claim a job (short transaction) -> ``prognostics.fit_surrogate`` outside any
transaction, renewing the job's lease meanwhile -> store coefficients, domain and fit error and
mark the version ready or failed.

A job whose worker died (its lease ran out) is claimed again by the next worker; one started
``max_attempts`` times without finishing is marked failed instead of killing workers for ever.
Until a version's fit is ready, prognoses keep using the newest ready surrogate of the model.
The same loop prunes raw telemetry past its retention period (app/services/retention.py) and,
when no fit is waiting, replays valves under the model versions whose fits are ready
(app/services/replay.py).
"""

from __future__ import annotations

import logging
import os
import socket
import threading
import time
import traceback
from collections.abc import Callable

from prognostics import PrognosticsError, SurrogateFit, ValveParams, fit_surrogate

from app.db.engine import Database
from app.repositories import jobs as jobs_repo
from app.repositories import valve_models as models_repo
from app.services import replay as replay_service
from app.services.replay import ReplayPolicy
from app.services.alarms import raise_stale_alarms
from app.services.retention import RetentionPolicy, prune
from app.worker.heartbeat import Heartbeat
from app.worker.webhook_delivery import DeliveryPolicy, DeliveryThread

log = logging.getLogger("valve_health.worker")

FitFunction = Callable[[ValveParams], SurrogateFit]
STALE_SCAN_S = 5.0  # how often the loop raises the alarms of valves whose telemetry turned stale


def default_worker_id() -> str:
    return f"{socket.gethostname()}:{os.getpid()}:{threading.get_ident()}"


class _LeaseKeeper:
    """Renews a job's lease every third of it while the fit runs, so a fit longer than the lease
    is not taken for abandoned; notes when the lease was lost anyway (database away too long)."""

    def __init__(self, db: Database, job_id: int, worker_id: str, lease_s: float) -> None:
        self.lost = False
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, args=(db, job_id, worker_id, lease_s / 3),
                                        name=f"lease-{job_id}", daemon=True)

    def _run(self, db: Database, job_id: int, worker_id: str, every_s: float) -> None:
        while not self._stop.wait(every_s):
            try:
                with db.write() as session:
                    if not jobs_repo.renew_lease(session, job_id, worker_id=worker_id):
                        self.lost = True
                        return
            except Exception:  # the database is briefly away: the next renewal may get through
                log.warning("refit job %s: lease renewal failed", job_id, exc_info=True)

    def __enter__(self) -> "_LeaseKeeper":
        self._thread.start()
        return self

    def __exit__(self, *_exc) -> None:
        self._stop.set()
        self._thread.join()


def run_once(db: Database, *, worker_id: str | None = None, lease_s: float = 1800.0, max_attempts: int = 3,
             fit: FitFunction = fit_surrogate) -> int | None:
    """Process one job; returns its id, or None when the queue is empty."""
    worker_id = worker_id or default_worker_id()
    with db.write() as session:
        job = jobs_repo.claim_next(session, worker_id=worker_id, lease_s=lease_s)
        if job is None:
            return None
        job_id, model_id, version = job.id, job.model_id, job.model_version
        model = models_repo.get(session, model_id)
        surrogate = models_repo.get_surrogate(session, model_id, version)
        if model is None or surrogate is None or model.version > version:
            # a newer version was queued after this job: fitting this one would be wasted work
            jobs_repo.finish(session, job_id, status="superseded")
            if surrogate is not None and surrogate.status in ("pending", "fitting"):
                models_repo.set_surrogate_status(
                    session, surrogate.id, "failed",
                    message=f"superseded by version {model.version if model else '?'} before it was fitted")
            return job_id
        if job.attempts > max_attempts:
            started = job.attempts - 1
            reason = (f"the fit was started {started} time{'s' if started != 1 else ''} and never finished "
                      f"(its worker died or stalled past the {lease_s:g} s lease each time); not retried")
            jobs_repo.finish(session, job_id, status="failed", error=reason)
            models_repo.set_surrogate_status(session, surrogate.id, "failed", message=reason)
            log.warning("refit job %s: model %s version %s failed: %s", job_id, model_id, version, reason)
            return job_id
        surrogate_id = surrogate.id
        params_dict = dict(model.params)
        models_repo.set_surrogate_status(session, surrogate_id, "fitting",
                                         message=f"fitting by {worker_id} (attempt {job.attempts})")

    log.info("refit job %s: fitting model %s version %s", job_id, model_id, version)
    with _LeaseKeeper(db, job_id, worker_id, lease_s):
        try:
            result = fit(ValveParams(**params_dict))
        except (PrognosticsError, ArithmeticError, ValueError) as exc:
            result = exc
    if isinstance(result, Exception):
        status, error = "failed", "".join(traceback.format_exception(result, limit=5))
        fields = {"message": f"fit raised {type(result).__name__}: {result}"}
    else:
        d = result.to_dict()
        status, error = ("ready", None) if result.success else ("failed", d["message"])
        fields = {"fit": d, "coefficients": d["coefficients"], "domain": d["domain"], "message": d["message"],
                  "max_rel_error": d["max_rel_error"], "rms_rel_error": d["rms_rel_error"]}
    with db.write() as session:
        # only while the job is still ours: after a lost lease another worker owns the version
        if not jobs_repo.finish(session, job_id, status="done" if status == "ready" else "failed",
                                error=error, worker_id=worker_id):
            log.warning("refit job %s: lease lost to another worker; result of this fit dropped", job_id)
            return job_id
        models_repo.set_surrogate_status(session, surrogate_id, status, **fields)
        replays = 0
        if status == "ready":  # the valves estimated under older versions are replayed under this one
            replays = replay_service.enqueue_for_model(session, model_id=model_id, model_version=version)
    if replays:
        log.info("model %s version %s: %d valves queued for replay", model_id, version, replays)
    log.info("refit job %s: model %s version %s %s (%s)", job_id, model_id, version, status, fields["message"])
    return job_id


def _prune(db: Database, retention: RetentionPolicy) -> None:
    try:
        report = prune(db, policy=retention)
    except Exception:  # a database hiccup: the next period tries again
        log.exception("pruning raw telemetry failed")
        return
    if report.batches:
        log.info("pruned %d raw batches (%d samples) of %d valves into %d minute rollups",
                 report.batches, report.samples, report.valves, report.minutes)


def _raise_stale(db: Database) -> None:
    try:
        raised = raise_stale_alarms(db)
    except Exception:  # a database hiccup: the next scan tries again
        log.exception("raising stale-telemetry alarms failed")
        return
    if raised:
        log.info("raised %d stale-telemetry alarms", raised)


def _replay(db: Database, worker_id: str, policy: ReplayPolicy, stop: threading.Event) -> int | None:
    try:
        return replay_service.run_next(db, worker_id=worker_id, policy=policy, stop=stop)
    except Exception:  # a database hiccup: the checkpoint and the lease recover the replay
        log.exception("replay failed")
        return None


def run_forever(db: Database, *, stop: threading.Event, poll_s: float = 1.0, lease_s: float = 1800.0,
                max_attempts: int = 3, worker_id: str | None = None, fit: FitFunction = fit_surrogate,
                retention: RetentionPolicy | None = None, webhooks: DeliveryPolicy | None = None,
                heartbeat_s: float = 10.0, replay: ReplayPolicy | None = None) -> None:
    """Poll until ``stop`` is set; drains the queue before sleeping. With ``retention``, prunes
    raw telemetry at start and every ``retention.interval_s`` between jobs; raises stale-telemetry
    alarms every ``STALE_SCAN_S``. With ``webhooks``, delivers the webhook outbox in a thread of
    its own meanwhile. Writes the worker's heartbeat row every ``heartbeat_s`` meanwhile
    (app/worker/heartbeat.py). Replays (``replay``, the default policy when None) run when no fit
    is queued."""
    replay = replay or ReplayPolicy()
    worker_id = worker_id or default_worker_id()
    log.info("refit worker %s started", worker_id)
    delivery = DeliveryThread(db, webhooks, stop=stop, worker_id=worker_id) if webhooks is not None else None
    if delivery is not None:
        delivery.start()
    with Heartbeat(db, worker_id, heartbeat_s):
        _poll(db, stop=stop, poll_s=poll_s, lease_s=lease_s, max_attempts=max_attempts, worker_id=worker_id,
              fit=fit, retention=retention, replay=replay)
    if delivery is not None:
        delivery.join()
    log.info("refit worker %s stopped", worker_id)


def _poll(db: Database, *, stop: threading.Event, poll_s: float, lease_s: float, max_attempts: int,
          worker_id: str, fit: FitFunction, retention: RetentionPolicy | None, replay: ReplayPolicy) -> None:
    next_prune = next_stale = time.monotonic()
    while not stop.is_set():
        if time.monotonic() >= next_stale:
            _raise_stale(db)
            next_stale = time.monotonic() + STALE_SCAN_S
        if retention is not None and time.monotonic() >= next_prune:
            _prune(db, retention)
            next_prune = time.monotonic() + retention.interval_s
        try:
            job_id = run_once(db, worker_id=worker_id, lease_s=lease_s, max_attempts=max_attempts, fit=fit)
        except Exception:  # keep the loop alive on database hiccups; the job lease recovers it
            log.exception("refit worker iteration failed")
            job_id = None
        if job_id is None:
            job_id = _replay(db, worker_id, replay, stop)
        if job_id is None:
            stop.wait(poll_s)


class WorkerThread:
    """The worker run inside the API process (``valve-health serve`` without --no-worker)."""

    def __init__(self, db: Database, *, poll_s: float, lease_s: float, max_attempts: int = 3,
                 retention: RetentionPolicy | None = None, webhooks: DeliveryPolicy | None = None,
                 heartbeat_s: float = 10.0, replay: ReplayPolicy | None = None) -> None:
        self._stop = threading.Event()
        self._thread = threading.Thread(
            target=run_forever, name="refit-worker", daemon=True,
            kwargs={"db": db, "stop": self._stop, "poll_s": poll_s, "lease_s": lease_s,
                    "max_attempts": max_attempts, "retention": retention, "webhooks": webhooks,
                    "heartbeat_s": heartbeat_s, "replay": replay})

    @classmethod
    def from_settings(cls, db: Database, settings) -> "WorkerThread":
        """The worker with the poll, lease, retention, webhook, heartbeat and replay settings."""
        return cls(db, poll_s=settings.worker_poll_s, lease_s=settings.job_lease_s,
                   max_attempts=settings.job_max_attempts, retention=RetentionPolicy.from_settings(settings),
                   webhooks=DeliveryPolicy.from_settings(settings), heartbeat_s=settings.worker_heartbeat_s,
                   replay=ReplayPolicy.from_settings(settings))

    def start(self) -> None:
        self._thread.start()

    def stop(self, timeout: float = 30.0) -> None:
        self._stop.set()
        self._thread.join(timeout)
