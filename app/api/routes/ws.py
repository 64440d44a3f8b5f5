"""``GET /api/v1/ws``: the live prognosis stream over WebSocket (key in ``Authorization: Bearer``,
or in ``?token=`` since a browser cannot set headers on the upgrade request), optionally narrowed
to a valve or a site. Connections are capped per key and overall, and a browser's Origin must be
the service's own (or an allowed one)."""

from __future__ import annotations

import asyncio
import contextlib
from typing import Annotated

import orjson
from fastapi import APIRouter, HTTPException, Query, WebSocket, status
from fastapi.responses import JSONResponse

from app.api.auth import authorize_counting_failures, bearer_key
from app.api.errors import http_error_body
from app.api.request_guard import client_address
from app.events.hub import EventHub, Subscription
from app.schemas.identifiers import ID_PATTERN, TEXT_PATTERN
from app.settings import Settings

router = APIRouter(tags=["live"])

CLOSE_TIMEOUT_S = 1.0  # closing a stuck client's socket gives up after this


async def _deny(websocket: WebSocket, refusal: HTTPException) -> None:
    """Refuse the upgrade with an HTTP status and the reason where the server can send one, else
    accept and close at once with a close code and the reason (a close before the accept
    cannot carry one)."""
    message = str(refusal.detail)
    if "websocket.http.response" in websocket.scope.get("extensions", {}):
        await websocket.send_denial_response(
            JSONResponse(http_error_body(refusal),
                         status_code=refusal.status_code, headers=refusal.headers))
    else:
        code = (status.WS_1013_TRY_AGAIN_LATER if refusal.status_code == 429
                else status.WS_1008_POLICY_VIOLATION)
        await websocket.accept()
        await websocket.close(code=code, reason=message.encode()[:123].decode(errors="ignore"))


def _same_origin(websocket: WebSocket, origin: str, settings: Settings) -> bool:
    allowed = {o.strip().rstrip("/") for o in settings.ws_allowed_origins.split(",") if o.strip()}
    host = websocket.headers.get("host", "")
    return origin.rstrip("/") in allowed or origin in (f"http://{host}", f"https://{host}")


def _admit(websocket: WebSocket, token: str | None) -> str:
    """Check the Origin, the key (with the failed-key limit) and the connection caps -> the
    connection's owner for the per-key cap; HTTPException 401/403/429 otherwise."""
    settings: Settings = websocket.app.state.settings
    origin = websocket.headers.get("origin")
    if origin is not None and not _same_origin(websocket, origin, settings):
        raise HTTPException(status.HTTP_403_FORBIDDEN,
                            f"origin {origin[:64]!r} may not open this WebSocket; "
                            "VALVE_HEALTH_WS_ALLOWED_ORIGINS lists the allowed ones")
    key = bearer_key(websocket.headers.get("authorization")) or token
    client = client_address(websocket.scope)
    principal = authorize_counting_failures(settings, websocket.app.state.failed_keys, client, key, "read",
                                            hint="send Authorization: Bearer KEY or connect with ?token=KEY")
    owner = f"key:{key}" if principal.authenticated else f"address:{client}"
    hub: EventHub = websocket.app.state.events
    if hub.subscribers >= settings.ws_max_connections:
        raise HTTPException(status.HTTP_429_TOO_MANY_REQUESTS,
                            f"the server holds its maximum of {settings.ws_max_connections} "
                            "live connections; retry later", headers={"Retry-After": "5"})
    if hub.subscribers_of(owner) >= settings.ws_max_connections_per_key:
        raise HTTPException(status.HTTP_429_TOO_MANY_REQUESTS,
                            f"this key already holds {settings.ws_max_connections_per_key} live "
                            "connections, the most one key may; close one first",
                            headers={"Retry-After": "5"})
    return owner


async def _send_loop(websocket: WebSocket, sub: Subscription) -> None:
    while True:
        message = await sub.queue.get()
        await websocket.send_text(message)


async def _until_disconnect(websocket: WebSocket) -> None:
    while (await websocket.receive())["type"] != "websocket.disconnect":
        pass  # clients have nothing to say; anything they send is ignored


@router.websocket("/ws")
async def prognosis_stream(
    websocket: WebSocket,
    token: Annotated[str | None, Query(max_length=512, pattern=TEXT_PATTERN)] = None,
    valve_id: Annotated[str | None, Query(pattern=ID_PATTERN)] = None,
    site: Annotated[str | None, Query(max_length=100, pattern=TEXT_PATTERN)] = None,
) -> None:
    """Pushes ``{"type": "prognosis", "valve_id", "site", "prognosis"}`` after every accepted
    batch (after a first ``{"type": "hello"}``). A client that falls ``QUEUE_SIZE`` messages
    behind is closed with code 1013 (try again later), all clients at shutdown with 1012."""
    try:
        owner = _admit(websocket, token)
    except HTTPException as refusal:
        await _deny(websocket, refusal)
        return
    hub: EventHub = websocket.app.state.events
    sub = hub.subscribe(valve_id=valve_id, site=site, owner=owner)  # before accept: nothing after it is missed
    tasks: list[asyncio.Task] = []
    try:
        await websocket.accept()
        await websocket.send_text(orjson.dumps({"type": "hello", "valve_id": valve_id, "site": site}).decode())
        tasks = [asyncio.create_task(_send_loop(websocket, sub)),
                 asyncio.create_task(_until_disconnect(websocket)),
                 asyncio.create_task(sub.dropped.wait())]
        await asyncio.wait(tasks, return_when=asyncio.FIRST_COMPLETED)
        if sub.dropped.is_set():
            tasks[0].cancel()
            with contextlib.suppress(Exception, asyncio.TimeoutError):
                await asyncio.wait_for(websocket.close(*sub.close), CLOSE_TIMEOUT_S)
    except Exception:  # the client vanished, possibly mid-message: nothing left to tell it
        pass
    finally:
        hub.unsubscribe(sub)
        for task in tasks:
            task.cancel()
        await asyncio.gather(*tasks, return_exceptions=True)
