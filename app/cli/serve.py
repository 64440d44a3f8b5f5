"""``valve-health serve``: check the settings, the port and the database, apply migrations (once,
under a lock, while other processes and hosts wait), load the compiled kernels, serve the API:
in this process, or in ``--workers N`` processes under uvicorn's process manager sharing the
socket, with the refit worker in-process unless ``--no-worker``."""

from __future__ import annotations

import argparse
import gc
import logging
import os
import shutil
import tempfile

from app.cli.startup_checks import bind_port, bounded_integer, check_database, load_settings, port_number, safe_url

LOG_LEVELS = ("critical", "error", "warning", "info", "debug", "trace")
MULTIPROC_ENV = "PROMETHEUS_MULTIPROC_DIR"  # prometheus_client's own variable, read in every process
log = logging.getLogger("valve_health")


def cmd_serve(args: argparse.Namespace) -> int:
    import uvicorn

    from app.db.migrate import upgrade_once
    from app.observability import logs

    settings = load_settings(host=args.host, port=args.port)  # refuses an open API off loopback
    logs.configure(settings.log_format)
    sock = bind_port(settings.host, settings.port)  # a busy port fails before any migration
    try:
        check_database(settings.database_url)
        upgrade_once(settings.database_url,
                     on_wait=lambda: log.info("another process is migrating the database; waiting"))
        log.info("serving on %s:%d, database %s, API keys %s, %d API process%s, refit worker %s",
                 settings.host, settings.port, safe_url(settings.database_url),
                 "required" if settings.auth_enabled else "not required (open API, loopback only)",
                 args.workers, "" if args.workers == 1 else "es", "off" if args.no_worker else "in-process",
                 extra={"event": "startup", "database": safe_url(settings.database_url),
                        "keys_required": settings.auth_enabled, "workers": args.workers,
                        "refit_worker": not args.no_worker})
        json_logs = settings.log_format == "json"
        common = {"log_level": args.log_level, **({"log_config": None, "access_log": False} if json_logs else {})}
        if args.workers == 1:
            app = _served_app(settings, start_worker=not args.no_worker)
            uvicorn.Server(uvicorn.Config(app, host=settings.host, port=settings.port, **common)).run(sockets=[sock])
        else:
            _serve_processes(settings, sock, args, common)
    finally:
        sock.close()
    return 0


def _served_app(settings, *, start_worker: bool):
    from app.main import create_app
    from app.services.warmup import warm_up_service

    log.info("compiled kernels ready in %.1f s", warm_up_service())
    app = create_app(settings, start_worker=start_worker)
    # Everything loaded so far (libraries, compiled kernels, the app) lives as long as the
    # process: keep it out of the cyclic collector's full passes, which otherwise walk it
    # every few large requests (tens of ms each).
    gc.collect()
    gc.freeze()
    # A fleet request allocates ~15,000 containers that reference counting frees; at the default
    # threshold (700) each paid ~20 young-generation passes (~2.5 ms, 2% of its time). Cycles
    # are still collected, after 20,000 allocations instead of 700.
    gc.set_threshold(20_000, 20, 50)
    return app


def worker_process_app():
    """The app of one of ``--workers N`` processes (uvicorn imports it by name in each)."""
    from app.cli import configure_logging
    from app.observability import logs
    from app.settings import get_settings

    settings = get_settings()
    configure_logging()
    logs.configure(settings.log_format)
    return _served_app(settings, start_worker=False)


def _serve_processes(settings, sock, args, common: dict) -> None:
    """N API processes (uvicorn's Multiprocess, which restarts one that dies) sharing ``sock``
    and, for /metrics, a prometheus_client multiprocess folder; the refit worker runs here."""
    import uvicorn
    from uvicorn.supervisors import Multiprocess

    metrics_dir = settings.metrics_dir or tempfile.mkdtemp(prefix="valve-health-metrics-")
    os.makedirs(metrics_dir, exist_ok=True)
    for name in os.listdir(metrics_dir):  # a previous run's figures are not this run's
        if name.endswith(".db"):
            os.remove(os.path.join(metrics_dir, name))
    # the processes read their settings from the environment, with the command line's applied
    os.environ.update({MULTIPROC_ENV: metrics_dir, "VALVE_HEALTH_HOST": settings.host,
                       "VALVE_HEALTH_PORT": str(settings.port)})
    worker = None
    if not args.no_worker:
        from app.db.engine import Database
        from app.worker import WorkerThread

        db = Database.from_settings(settings)
        worker = WorkerThread.from_settings(db, settings)
        worker.start()
    config = uvicorn.Config("app.cli.serve:worker_process_app", factory=True, host=settings.host,
                            port=settings.port, workers=args.workers, **common)
    try:
        Multiprocess(config, sockets=[sock]).run()
    finally:
        if worker is not None:
            worker.stop()
            db.dispose()
        if not settings.metrics_dir:
            shutil.rmtree(metrics_dir, ignore_errors=True)


def register(subparsers) -> None:
    serve = subparsers.add_parser("serve", help="apply migrations and serve the API (with the refit worker)")
    serve.add_argument("--host", default=None, help="bind address (default VALVE_HEALTH_HOST or 127.0.0.1)")
    serve.add_argument("--port", type=port_number, default=None, help="port 1-65535 (default VALVE_HEALTH_PORT or 8000)")
    serve.add_argument("--workers", type=bounded_integer(1, 64), default=1,
                       help="API processes sharing the port (uvicorn's process manager; default 1)")
    serve.add_argument("--no-worker", action="store_true", help="do not run the refit worker in-process")
    serve.add_argument("--log-level", default="info", choices=LOG_LEVELS)
    serve.set_defaults(func=cmd_serve)
