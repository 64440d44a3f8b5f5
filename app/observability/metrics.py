"""The service's Prometheus metrics (official ``prometheus_client``).

Counters, histograms and gauges that one process observes (requests, ingestion, filter time,
WebSocket clients, its connection pool) are aggregated over every API process of a host by the
client's multiprocess mode when ``PROMETHEUS_MULTIPROC_DIR`` is set (``valve-health serve``
sets it for ``--workers N``). What the database already knows for the whole fleet (valves by
status, prognosis age, refit jobs by outcome and duration) is read from it at scrape time, so
every process answers the same and the refit worker needs no endpoint of its own.
"""

from __future__ import annotations

import os
from collections.abc import Iterator
from datetime import datetime

from prometheus_client import (
    CONTENT_TYPE_LATEST, REGISTRY, CollectorRegistry, Counter, Gauge, Histogram, generate_latest,
)
from prometheus_client.core import CounterMetricFamily, GaugeMetricFamily, HistogramMetricFamily, Metric
from prometheus_client.multiprocess import MultiProcessCollector, mark_process_dead
from prometheus_client.registry import Collector
from sqlalchemy import Engine, event

MULTIPROC_ENV = "PROMETHEUS_MULTIPROC_DIR"
NAMESPACE = "valve_health"

HTTP_REQUEST_DURATION = Histogram(
    "http_request_duration_seconds", "HTTP request latency by route template, method and status",
    ["route", "method", "status"], namespace=NAMESPACE,
    buckets=(0.001, 0.0025, 0.005, 0.01, 0.025, 0.05, 0.1, 0.25, 0.5, 1.0, 2.5, 5.0, 10.0))
TELEMETRY_BATCHES = Counter(
    "telemetry_batches_total", "Telemetry batches by outcome (accepted, duplicate, rejected) and rejection reason",
    ["outcome", "reason"], namespace=NAMESPACE)
TELEMETRY_SAMPLES = Counter(
    "telemetry_samples_total", "Telemetry samples by outcome and rejection reason (rejected: those parsed)",
    ["outcome", "reason"], namespace=NAMESPACE)
FILTER_SECONDS_PER_SAMPLE = Histogram(
    "filter_seconds_per_sample", "Filter and prediction time per sample, one observation per request",
    namespace=NAMESPACE,
    buckets=(1e-7, 2.5e-7, 5e-7, 1e-6, 2.5e-6, 5e-6, 1e-5, 2.5e-5, 5e-5, 1e-4, 1e-3, 1e-2))
WEBSOCKET_CLIENTS = Gauge("websocket_clients", "Live WebSocket clients", namespace=NAMESPACE,
                          multiprocess_mode="livesum")
DB_POOL_IN_USE = Gauge("database_connections_in_use", "Pooled database connections checked out",
                       namespace=NAMESPACE, multiprocess_mode="livesum")
DB_POOL_OPEN = Gauge("database_connections_open", "Database connections open in the pool (in use or idle)",
                     namespace=NAMESPACE, multiprocess_mode="livesum")

REFIT_DURATION_BUCKETS = (0.1, 0.5, 1.0, 2.5, 5.0, 10.0, 30.0, 60.0, 300.0, 1800.0)


def record_batches(outcome: str, batches: int, samples: int, reason: str = "") -> None:
    if batches:
        TELEMETRY_BATCHES.labels(outcome, reason).inc(batches)
    if samples:
        TELEMETRY_SAMPLES.labels(outcome, reason).inc(samples)


def observe_filter(seconds: float, samples: int) -> None:
    if samples > 0:
        FILTER_SECONDS_PER_SAMPLE.observe(seconds / samples)


def watch_pool(engine: Engine) -> None:
    """Keep the pool gauges of this process current from the engine's pool events."""
    for name, gauge, step in (("connect", DB_POOL_OPEN, 1), ("close", DB_POOL_OPEN, -1),
                              ("checkout", DB_POOL_IN_USE, 1), ("checkin", DB_POOL_IN_USE, -1)):
        event.listen(engine, name, lambda *_args, gauge=gauge, step=step: gauge.inc(step))


