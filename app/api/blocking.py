"""Blocking work off the event loop, and pre-encoded JSON responses for the ingestion routes.

Telemetry requests run their parse -> filter -> transaction in one dedicated thread pool
(``app.state.ingest_executor``, ``Settings.ingest_threads``): ``loop.run_in_executor`` costs
a few tens of microseconds, where anyio's ``to_thread`` (FastAPI's ``run_in_threadpool``,
with its capacity limiter and cancel scopes) costs several times that, which is a
measurable share of a 600-sample request. ``IngestAdmission`` bounds the telemetry queued for
that pool: past the bound a request is answered 429 at once instead of waiting behind the others.
"""

from __future__ import annotations

import asyncio
import contextvars
import os
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from typing import Any, TypeVar

import orjson
from fastapi import Request, Response

T = TypeVar("T")


def make_executor(threads: int) -> ThreadPoolExecutor:
    return ThreadPoolExecutor(max_workers=threads, thread_name_prefix="valve-health-ingest")


def make_prognostics_executor() -> ThreadPoolExecutor:
    """Threads for the filter loops and RUL draws of a request's valves, one per core (the
    compiled loops release the GIL); passed to ``prognostics.ingest_and_predict_many``."""
    return ThreadPoolExecutor(max_workers=max(1, os.cpu_count() or 1), thread_name_prefix="prognostics")


# as many threads as anyio's default limiter gives FastAPI's plain ``def`` endpoints
READ_THREADS = 40


def make_read_executor() -> ThreadPoolExecutor:
    return ThreadPoolExecutor(max_workers=READ_THREADS, thread_name_prefix="valve-health-read")


async def run_read(request: Request, fn: Callable[[], T]) -> T:
    """``fn()`` in the app's read pool, in a copy of the request's context (its log fields), as
    FastAPI runs a plain ``def`` endpoint: for ``GET /valves/{id}/prognosis``, which schedulers
    and dashboards poll, where the two anyio hops of a ``def`` endpoint (the endpoint, then the
    response's validation) cost more than its two queries (p50 0.88 -> 0.78 ms in process)."""
    context = contextvars.copy_context()
    return await asyncio.get_running_loop().run_in_executor(request.app.state.read_executor, context.run, fn)


async def run_blocking(request: Request, fn: Callable[[], T]) -> T:
    """``fn()`` in the app's ingestion pool; its exceptions propagate to the error handlers."""
    return await asyncio.get_running_loop().run_in_executor(request.app.state.ingest_executor, fn)


class JSONBytes(Response):
    """A JSON response encoded by orjson (numpy arrays and scalars included).

    Routes that return it skip FastAPI's response-model validation; their documents are built
    by code whose output the tests check against the declared response models.
    """

    media_type = "application/json"

    def render(self, content: Any) -> bytes:
        return orjson.dumps(content, option=orjson.OPT_SERIALIZE_NUMPY)


class IngestAdmission:
    """Telemetry body bytes admitted to the ingestion pool (queued or running). A request that
    would take the total past ``max_bytes`` is refused while any other is in; alone, any
    request within the body limit is admitted. Used only on the event loop."""

    RETRY_AFTER_S = 1

    def __init__(self, max_bytes: int) -> None:
        self.max_bytes = max_bytes
        self.queued_bytes = 0

    def admit(self, n_bytes: int) -> bool:
        if self.queued_bytes and self.queued_bytes + n_bytes > self.max_bytes:
            return False
        self.queued_bytes += n_bytes
        return True

    def release(self, n_bytes: int) -> None:
        self.queued_bytes -= n_bytes
