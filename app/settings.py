"""The one typed settings object of the service; the only reader of ``VALVE_HEALTH_*`` variables."""

from __future__ import annotations

import hashlib
import ipaddress
import re
from collections.abc import Mapping
from functools import lru_cache
from types import MappingProxyType
from typing import Literal

from pydantic import Field, field_validator, model_validator
from pydantic_settings import BaseSettings, SettingsConfigDict

Role = Literal["admin", "ingest", "read", "metrics"]
# metrics: GET /metrics only (a scraper's key), see docs/operations.md
ROLES: tuple[str, ...] = ("admin", "ingest", "read", "metrics")

DEFAULT_DATABASE_URL = "sqlite:///./valve_health.db"
MIN_API_KEY_LENGTH = 16  # characters; a shorter key is refused at start
# an entry of VALVE_HEALTH_WEBHOOK_HOSTS: a DNS name, an IPv4 address or a bracketed IPv6 address
WEBHOOK_HOST_RE = re.compile(r"[A-Za-z0-9](?:[A-Za-z0-9.-]{0,252})|\[[0-9A-Fa-f:.]+\]")


class UnsafeSettingsError(RuntimeError):
    """The settings would expose the service unsafely (e.g. an open API on a public address)."""


MAX_KEY_NAME_LENGTH = 64


def _key_entries(spec: str, min_length: int) -> list[tuple[str, str, str | None]]:
    """``"key:role[:name],..."`` -> [(key, role, name or None)]; the message of an error names
    the bad entry by its position and role, never the key."""
    entries: list[tuple[str, str, str | None]] = []
    for position, raw in enumerate(spec.split(",")):
        entry = raw.strip()
        if not entry:
            continue
        key, sep, role = entry.rpartition(":")
        name: str | None = None
        if sep and role.strip() not in ROLES:  # key:role:name
            head, sep2, named_role = key.rpartition(":")
            if sep2 and head.strip() and named_role.strip() in ROLES:
                key, role, name = head, named_role, role.strip()
                if not name or len(name) > MAX_KEY_NAME_LENGTH or not name.isprintable():
                    raise ValueError(f"API key entry {position} (role {role.strip()!r}) has a name that is "
                                     f"empty, longer than {MAX_KEY_NAME_LENGTH} characters or not printable")
        key, role = key.strip(), role.strip()
        # a role is echoed only when too short to be a key (entries written the wrong way round)
        shown = repr(role) if len(role) < min_length else f"of {len(role)} characters"
        if not sep or not key:
            raise ValueError(f"API key entry {position} must look like 'key:role' or 'key:role:name' (it has no "
                             f"{'role' if not sep else 'key'})")
        if len(key) < min_length:
            raise ValueError(f"API key entry {position} (role {shown}) is {len(key)} characters long; "
                             f"keys must have at least {min_length}")
        if any(c.isspace() or not c.isprintable() for c in key):
            raise ValueError(f"API key entry {position} (role {shown}) holds a space or control character")
        if role not in ROLES:
            raise ValueError(
                f"API key entry {position} has role {shown}; roles are {', '.join(ROLES)}"
            )
        for other_key, other_role, other_name in entries:
            if other_key == key and other_role != role:
                raise ValueError(f"API key entry {position} repeats a key with a different role {role!r}")
            if other_key == key and other_name != name:
                raise ValueError(f"API key entry {position} (role {role!r}) repeats a key with another name")
        entries.append((key, role, name))
    return entries


def parse_api_keys(spec: str, *, min_length: int = MIN_API_KEY_LENGTH) -> dict[str, str]:
    """``"key:role,key:role:name"`` -> {key: role}; the message names the bad entry (never the key)."""
    return {key: role for key, role, _ in _key_entries(spec, min_length)}


def key_label(key: str, role: str) -> str:
    """How a key without a name is shown: its role and a short fingerprint (never the key)."""
    return f"{role} key {hashlib.sha256(key.encode()).hexdigest()[:6]}"


@lru_cache(maxsize=8)
def key_table(spec: str) -> Mapping[str, str]:
    """The parsed (read-only) key table of an ``api_keys`` spec, parsed once per spec."""
    return MappingProxyType(parse_api_keys(spec))


@lru_cache(maxsize=8)
def key_names(spec: str) -> Mapping[str, str]:
    """{key: the name acknowledgements record}: the entry's name, else ``key_label``."""
    return MappingProxyType({key: name or key_label(key, role)
                             for key, role, name in _key_entries(spec, MIN_API_KEY_LENGTH)})


