"""``valve-health worker``: the surrogate refit worker (and raw telemetry pruning) as its own process."""

from __future__ import annotations

import argparse
import signal
import threading

from app.cli.startup_checks import check_database, load_settings


def cmd_worker(args: argparse.Namespace) -> int:
    from app.db.engine import Database
    from app.services.replay import ReplayPolicy
    from app.services.retention import RetentionPolicy
    from app.worker import run_forever
    from app.worker.webhook_delivery import DeliveryPolicy

    from app import log_redaction

    log_redaction.install()
    settings = load_settings()
    check_database(settings.database_url)
    db = Database.from_settings(settings)
    stop = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.set())
    try:
        run_forever(db, stop=stop, poll_s=args.poll_s or settings.worker_poll_s,
                    lease_s=settings.job_lease_s, max_attempts=settings.job_max_attempts,
                    retention=RetentionPolicy.from_settings(settings), replay=ReplayPolicy.from_settings(settings),
                    webhooks=DeliveryPolicy.from_settings(settings), heartbeat_s=settings.worker_heartbeat_s)
    finally:
        db.dispose()
    return 0


def register(subparsers) -> None:
    worker = subparsers.add_parser("worker", help="run the surrogate refit worker as its own process")
    worker.add_argument("--poll-s", type=float, default=None, help="queue poll interval, s")
    worker.set_defaults(func=cmd_worker)
