"""Who may call what: the role of an API key and the one authorization check shared by the HTTP
dependencies, the ingestion routes, the WebSocket route and ``GET /session``."""

from __future__ import annotations

import secrets
from dataclasses import dataclass

from fastapi import HTTPException, status

from app.settings import Settings

# which roles may call an endpoint of each kind (admin may call everything)
ALLOWED = {"read": ("read", "admin"), "ingest": ("ingest", "admin"), "admin": ("admin",)}
BEARER_HINT = "send Authorization: Bearer KEY"


@dataclass(frozen=True)
class Principal:
    role: str
    authenticated: bool


def role_for(settings: Settings, key: str | None) -> str | None:
    """The role of ``key`` in the settings' key table; None for a missing or unknown key."""
    role = None
    if not key:
        return role
    encoded = key.encode()
    for candidate, candidate_role in settings.api_key_roles.items():
        # compare every key: no early exit on a match
        if secrets.compare_digest(candidate.encode(), encoded):
            role = candidate_role
    return role


def may(role: str | None, kind: str) -> bool:
    return role in ALLOWED[kind]


def authorize(settings: Settings, key: str | None, kind: str, *, hint: str = BEARER_HINT) -> Principal:
    """The caller's principal for an endpoint of ``kind``, or HTTPException 401/403. ``key`` is
    None when the caller sent none; ``hint`` says how to send one."""
    if not settings.auth_enabled:  # open API, which Settings only allows on a loopback address
        return Principal(role="admin", authenticated=False)
    if not key:
        raise HTTPException(status.HTTP_401_UNAUTHORIZED, f"missing API key: {hint}",
                            headers={"WWW-Authenticate": "Bearer"})
    role = role_for(settings, key)
    if role is None:
        raise HTTPException(status.HTTP_401_UNAUTHORIZED, "unknown API key",
                            headers={"WWW-Authenticate": "Bearer"})
    if not may(role, kind):
        raise HTTPException(status.HTTP_403_FORBIDDEN,
                            f"role {role!r} may not do this; it needs one of {', '.join(ALLOWED[kind])}")
    return Principal(role=role, authenticated=True)


def bearer_key(authorization: str | None) -> str | None:
    """The key of an ``Authorization: Bearer KEY`` header value (None for any other scheme)."""
    scheme, _, key = (authorization or "").partition(" ")
    if scheme.lower() != "bearer":
        return None
    return key.strip() or None