def is_loopback(host: str) -> bool:
    if host in ("localhost", "localhost.localdomain"):
        return True
    try:
        return ipaddress.ip_address(host.strip("[]")).is_loopback
    except ValueError:
        return False


class Settings(BaseSettings):
    """Service settings from the environment (prefix ``VALVE_HEALTH_``) or keyword arguments."""

    model_config = SettingsConfigDict(env_prefix="VALVE_HEALTH_", extra="ignore", frozen=True)

    database_url: str = DEFAULT_DATABASE_URL
    # "key:role,key:role:name"; roles admin (everything), ingest (POST telemetry), read (GET
    # endpoints); the name (else the role and a fingerprint) is who acknowledges alarms
    api_keys: str = ""
    host: str = "127.0.0.1"
    port: int = Field(8000, ge=1, le=65535)

    # request body limit for the telemetry endpoints, bytes (guards the fleet endpoint)
    max_body_bytes: int = Field(32 * 1024 * 1024, ge=1024)
    # request body limit for every other route (the PUT bodies are a few hundred bytes)
    max_small_body_bytes: int = Field(64 * 1024, ge=1024)
    max_batch_samples: int = Field(100_000, ge=1)
    # batches in one fleet request, and batches of one valve in one request
    max_request_batches: int = Field(1000, ge=1)
    max_valve_batches_per_request: int = Field(100, ge=1)
    # telemetry bytes admitted to the ingestion pool at once (queued or running); a request
    # beyond it, while others are in, is answered 429 with Retry-After
    max_queued_ingest_bytes: int = Field(64 * 1024 * 1024, ge=1024)
    # a sample time more than this ahead of the server's clock is refused (history of any age
    # is accepted)
    future_tolerance_s: float = Field(3600.0, ge=0)
    # threads that parse, filter and store telemetry requests (the filter loops release the GIL;
    # SQLite serializes writers, PostgreSQL takes concurrent requests for different valves)
    ingest_threads: int = Field(4, ge=1, le=64)
    # command currents accepted (stored); outside, or non-finite, a batch is refused (422)
    command_ma_min: float = 0.0
    command_ma_max: float = 24.0
    # NAMUR NE 43: a 4-20 mA loop reading below 3.6 mA or above 21 mA is a signal fault; such
    # samples are stored but kept out of the filter, and raise a loop-fault condition
    loop_fault_ma_low: float = 3.6
    loop_fault_ma_high: float = 21.0
    # a quarter-turn valve reads 0..90 deg; the band allows for calibration offset and overtravel
    position_deg_min: float = -20.0
    position_deg_max: float = 110.0

    # failed key attempts (unknown keys) one client address may make per minute before it is
    # answered 429 for the rest of the minute
    auth_failures_per_minute: int = Field(20, ge=1)
    # WebSocket connections at once: overall, and per key (per client address on an open API)
    ws_max_connections: int = Field(1000, ge=1)
    ws_max_connections_per_key: int = Field(50, ge=1)
    # Origins (scheme://host[:port], comma-separated) a browser WebSocket may come from besides
    # the service's own; a connection without an Origin header (not a browser) is not checked
    ws_allowed_origins: str = ""

    # refit worker
    worker_poll_s: float = Field(1.0, gt=0)
    # a job claimed longer ago than this without finishing is considered abandoned and re-claimed
    job_lease_s: float = Field(1800.0, gt=0)
    # a job started this many times without finishing (each worker died) is marked failed
    job_max_attempts: int = Field(3, ge=1, le=100)

    # raw telemetry retention: batches received longer ago than this many days are replaced by
    # per-minute rollups (unset: raw samples are kept forever)
    raw_retention_days: float | None = Field(None, gt=0)
    # how often the worker prunes, and how many raw batches one pruning transaction deletes
    prune_interval_s: float = Field(3600.0, gt=0)
    prune_max_batches: int = Field(1000, ge=1)
    # re-estimation after a model change: stored batches replayed per checkpoint, and how long a
    # replay may go without checkpointing before another worker takes it over
    replay_chunk_batches: int = Field(200, ge=1, le=100_000)
    replay_lease_s: float = Field(300.0, gt=0)

    # while the database is down, locked or read-only, requests answer 503 with this Retry-After
    database_retry_after_s: int = Field(5, ge=1, le=3600)
    # PostgreSQL: bound on one connection attempt, and on every statement (server-side), so a
    # request fails in bounded time instead of hanging on a gone or stuck server
    database_connect_timeout_s: float = Field(5.0, gt=0, le=600)
    database_statement_timeout_s: float = Field(30.0, gt=0, le=3600)
    # how long a request waits for a pooled connection when all are busy
    database_pool_timeout_s: float = Field(10.0, gt=0, le=600)

    # deployment: a refit worker rewrites its heartbeat row this often; GET /readyz fails when no
    # worker's heartbeat is younger than worker_max_age_s
    worker_heartbeat_s: float = Field(10.0, gt=0, le=3600)
    worker_max_age_s: float = Field(60.0, gt=0)
    # "json": one JSON object per log line with request and valve ids (app/observability/logs.py)
    log_format: Literal["text", "json"] = "text"
    # serve --workers N: the folder its processes share their metrics in (prometheus_client's
    # multiprocess mode); unset, a fresh temporary folder removed at exit
    metrics_dir: str | None = None

    sqlite_busy_timeout_ms: int = Field(30_000, ge=0)
    # SQLite: the server checkpoints the write-ahead log from a background thread this often
    # instead of inside the commit that fills it (a ~25 ms pause in that request); 0 leaves
    # checkpoints to SQLite
    sqlite_checkpoint_s: float = Field(1.0, ge=0)

    # outbound webhooks (app/services/webhooks.py, app/worker/webhook_delivery.py): hosts a
    # webhook URL may name (comma-separated; unset: any host), tries before a delivery is dead,
    # the backoff after failed try n (min(cap, base * 2**(n-1)), less up to 20% jitter), the bound
    # on each phase of one request, the claim a worker holds on a delivery while it tries it
    # (a claim older than that is taken for a dead worker's), the poll and the requests at once
    webhook_hosts: str = ""
    webhook_max_attempts: int = Field(15, ge=1, le=100)
    webhook_backoff_base_s: float = Field(10.0, gt=0, le=86400)
    webhook_backoff_cap_s: float = Field(6 * 3600.0, gt=0, le=7 * 86400)
    webhook_timeout_s: float = Field(15.0, gt=0, le=120)
    webhook_lease_s: float = Field(120.0, gt=0, le=86400)
    webhook_poll_s: float = Field(1.0, gt=0, le=3600)
    webhook_concurrency: int = Field(4, ge=1, le=64)
    # delivered and dead deliveries last tried longer ago than this are deleted (every
    # prune_interval_s), so the outbox does not grow for ever
    webhook_keep_days: float = Field(30.0, gt=0)

    @field_validator("webhook_hosts")
    @classmethod
    def _check_webhook_hosts(cls, value: str) -> str:
        for position, raw in enumerate(value.split(",")):
            host = raw.strip()
            if host and not WEBHOOK_HOST_RE.fullmatch(host):
                raise ValueError(f"entry {position} ({host[:64]!r}) is not a host name or IP address "
                                 "(no scheme, port or path)")
        return value

    @property
    def webhook_host_list(self) -> tuple[str, ...]:
        """The allow-list of webhook hosts, lower case; empty: any host."""
        return tuple(h.strip().lower().strip("[]") for h in self.webhook_hosts.split(",") if h.strip())

    @model_validator(mode="after")
    def _webhook_lease_outlasts_a_request(self) -> "Settings":
        # one request is connect + write + read, each bounded by the timeout
        if self.webhook_lease_s <= 3 * self.webhook_timeout_s:
            raise ValueError(f"VALVE_HEALTH_WEBHOOK_LEASE_S ({self.webhook_lease_s:g}) must exceed three times "
                             f"VALVE_HEALTH_WEBHOOK_TIMEOUT_S ({self.webhook_timeout_s:g}): a claim must "
                             "outlast a request")
        return self

    @field_validator("api_keys")
    @classmethod
    def _check_api_keys(cls, value: str) -> str:
        parse_api_keys(value)
        return value

    @model_validator(mode="after")
    def _refuse_unsafe(self) -> "Settings":
        self.check_safe_to_serve()
        return self

    @property
    def api_key_roles(self) -> Mapping[str, str]:
        return key_table(self.api_keys)

    @property
    def api_key_names(self) -> Mapping[str, str]:
        return key_names(self.api_keys)

    @property
    def auth_enabled(self) -> bool:
        return bool(self.api_key_roles)

    def check_safe_to_serve(self, host: str | None = None) -> None:
        """Refuse an open API (no keys) on anything but a loopback address."""
        host = self.host if host is None else host
        if not self.auth_enabled and not is_loopback(host):
            raise UnsafeSettingsError(
                f"refusing to serve on non-loopback host {host!r} without API keys: set "
                "VALVE_HEALTH_API_KEYS='key:admin,key2:read,...' or bind to 127.0.0.1"
            )


@lru_cache(maxsize=1)
def get_settings() -> Settings:
    return Settings()
