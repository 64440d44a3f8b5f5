"""Who may call what: the role of an API key, the one authorization check shared by the HTTP
request guard and dependencies, the WebSocket route and ``GET /session``, and the limit on
failed key attempts per client address."""

from __future__ import annotations

import math
import secrets
import threading
import time
from collections import OrderedDict, deque
from collections.abc import Callable
from dataclasses import dataclass

from fastapi import HTTPException, status

from app.settings import Settings

# which roles may call an endpoint of each kind (admin may call everything)
ALLOWED = {"read": ("read", "admin"), "ingest": ("ingest", "admin"), "admin": ("admin",),
           "metrics": ("metrics", "read", "admin")}
BEARER_HINT = "send Authorization: Bearer KEY"


OPEN_API_NAME = "open API"  # who acts on an API without keys (loopback only)


@dataclass(frozen=True)
class Principal:
    role: str
    authenticated: bool
    name: str = OPEN_API_NAME  # the key's name (app.settings.key_names), never the key


def identify(settings: Settings, key: str | None) -> tuple[str, str] | None:
    """(role, name) of ``key`` in the settings' key table; None for a missing or unknown key."""
    found = None
    if not key:
        return found
    encoded = key.encode()
    for candidate, candidate_role in settings.api_key_roles.items():
        # compare every key: no early exit on a match
        if secrets.compare_digest(candidate.encode(), encoded):
            found = (candidate_role, settings.api_key_names[candidate])
    return found


def role_for(settings: Settings, key: str | None) -> str | None:
    """The role of ``key`` in the settings' key table; None for a missing or unknown key."""
    found = identify(settings, key)
    return None if found is None else found[0]


def may(role: str | None, kind: str) -> bool:
    return role in ALLOWED[kind]


def authenticate(settings: Settings, key: str | None, *, hint: str = BEARER_HINT) -> Principal:
    """The caller's principal whatever the endpoint, or HTTPException 401. ``key`` is None when
    the caller sent none; ``hint`` says how to send one."""
    if not settings.auth_enabled:  # open API, which Settings only allows on a loopback address
        return Principal(role="admin", authenticated=False)
    if not key:
        raise HTTPException(status.HTTP_401_UNAUTHORIZED, f"missing API key: {hint}",
                            headers={"WWW-Authenticate": "Bearer"})
    found = identify(settings, key)
    if found is None:
        raise HTTPException(status.HTTP_401_UNAUTHORIZED, "unknown API key",
                            headers={"WWW-Authenticate": "Bearer"})
    return Principal(role=found[0], authenticated=True, name=found[1])


def authorize(settings: Settings, key: str | None, kind: str, *, hint: str = BEARER_HINT) -> Principal:
    """The caller's principal for an endpoint of ``kind``, or HTTPException 401/403."""
    principal = authenticate(settings, key, hint=hint)
    role = principal.role
    if principal.authenticated and not may(role, kind):
        raise HTTPException(status.HTTP_403_FORBIDDEN,
                            f"role {role!r} may not do this; it needs one of {', '.join(ALLOWED[kind])}")
    return principal


def authorize_counting_failures(settings: Settings, limiter: "FailedKeyLimiter", client: str, key: str | None,
                                kind: str, *, hint: str = BEARER_HINT) -> Principal:
    """``authorize`` for the routes outside the request guard (WebSocket, ``/metrics``): an
    address past the failed-key limit is refused (429) and an unknown key counts against it."""
    if settings.auth_enabled and key:
        retry_after = limiter.retry_after_s(client)
        if retry_after is not None:
            raise too_many_failures(retry_after)
        if role_for(settings, key) is None:
            limiter.record_failure(client)
    return authorize(settings, key, kind, hint=hint)


def bearer_key(authorization: str | None) -> str | None:
    """The key of an ``Authorization: Bearer KEY`` header value (None for any other scheme)."""
    scheme, _, key = (authorization or "").partition(" ")
    if scheme.lower() != "bearer":
        return None
    return key.strip() or None


class FailedKeyLimiter:
    """Counts unknown-key attempts per client address over a sliding minute; an address past
    ``per_minute`` is refused (429) until its oldest counted attempt is a minute old, whatever
    key it sends, so guessing keys gains nothing. Memory is bounded by ``max_clients``
    (the least recently failing addresses are forgotten first). Thread-safe."""

    WINDOW_S = 60.0

    def __init__(self, per_minute: int, *, max_clients: int = 10_000,
                 clock: Callable[[], float] = time.monotonic) -> None:
        self.per_minute = per_minute
        self.max_clients = max_clients
        self._clock = clock
        self._failures: OrderedDict[str, deque[float]] = OrderedDict()
        self._lock = threading.Lock()

    def _recent(self, client: str, now: float) -> deque[float] | None:
        failures = self._failures.get(client)
        if failures is not None:
            while failures and failures[0] <= now - self.WINDOW_S:
                failures.popleft()
            if not failures:
                del self._failures[client]
                return None
        return failures

    def retry_after_s(self, client: str) -> int | None:
        """Whole seconds until ``client`` may try a key again; None when it may now."""
        with self._lock:
            now = self._clock()
            failures = self._recent(client, now)
            if failures is None or len(failures) < self.per_minute:
                return None
            return max(1, math.ceil(failures[-self.per_minute] + self.WINDOW_S - now))

    def record_failure(self, client: str) -> None:
        with self._lock:
            now = self._clock()
            failures = self._recent(client, now)
            if failures is None:
                failures = self._failures[client] = deque(maxlen=self.per_minute)
            failures.append(now)
            self._failures.move_to_end(client)
            while len(self._failures) > self.max_clients:
                self._failures.popitem(last=False)


def too_many_failures(retry_after_s: int) -> HTTPException:
    return HTTPException(status.HTTP_429_TOO_MANY_REQUESTS,
                         f"too many unknown API keys from this address; retry in {retry_after_s} s",
                         headers={"Retry-After": str(retry_after_s)})
