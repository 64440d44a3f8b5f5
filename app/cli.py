"""``valve-health`` command line: serve, worker, migrate, demo (and evaluate, see below)."""

from __future__ import annotations

import argparse
import gc
import logging
import signal
import sys
import threading

from app.settings import Settings, UnsafeSettingsError, get_settings


def _settings(args: argparse.Namespace) -> Settings:
    settings = get_settings()
    update = {k: getattr(args, k) for k in ("host", "port") if getattr(args, k, None) is not None}
    return settings.model_copy(update=update) if update else settings


def cmd_serve(args: argparse.Namespace) -> int:
    import uvicorn

    from app.main import create_app
    from app.db.migrate import upgrade

    settings = _settings(args)
    try:
        settings.check_safe_to_serve()
    except UnsafeSettingsError as exc:
        print(f"valve-health serve: {exc}", file=sys.stderr)
        return 2
    upgrade(settings.database_url)
    from prognostics.warmup import warm_up

    logging.getLogger("valve_health").info("compiled kernels ready in %.1f s", warm_up())
    app = create_app(settings, start_worker=not args.no_worker)
    # Everything loaded so far (libraries, compiled kernels, the app) lives as long as the
    # process: keep it out of the cyclic collector's full passes, which otherwise walk it
    # every few large requests (tens of ms each).
    gc.collect()
    gc.freeze()
    uvicorn.run(app, host=settings.host, port=settings.port, log_level=args.log_level)
    return 0


def cmd_worker(args: argparse.Namespace) -> int:
    from app.db.engine import Database
    from app.worker import run_forever

    settings = get_settings()
    db = Database.from_url(settings.database_url, sqlite_busy_timeout_ms=settings.sqlite_busy_timeout_ms)
    stop = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.set())
    try:
        run_forever(db, stop=stop, poll_s=args.poll_s or settings.worker_poll_s,
                    lease_s=settings.job_lease_s)
    finally:
        db.dispose()
    return 0


def cmd_migrate(args: argparse.Namespace) -> int:
    from app.db.migrate import downgrade, upgrade

    settings = get_settings()
    if args.downgrade:
        downgrade(settings.database_url, args.downgrade)
    else:
        upgrade(settings.database_url, args.revision)
    return 0


def cmd_demo(args: argparse.Namespace) -> int:
    from app.demo import run_demo

    return run_demo(valves=args.valves, speed=args.speed, port=args.port, database=args.database,
                    batch_s=args.batch_s, exit_when_done=args.exit_when_done,
                    max_usage_s=args.max_usage_s, seed=args.seed)


def add_evaluate_command(subparsers) -> None:
    """Hook for the integrator's ``evaluate`` subcommand (app/evaluation_cli.py, if present)."""
    try:
        from app import evaluation_cli
    except ImportError:
        return
    evaluation_cli.register(subparsers)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="valve-health", description="Prognostics service for rotary valve actuators.")
    sub = parser.add_subparsers(dest="command", required=True)

    serve = sub.add_parser("serve", help="apply migrations and serve the API (with the refit worker)")
    serve.add_argument("--host", default=None, help="bind address (default VALVE_HEALTH_HOST or 127.0.0.1)")
    serve.add_argument("--port", type=int, default=None, help="port (default VALVE_HEALTH_PORT or 8000)")
    serve.add_argument("--no-worker", action="store_true", help="do not run the refit worker in-process")
    serve.add_argument("--log-level", default="info")
    serve.set_defaults(func=cmd_serve)

    worker = sub.add_parser("worker", help="run the surrogate refit worker as its own process")
    worker.add_argument("--poll-s", type=float, default=None, help="queue poll interval, s")
    worker.set_defaults(func=cmd_worker)

    migrate = sub.add_parser("migrate", help="upgrade the database schema (Alembic)")
    migrate.add_argument("--revision", default="head")
    migrate.add_argument("--downgrade", metavar="REVISION", default=None, help="downgrade to REVISION instead")
    migrate.set_defaults(func=cmd_migrate)

    demo = sub.add_parser("demo", help="serve on SQLite and stream a simulated fleet through the API")
    demo.add_argument("--valves", type=int, default=12, help="fleet size (>= 1, default 12)")
    demo.add_argument("--speed", type=float, default=200.0, help="simulated seconds per wall second")
    demo.add_argument("--batch-s", type=float, default=1.0, help="wall seconds between fleet posts")
    demo.add_argument("--port", type=int, default=8000)
    demo.add_argument("--database", default="valve_health_demo.db", help="SQLite file (recreated)")
    demo.add_argument("--max-usage-s", type=float, default=None, help="stop each stream after this much time")
    demo.add_argument("--seed", type=int, default=2015)
    demo.add_argument("--exit-when-done", action="store_true", help="stop serving when the fleet is done")
    demo.set_defaults(func=cmd_demo)

    add_evaluate_command(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(levelname)s %(name)s: %(message)s")
    logging.getLogger("alembic").setLevel(logging.WARNING)  # its per-plugin start-up lines bury the URL
    logging.getLogger("httpx").setLevel(logging.WARNING)  # the demo client logs every request
    args = build_parser().parse_args(argv)
    return int(args.func(args) or 0)


if __name__ == "__main__":
    sys.exit(main())
