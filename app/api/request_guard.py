"""The ASGI layer every HTTP request passes before routing: the API key is checked (401, and
429 for an address that keeps sending unknown keys) before a byte of the body is read; the
body must be JSON (415) and within its route's limit (413, counted while it streams, never
buffered); every response carries the security headers."""

from __future__ import annotations

import re
from collections.abc import Awaitable, Callable, MutableMapping
from typing import Any

import orjson
from fastapi import HTTPException, status

from app.api.auth import FailedKeyLimiter, authenticate, bearer_key, role_for, too_many_failures
from app.api.errors import http_error_body
from app.settings import Settings

Scope = MutableMapping[str, Any]
Message = MutableMapping[str, Any]
Receive = Callable[[], Awaitable[Message]]
Send = Callable[[Message], Awaitable[None]]
ASGIApp = Callable[[Scope, Receive, Send], Awaitable[None]]

API_PREFIX = "/api/v1/"
OPEN_API_PATHS = frozenset({"/api/v1/session"})  # open, but an unknown key still counts as a failure
TELEMETRY_PATH = re.compile(r"/api/v1/(?:valves/[^/]+/)?telemetry")
DOCS_PATHS = ("/docs", "/redoc")

# The dashboard loads only its own scripts, styles and API (fetch and the WebSocket: CSP 3's
# 'self' covers ws:/wss: of the same host); uPlot and the pages set element styles inline;
# nothing may frame any page.
CONTENT_SECURITY_POLICY = ("default-src 'self'; style-src 'self' 'unsafe-inline'; img-src 'self' data:; "
                           "object-src 'none'; base-uri 'none'; form-action 'self'; frame-ancestors 'none'")
# FastAPI's /docs and /redoc pages load their bundle from a CDN and start it inline
DOCS_CONTENT_SECURITY_POLICY = ("default-src 'self'; script-src 'self' 'unsafe-inline' https://cdn.jsdelivr.net; "
                                "style-src 'self' 'unsafe-inline' https://cdn.jsdelivr.net https://fonts.googleapis.com; "
                                "font-src 'self' https://fonts.gstatic.com; img-src 'self' data: https://fastapi.tiangolo.com; "
                                "worker-src 'self' blob:; object-src 'none'; base-uri 'none'; frame-ancestors 'none'")


def _security_headers(policy: str) -> list[tuple[bytes, bytes]]:
    return [(b"content-security-policy", policy.encode()), (b"x-content-type-options", b"nosniff")]


SECURITY_HEADERS = _security_headers(CONTENT_SECURITY_POLICY)
DOCS_SECURITY_HEADERS = _security_headers(DOCS_CONTENT_SECURITY_POLICY)


def is_json_media_type(content_type: str | None) -> bool:
    media = (content_type or "").partition(";")[0].strip().lower()
    return media == "application/json" or (media.startswith("application/") and media.endswith("+json"))


def body_limit(settings: Settings, method: str, path: str) -> int:
    """The largest request body the route accepts, bytes."""
    if method == "POST" and TELEMETRY_PATH.fullmatch(path):
        return settings.max_body_bytes
    return settings.max_small_body_bytes


def too_large(limit: int, declared: int | None = None) -> HTTPException:
    size = f"of {declared} bytes " if declared is not None else ""
    return HTTPException(status.HTTP_413_CONTENT_TOO_LARGE,
                         f"request body {size}exceeds this endpoint's limit of {limit} bytes")


def client_address(scope: Scope) -> str:
    client = scope.get("client")
    return client[0] if client else "unknown"


class RequestGuard:
    """The outermost middleware of the app (see the module docstring)."""

    def __init__(self, app: ASGIApp, *, settings: Settings, limiter: FailedKeyLimiter) -> None:
        self.app = app
        self.settings = settings
        self.limiter = limiter

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        path: str = scope["path"]
        headers = _headers(scope)
        extra = DOCS_SECURITY_HEADERS if path.startswith(DOCS_PATHS) else SECURITY_HEADERS

        async def send_with_headers(message: Message) -> None:
            if message["type"] == "http.response.start":
                present = {name.lower() for name, _ in message.get("headers", ())}
                message["headers"] = [*message.get("headers", ()),
                                      *(h for h in extra if h[0] not in present)]
            await send(message)

        if path.startswith(API_PREFIX):
            try:
                receive = self._admit(scope, headers, receive)
            except HTTPException as refusal:
                await _respond(send_with_headers, refusal)
                return
        await self.app(scope, receive, send_with_headers)

    def _admit(self, scope: Scope, headers: dict[str, str], receive: Receive) -> Receive:
        """Raise the refusal of a request (401, 429, 415, 413), or return its size-limited receive."""
        settings = self.settings
        key = bearer_key(headers.get("authorization"))
        if settings.auth_enabled and key is not None:
            client = client_address(scope)
            retry_after = self.limiter.retry_after_s(client)
            if retry_after is not None:
                raise too_many_failures(retry_after)
            if role_for(settings, key) is None:
                self.limiter.record_failure(client)
        if scope["path"] not in OPEN_API_PATHS:
            authenticate(settings, key)  # the role is checked by the route (403)
        declared = headers.get("content-length")
        has_body = (declared not in (None, "0")) or "transfer-encoding" in headers
        if has_body and not is_json_media_type(headers.get("content-type")):
            raise HTTPException(status.HTTP_415_UNSUPPORTED_MEDIA_TYPE,
                                f"request body must be JSON (content-type: application/json), was "
                                f"{headers.get('content-type', 'no content-type')[:64]!r}")
        limit = body_limit(settings, scope["method"], scope["path"])
        if declared is not None and declared.isdigit() and int(declared) > limit:
            raise too_large(limit, int(declared))
        return _limited(receive, limit)


def _limited(receive: Receive, limit: int) -> Receive:
    """``receive`` that raises 413 as soon as the body streamed so far exceeds ``limit``."""
    size = 0

    async def limited() -> Message:
        nonlocal size
        message = await receive()
        if message["type"] == "http.request":
            size += len(message.get("body", b""))
            if size > limit:
                raise too_large(limit)
        return message

    return limited


def _headers(scope: Scope) -> dict[str, str]:
    return {name.decode("latin-1").lower(): value.decode("latin-1") for name, value in scope["headers"]}


async def _respond(send: Send, refusal: HTTPException) -> None:
    body = orjson.dumps(http_error_body(refusal))
    headers = [(b"content-type", b"application/json"), (b"content-length", str(len(body)).encode()),
               *((k.lower().encode(), v.encode()) for k, v in (refusal.headers or {}).items())]
    await send({"type": "http.response.start", "status": refusal.status_code, "headers": headers})
    await send({"type": "http.response.body", "body": body})
