"""``GET /api/v1/ws``: the live prognosis stream over WebSocket (key in ``?token=``, since a
browser cannot set headers on the upgrade request), optionally narrowed to a valve or a site."""

from __future__ import annotations

import asyncio
import contextlib
from typing import Annotated

import orjson
from fastapi import APIRouter, HTTPException, Query, WebSocket, status
from fastapi.responses import JSONResponse

from app.api.auth import authorize
from app.events.hub import EventHub, Subscription
from app.schemas.identifiers import ID_PATTERN

router = APIRouter(tags=["live"])

CLOSE_TIMEOUT_S = 1.0  # closing a stuck client's socket gives up after this


async def _deny(websocket: WebSocket, code: int, message: str) -> None:
    """Refuse the upgrade with an HTTP status where the server can send one, else a 1008 close."""
    if "websocket.http.response" in websocket.scope.get("extensions", {}):
        await websocket.send_denial_response(
            JSONResponse({"detail": [{"msg": message, "type": "auth"}]}, status_code=code))
    else:
        await websocket.close(code=status.WS_1008_POLICY_VIOLATION, reason=message)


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
    token: Annotated[str | None, Query(max_length=512)] = None,
    valve_id: Annotated[str | None, Query(pattern=ID_PATTERN)] = None,
    site: Annotated[str | None, Query(max_length=100)] = None,
) -> None:
    """Pushes ``{"type": "prognosis", "valve_id", "site", "prognosis"}`` after every accepted
    batch (after a first ``{"type": "hello"}``). A client that falls ``QUEUE_SIZE`` messages
    behind is closed with code 1013 (try again later), all clients at shutdown with 1012."""
    try:
        authorize(websocket.app.state.settings, token, "read", hint="connect with ?token=KEY")
    except HTTPException as refusal:
        await _deny(websocket, refusal.status_code, refusal.detail)
        return
    hub: EventHub = websocket.app.state.events
    sub = hub.subscribe(valve_id=valve_id, site=site)  # before accept: nothing after it is missed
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
