"""Annotated dependency aliases: settings, database, Bearer-key roles, the size-limited raw body."""

from __future__ import annotations

import secrets
from dataclasses import dataclass
from typing import Annotated

from fastapi import Depends, HTTPException, Request, status
from fastapi.security import HTTPAuthorizationCredentials, HTTPBearer

from app.db import Database
from app.settings import Settings

_bearer = HTTPBearer(auto_error=False, description="API key: Authorization: Bearer KEY")

# which roles may call an endpoint of each kind (admin may call everything)
ALLOWED = {"read": ("read", "admin"), "ingest": ("ingest", "admin"), "admin": ("admin",)}


def get_settings(request: Request) -> Settings:
    return request.app.state.settings


def get_db(request: Request) -> Database:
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


def _require(kind: str):
    def dependency(
        settings: SettingsDep,
        credentials: Annotated[HTTPAuthorizationCredentials | None, Depends(_bearer)],
    ) -> Principal:
        keys = settings.api_key_roles
        if not keys:  # open API, which Settings only allows on a loopback address
            return Principal(role="admin", authenticated=False)
        if credentials is None or credentials.scheme.lower() != "bearer":
            raise HTTPException(status.HTTP_401_UNAUTHORIZED, "missing API key: send Authorization: Bearer KEY",
                                headers={"WWW-Authenticate": "Bearer"})
        role = _role_for(credentials.credentials, keys)
        if role is None:
            raise HTTPException(status.HTTP_401_UNAUTHORIZED, "unknown API key",
                                headers={"WWW-Authenticate": "Bearer"})
        if role not in ALLOWED[kind]:
            raise HTTPException(status.HTTP_403_FORBIDDEN,
                                f"role {role!r} may not do this; it needs one of {', '.join(ALLOWED[kind])}")
        return Principal(role=role, authenticated=True)

    dependency.__name__ = f"require_{kind}"
    return dependency


ReadAccess = Annotated[Principal, Depends(_require("read"))]
IngestAccess = Annotated[Principal, Depends(_require("ingest"))]
AdminAccess = Annotated[Principal, Depends(_require("admin"))]


async def _limited_body(request: Request, settings: SettingsDep) -> bytes:
    """The raw request body, refused with 413 beyond ``max_body_bytes`` (without reading it all)."""
    limit = settings.max_body_bytes
    declared = request.headers.get("content-length")
    if declared is not None and declared.isdigit() and int(declared) > limit:
        raise HTTPException(status.HTTP_413_REQUEST_ENTITY_TOO_LARGE,
                            f"request body of {declared} bytes exceeds the limit of {limit} bytes")
    chunks: list[bytes] = []
    size = 0
    async for chunk in request.stream():
        size += len(chunk)
        if size > limit:
            raise HTTPException(status.HTTP_413_REQUEST_ENTITY_TOO_LARGE,
                                f"request body exceeds the limit of {limit} bytes")
        chunks.append(chunk)
    return b"".join(chunks)


RawBody = Annotated[bytes, Depends(_limited_body)]
