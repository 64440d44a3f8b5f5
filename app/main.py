"""``create_app()``: routers, error handlers and the lifespan (database, optional refit worker)."""

from __future__ import annotations

import logging
from collections.abc import AsyncIterator
from contextlib import asynccontextmanager

from fastapi import FastAPI
from fastapi_offline import FastAPIOffline

from app import log_redaction
from app.api import errors, openapi
from app.api.auth import FailedKeyLimiter
from app.api.blocking import IngestAdmission, make_executor, make_prognostics_executor, make_read_executor
from app.api.ingest_fast_path import IngestFastPath
from app.api.request_guard import RequestGuard
from app.api.routes import alarms, dashboard_data, health, maintenance, metrics, models, scorecard, telemetry, valves, ws
from app.api.routes import webhooks as webhook_routes
from app.dashboard import install as install_dashboard
from app.db.checkpointer import WalCheckpointer
from app.db.engine import Database
from app.events import EventHub
from app.observability import logs
from app.observability import metrics as service_metrics
from app.observability.requests import RequestObserver
from app.settings import Settings, get_settings

API_PREFIX = "/api/v1"
log = logging.getLogger("valve_health")


def create_app(settings: Settings | None = None, *, start_worker: bool = False,
               apply_migrations: bool = False) -> FastAPI:
    """The ASGI app. ``serve`` passes ``start_worker``/``apply_migrations``; tests leave them off."""
    settings = settings or get_settings()
    settings.check_safe_to_serve()  # Settings refuses these at validation; a model_copy skips it
    logs.configure(settings.log_format)
    log_redaction.install()

    @asynccontextmanager
    async def lifespan(app: FastAPI) -> AsyncIterator[None]:
        if apply_migrations:
            from app.db.migrate import upgrade

            upgrade(settings.database_url)
        background_checkpoints = settings.sqlite_checkpoint_s > 0
        db = Database.from_settings(settings, sqlite_autocheckpoint=not background_checkpoints)
        service_metrics.watch_pool(db.engine)
        checkpointer = None
        if db.dialect == "sqlite" and background_checkpoints:
            checkpointer = WalCheckpointer(db.engine, settings.sqlite_checkpoint_s)
            checkpointer.start()
        app.state.db = db
        app.state.ingest_executor = make_executor(settings.ingest_threads)
        app.state.prognostics_executor = make_prognostics_executor()
        app.state.read_executor = make_read_executor()
        app.state.events = EventHub(db)  # live prognoses for the WebSocket, from any process
        await app.state.events.start()
        worker = None
        if start_worker:
            from app.worker import WorkerThread

            worker = WorkerThread.from_settings(db, settings)
            worker.start()
        try:
            yield
        finally:
            if worker is not None:
                worker.stop()
            await app.state.events.stop()
            app.state.ingest_executor.shutdown(wait=True)
            app.state.prognostics_executor.shutdown(wait=True)
            app.state.read_executor.shutdown(wait=True)
            if checkpointer is not None:
                checkpointer.stop()
            db.dispose()
            service_metrics.process_exited()

    # /docs (Swagger UI) and /redoc with their scripts served by the app: no CDN, works offline
    app = FastAPIOffline(
        static_url="/static/api-docs",
        title="valve-health",
        version="0.1.0",
        summary="Fleet prognostics for rotary valve actuators: telemetry in, RUL/EOL out.",
        lifespan=lifespan,
    )
    app.state.settings = settings
    app.state.failed_keys = FailedKeyLimiter(settings.auth_failures_per_minute)
    app.state.ingest_admission = IngestAdmission(settings.max_queued_ingest_bytes)
    # innermost of the three: telemetry POSTs pass the guard and the observer like any request
    app.add_middleware(IngestFastPath, fastapi_app=app)
    app.add_middleware(RequestGuard, settings=settings, limiter=app.state.failed_keys)
    # outermost: request ids, latency and (JSON logs) the access line of every answer
    app.add_middleware(RequestObserver, on_finish=logs.access_line if settings.log_format == "json" else None)
    errors.register(app)
    hot: list = []  # the telemetry router's routes
    for router, prefix in ((health.router, ""), (metrics.router, ""), (models.router, API_PREFIX),
                           (valves.router, API_PREFIX), (telemetry.router, API_PREFIX),
                           (maintenance.router, API_PREFIX), (scorecard.router, API_PREFIX),
                           (dashboard_data.router, API_PREFIX), (ws.router, API_PREFIX),
                           (alarms.router, API_PREFIX), (webhook_routes.router, API_PREFIX)):
        before = len(app.router.routes)
        app.include_router(router, prefix=prefix)
        if router is telemetry.router:
            hot = app.router.routes[before:]
    install_dashboard(app)
    # the OpenAPI document lists the routes in the order above; requests are matched against
    # the telemetry routes first: routing tries the routes in order, and the ones before the
    # telemetry router cost the most frequent request ~0.1 ms. No other route matches a
    # telemetry path (tests/app/api/test_routing.py), so every request reaches the same route.
    openapi.install(app, routes=list(app.router.routes))
    app.router.routes[:] = [*hot, *(r for r in app.router.routes if all(r is not h for h in hot))]
    return app
