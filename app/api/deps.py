"""Annotated dependency aliases (settings, database, Bearer-key roles) and the plain functions
behind them, which the ingestion routes call directly: the size-limited raw body, authorization."""

from __future__ import annotations

import secrets
from dataclasses import dataclass
from typing import Annotated

from fastapi import Depends, HTTPException, Request, status
from fastapi.security import HTTPAuthorizationCredentials, HTTPBearer

from app.db.engine import Database
from app.settings import Settings

_bearer = HTTPBearer(auto_error=False, description="API key: Authorization: Bearer KEY")

# which roles may call an endpoint of each kind (admin may call everything)
ALLOWED = {"read": ("read", "admin"), "ingest": ("ingest", "admin"), "admin": ("admin",)}


# The dependencies are ``async def`` although they never await: FastAPI runs a plain ``def``
# dependency in its thread pool, and that hop costs more than the lookup it wraps (GET
# /healthz over HTTP: 4.7 -> 3.7 ms a request on a slow host). Nothing here may block.


async def get_settings(request: Request) -> Settings:
    return request.app.state.settings


async def get_db(request: Request) -> Database:
    return request.app.state.db


SettingsDep = Annotated[Settings, Depends(get_settings)]
DbDep = Annotated[Database, Depends(get_db)]


@dataclass(frozen=True)
class Principal:
    role: str
    authenticated: bool


def _role_for(key: str, keys: dict[str, str]) -> str | None:
    role = None
    for candidate, candidate_role in keys.items():  # compare every key: no early exit on a match
        if secrets.compare_digest(candidate.encode(), key.encode()):
            role = candidate_role
    return role


def authorize(settings: Settings, scheme: str | None, key: str | None, kind: str) -> Principal:
    """The caller's principal for an endpoint of ``kind``, or 401/403 (scheme and key from the
    Authorization header; None when it is missing)."""
    keys = settings.api_key_roles
    if not keys:  # open API, which Settings only allows on a loopback address
        return Principal(role="admin", authenticated=False)
    if not key or scheme is None or scheme.lower() != "bearer":
        raise HTTPException(status.HTTP_401_UNAUTHORIZED, "missing API key: send Authorization: Bearer KEY",
                            headers={"WWW-Authenticate": "Bearer"})
    role = _role_for(key, keys)
    if role is None:
        raise HTTPException(status.HTTP_401_UNAUTHORIZED, "unknown API key",
                            headers={"WWW-Authenticate": "Bearer"})
    if role not in ALLOWED[kind]:
        raise HTTPException(status.HTTP_403_FORBIDDEN,
                            f"role {role!r} may not do this; it needs one of {', '.join(ALLOWED[kind])}")
    return Principal(role=role, authenticated=True)


def authorize_request(request: Request, kind: str) -> Principal:
    """``authorize`` straight from the request's Authorization header, for the ingestion
    routes that do without dependency injection (see ``app.api.routes.telemetry``)."""
    scheme, _, key = (request.headers.get("authorization") or "").partition(" ")
    return authorize(request.app.state.settings, scheme or None, key.strip() or None, kind)


def _require(kind: str):
    async def dependency(
        settings: SettingsDep,
        credentials: Annotated[HTTPAuthorizationCredentials | None, Depends(_bearer)],
    ) -> Principal:
        if credentials is None:
            return authorize(settings, None, None, kind)
        return authorize(settings, credentials.scheme, credentials.credentials, kind)

    dependency.__name__ = f"require_{kind}"
    return dependency


ReadAccess = Annotated[Principal, Depends(_require("read"))]
IngestAccess = Annotated[Principal, Depends(_require("ingest"))]
AdminAccess = Annotated[Principal, Depends(_require("admin"))]


async def read_body(request: Request, limit: int) -> bytes:
    """The raw request body, refused with 413 beyond ``limit`` bytes (without reading it all)."""
    declared = request.headers.get("content-length")
    if declared is not None and declared.isdigit() and int(declared) > limit:
        raise HTTPException(status.HTTP_413_CONTENT_TOO_LARGE,
                            f"request body of {declared} bytes exceeds the limit of {limit} bytes")
    chunks: list[bytes] = []
    size = 0
    async for chunk in request.stream():
        size += len(chunk)
        if size > limit:
            raise HTTPException(status.HTTP_413_CONTENT_TOO_LARGE,
                                f"request body exceeds the limit of {limit} bytes")
        chunks.append(chunk)
    return b"".join(chunks)


