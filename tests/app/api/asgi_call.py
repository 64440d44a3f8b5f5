"""One HTTP request straight through an ASGI app, recording how much of the body the app pulled:
the oracle for "refused before the body is read" and "refused while streaming"."""

from __future__ import annotations

import asyncio
from collections.abc import Iterator
from dataclasses import dataclass, field


@dataclass
class AsgiResult:
    status: int
    headers: dict[str, str]
    body: bytes
    chunks_read: int = 0
    bytes_read: int = 0
    messages: list[dict] = field(default_factory=list)


def call(app, method: str, path: str, *, headers: dict[str, str] | None = None,
         chunks: Iterator[bytes] = iter(()), query: str = "") -> AsgiResult:
    """Send ``chunks`` as the body (``more_body`` until they run out) and collect the response."""
    result = AsgiResult(status=0, headers={}, body=b"")
    pending = iter(chunks)
    next_chunk = next(pending, None)

    async def receive() -> dict:
        nonlocal next_chunk
        if next_chunk is None:
            return {"type": "http.request", "body": b"", "more_body": False}
        chunk, next_chunk = next_chunk, next(pending, None)
        result.chunks_read += 1
        result.bytes_read += len(chunk)
        return {"type": "http.request", "body": chunk, "more_body": next_chunk is not None}

    async def send(message: dict) -> None:
        result.messages.append(message)
        if message["type"] == "http.response.start":
            result.status = message["status"]
            result.headers = {k.decode().lower(): v.decode() for k, v in message.get("headers", [])}
        elif message["type"] == "http.response.body":
            result.body += message.get("body", b"")

    scope = {
        "type": "http", "asgi": {"version": "3.0"}, "http_version": "1.1", "method": method,
        "scheme": "http", "path": path, "raw_path": path.encode(), "query_string": query.encode(),
        "root_path": "", "headers": [(k.lower().encode(), v.encode()) for k, v in (headers or {}).items()],
        "client": ("203.0.113.7", 40000), "server": ("127.0.0.1", 8000), "state": {},
    }
    asyncio.run(app(scope, receive, send))
    return result


def endless(chunk_bytes: int = 1 << 20) -> Iterator[bytes]:
    """An unbounded body (a client streaming garbage for ever)."""
    chunk = b"[" * chunk_bytes
    while True:
        yield chunk
