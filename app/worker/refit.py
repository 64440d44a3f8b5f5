"""Refit loop: claim a job (short transaction) -> ``prognostics.fit_surrogate`` outside any
transaction -> store coefficients, domain and fit error and mark the version ready or failed.

Until a version's fit is ready, prognoses keep using the newest ready surrogate of the model.
The same loop prunes raw telemetry past its retention period (app/services/retention.py).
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
from app.services.retention import RetentionPolicy, prune

log = logging.getLogger("valve_health.worker")

FitFunction = Callable[[ValveParams], SurrogateFit]


def default_worker_id() -> str:
    return f"{socket.gethostname()}:{os.getpid()}:{threading.get_ident()}"


def run_once(db: Database, *, worker_id: str | None = None, lease_s: float = 1800.0,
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
        surrogate_id = surrogate.id
        params_dict = dict(model.params)
        models_repo.set_surrogate_status(session, surrogate_id, "fitting", message=f"fitting by {worker_id}")

    log.info("refit job %s: fitting model %s version %s", job_id, model_id, version)
    try:
        result = fit(ValveParams(**params_dict))
    except (PrognosticsError, ArithmeticError, ValueError) as exc:
        with db.write() as session:
            models_repo.set_surrogate_status(session, surrogate_id, "failed",
                                             message=f"fit raised {type(exc).__name__}: {exc}")
            jobs_repo.finish(session, job_id, status="failed", error=traceback.format_exc(limit=5))
        log.warning("refit job %s failed: %s", job_id, exc)
        return job_id

    d = result.to_dict()
    with db.write() as session:
        models_repo.set_surrogate_status(
            session, surrogate_id, "ready" if result.success else "failed",
            fit=d, coefficients=d["coefficients"], domain=d["domain"],
            max_rel_error=d["max_rel_error"], rms_rel_error=d["rms_rel_error"], message=d["message"])
        jobs_repo.finish(session, job_id, status="done" if result.success else "failed",
                         error=None if result.success else d["message"])
    log.info("refit job %s: model %s version %s %s (max rel error %.3g)", job_id, model_id, version,
             "ready" if result.success else "failed", d["max_rel_error"])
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


def run_forever(db: Database, *, stop: threading.Event, poll_s: float = 1.0, lease_s: float = 1800.0,
                worker_id: str | None = None, fit: FitFunction = fit_surrogate,
                retention: RetentionPolicy | None = None) -> None:
    """Poll until ``stop`` is set; drains the queue before sleeping. With ``retention``, prunes
    raw telemetry at start and every ``retention.interval_s`` between jobs."""
    worker_id = worker_id or default_worker_id()
    log.info("refit worker %s started", worker_id)
    next_prune = time.monotonic()
    while not stop.is_set():
        if retention is not None and time.monotonic() >= next_prune:
            _prune(db, retention)
            next_prune = time.monotonic() + retention.interval_s
        try:
            job_id = run_once(db, worker_id=worker_id, lease_s=lease_s, fit=fit)
        except Exception:  # keep the loop alive on database hiccups; the job lease recovers it
            log.exception("refit worker iteration failed")
            job_id = None
        if job_id is None:
            stop.wait(poll_s)
    log.info("refit worker %s stopped", worker_id)


class WorkerThread:
    """The worker run inside the API process (``valve-health serve`` without --no-worker)."""

    def __init__(self, db: Database, *, poll_s: float, lease_s: float,
                 retention: RetentionPolicy | None = None) -> None:
        self._stop = threading.Event()
        self._thread = threading.Thread(
            target=run_forever, name="refit-worker", daemon=True,
            kwargs={"db": db, "stop": self._stop, "poll_s": poll_s, "lease_s": lease_s,
                    "retention": retention})

    def start(self) -> None:
        self._thread.start()

    def stop(self, timeout: float = 30.0) -> None:
        self._stop.set()
        self._thread.join(timeout)
