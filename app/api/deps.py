"""Annotated dependency aliases (settings, database, Bearer-key roles) and the authorization the
ingestion routes call directly from the request. (The request guard has already checked the
key and the body's size and type: app/api/request_guard.py.)"""

from __future__ import annotations

from typing import Annotated

from fastapi import Depends, Request
from fastapi.security import HTTPAuthorizationCredentials, HTTPBearer

from app.api.auth import Principal, authorize, bearer_key
from app.db.engine import Database
from app.settings import Settings

_bearer = HTTPBearer(auto_error=False, description="API key: Authorization: Bearer KEY")


# The dependencies are ``async def`` although they never await: FastAPI runs a plain ``def``
# dependency in its thread pool, and that hop costs more than the lookup it wraps (GET
# /healthz over HTTP: 4.7 -> 3.7 ms a request on a slow host). Nothing here may block.


async def get_settings(request: Request) -> Settings:
    return request.app.state.settings


async def get_db(request: Request) -> Database:
    return request.app.state.db


SettingsDep = Annotated[Settings, Depends(get_settings)]
DbDep = Annotated[Database, Depends(get_db)]


def authorize_request(request: Request, kind: str) -> Principal:
    """``authorize`` straight from the request's Authorization header, for the ingestion
    routes that do without dependency injection (see ``app.api.routes.telemetry``)."""
    return authorize(request.app.state.settings, bearer_key(request.headers.get("authorization")), kind)


def _require(kind: str):
    async def dependency(
        settings: SettingsDep,
        credentials: Annotated[HTTPAuthorizationCredentials | None, Depends(_bearer)],
    ) -> Principal:
        return authorize(settings, credentials.credentials if credentials is not None else None, kind)

    dependency.__name__ = f"require_{kind}"
    return dependency


ReadAccess = Annotated[Principal, Depends(_require("read"))]
IngestAccess = Annotated[Principal, Depends(_require("ingest"))]
AdminAccess = Annotated[Principal, Depends(_require("admin"))]
