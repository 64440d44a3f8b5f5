"""``valve-health serve``: check the settings, the port and the database, apply migrations,
load the compiled kernels, serve the API (with the refit worker in-process unless ``--no-worker``)."""

from __future__ import annotations

import argparse
import gc
import logging

from app.cli.startup_checks import bind_port, check_database, load_settings, port_number

LOG_LEVELS = ("critical", "error", "warning", "info", "debug", "trace")


def cmd_serve(args: argparse.Namespace) -> int:
    import uvicorn

    from app.db.migrate import upgrade
    from app.main import create_app

    settings = load_settings(host=args.host, port=args.port)  # refuses an open API off loopback
    sock = bind_port(settings.host, settings.port)  # a busy port fails before any migration
    try:
        check_database(settings.database_url)
        upgrade(settings.database_url)
        from prognostics.warmup import warm_up

        logging.getLogger("valve_health").info("compiled kernels ready in %.1f s", warm_up())
        app = create_app(settings, start_worker=not args.no_worker)
        # Everything loaded so far (libraries, compiled kernels, the app) lives as long as the
        # process: keep it out of the cyclic collector's full passes, which otherwise walk it
        # every few large requests (tens of ms each).
        gc.collect()
        gc.freeze()
        config = uvicorn.Config(app, host=settings.host, port=settings.port, log_level=args.log_level)
        uvicorn.Server(config).run(sockets=[sock])
    finally:
        sock.close()
    return 0


def register(subparsers) -> None:
    serve = subparsers.add_parser("serve", help="apply migrations and serve the API (with the refit worker)")
    serve.add_argument("--host", default=None, help="bind address (default VALVE_HEALTH_HOST or 127.0.0.1)")
    serve.add_argument("--port", type=port_number, default=None, help="port 1-65535 (default VALVE_HEALTH_PORT or 8000)")
    serve.add_argument("--no-worker", action="store_true", help="do not run the refit worker in-process")
    serve.add_argument("--log-level", default="info", choices=LOG_LEVELS)
    serve.set_defaults(func=cmd_serve)