class FleetCollector(Collector):
    """Fleet-wide figures read from the database at scrape time (see the module docstring)."""

    def __init__(self, read_fleet) -> None:
        self._read_fleet = read_fleet  # () -> FleetFigures, or raises when the database is away

    def collect(self) -> Iterator[Metric]:
        up = GaugeMetricFamily(f"{NAMESPACE}_database_up", "1 when the scrape could read the database")
        try:
            figures = self._read_fleet()
        except Exception:
            up.add_metric([], 0)
            yield up
            return
        up.add_metric([], 1)
        yield up
        valves = GaugeMetricFamily(f"{NAMESPACE}_valves", "Registered valves by prognosis status", labels=["status"])
        for status, count in sorted(figures.valves_by_status.items()):
            valves.add_metric([status], count)
        yield valves
        age = GaugeMetricFamily(f"{NAMESPACE}_oldest_prognosis_age_seconds",
                                "Age of the oldest latest-prognosis over the valves that have one")
        if figures.oldest_prognosis_at is not None:
            age.add_metric([], max(0.0, (figures.now - figures.oldest_prognosis_at).total_seconds()))
        yield age
        jobs = CounterMetricFamily(f"{NAMESPACE}_refit_jobs", "Finished surrogate refit jobs by outcome",
                                   labels=["outcome"])
        for outcome in ("done", "failed", "superseded"):
            jobs.add_metric([outcome], figures.jobs_by_status.get(outcome, 0))
        yield jobs
        waiting = GaugeMetricFamily(f"{NAMESPACE}_refit_jobs_open", "Refit jobs queued or running", labels=["status"])
        for status in ("queued", "running"):
            waiting.add_metric([status], figures.jobs_by_status.get(status, 0))
        yield waiting
        yield _histogram(f"{NAMESPACE}_refit_job_duration_seconds",
                         "Claim-to-finish time of finished refit jobs", figures.refit_durations_s,
                         REFIT_DURATION_BUCKETS)


def _histogram(name: str, documentation: str, values: list[float], bounds: tuple[float, ...]) -> Metric:
    counts, buckets = sorted(values), []
    for bound in (*bounds, float("inf")):
        buckets.append((_bound(bound), sum(1 for v in counts if v <= bound)))
    family = HistogramMetricFamily(name, documentation)
    family.add_metric([], buckets, sum_value=sum(counts))
    return family


def _bound(value: float) -> str:
    return "+Inf" if value == float("inf") else repr(float(value))


class FleetFigures:
    def __init__(self, *, now: datetime, valves_by_status: dict[str, int], oldest_prognosis_at: datetime | None,
                 jobs_by_status: dict[str, int], refit_durations_s: list[float]) -> None:
        self.now = now
        self.valves_by_status = valves_by_status
        self.oldest_prognosis_at = oldest_prognosis_at
        self.jobs_by_status = jobs_by_status
        self.refit_durations_s = refit_durations_s


def exposition(fleet: Collector) -> tuple[bytes, str]:
    """The text format of every metric: this process's (in multiprocess mode, those of every
    process of the host) followed by the fleet's from the database."""
    if os.environ.get(MULTIPROC_ENV):
        local = CollectorRegistry(auto_describe=False)
        MultiProcessCollector(local)
    else:
        local = REGISTRY
    fleet_registry = CollectorRegistry(auto_describe=False)
    fleet_registry.register(fleet)
    return generate_latest(local) + generate_latest(fleet_registry), CONTENT_TYPE_LATEST


def process_exited(pid: int | None = None) -> None:
    """Drop a finished process's live gauges from the multiprocess files."""
    if os.environ.get(MULTIPROC_ENV):
        mark_process_dead(pid or os.getpid())


class IngestTally:
    """What one telemetry request did, for the batch and sample counters: the route notes the
    parsed batches and their results, or the error that rejected the request."""

    def __init__(self) -> None:
        self.batches: list = []  # ParsedBatch, once the body parsed

    def parsed(self, batches: list) -> None:
        self.batches = batches

    def applied(self, results: list[dict]) -> None:
        for outcome in ("accepted", "duplicate"):
            done = [b for b, r in zip(self.batches, results) if bool(r["duplicate"]) == (outcome == "duplicate")]
            record_batches(outcome, len(done), sum(b.n for b in done))

    def rejected(self, exc: BaseException) -> None:
        """A rejected request counts its parsed batches (one when the body did not parse)."""
        record_batches("rejected", max(1, len(self.batches)), sum(b.n for b in self.batches),
                       rejection_reason(exc))


def rejection_reason(exc: BaseException) -> str:
    from app.db.unavailable import is_unavailable
    from app.errors import InvalidInput, NotFound, PayloadTooLarge, StaleBatch

    for cls, reason in ((NotFound, "unknown_valve"), (StaleBatch, "stale"), (PayloadTooLarge, "too_large"),
                        (InvalidInput, "invalid")):
        if isinstance(exc, cls):
            return reason
    code = getattr(exc, "status_code", None)
    if code is not None:
        return {401: "unauthorized", 403: "forbidden", 413: "too_large", 422: "invalid", 429: "queue_full"}.get(
            code, f"http_{code}")
    return "database_unavailable" if is_unavailable(exc) else "error"
