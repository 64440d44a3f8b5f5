"""``valve-health serve``: apply migrations, load the compiled kernels, serve the API (with the
refit worker in-process unless ``--no-worker``)."""

from __future__ import annotations

import argparse
import gc
import logging
import sys

from app.settings import Settings, UnsafeSettingsError, get_settings


def _settings(args: argparse.Namespace) -> Settings:
    """The settings with ``--host``/``--port`` applied, validated again (which refuses an open
    API off loopback)."""
    settings = get_settings()
    update = {k: getattr(args, k) for k in ("host", "port") if getattr(args, k, None) is not None}
    return Settings.model_validate({**settings.model_dump(), **update}) if update else settings


def cmd_serve(args: argparse.Namespace) -> int:
    import uvicorn

    from app.db.migrate import upgrade
    from app.main import create_app

    try:
        settings = _settings(args)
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


def register(subparsers) -> None:
    serve = subparsers.add_parser("serve", help="apply migrations and serve the API (with the refit worker)")
    serve.add_argument("--host", default=None, help="bind address (default VALVE_HEALTH_HOST or 127.0.0.1)")
    serve.add_argument("--port", type=int, default=None, help="port (default VALVE_HEALTH_PORT or 8000)")
    serve.add_argument("--no-worker", action="store_true", help="do not run the refit worker in-process")
    serve.add_argument("--log-level", default="info")
    serve.set_defaults(func=cmd_serve)
