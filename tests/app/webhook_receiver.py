"""A webhook receiver on loopback for the delivery tests: answers each request with the next
scripted status (the last one repeats), records every request, and verifies each signature
with the Standard Webhooks reference library (not the service's own signer)."""

from __future__ import annotations

import threading
import time
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, field
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer

from standardwebhooks import Webhook as ReferenceVerifier
from standardwebhooks.webhooks import WebhookVerificationError

SECRET = "whsec_MfKQ9r8GKYqrTwjUPD8ILPZIo2LaLaSw"  # the specification's example form: 24 random bytes


@dataclass(frozen=True)
class Received:
    at: float  # time.monotonic()
    path: str
    headers: dict[str, str]
    body: bytes
    verified: bool  # the reference library accepted the signature (and the timestamp)
    status: int  # what the receiver answered


@dataclass
class Receiver:
    url: str
    statuses: Sequence[int]
    secret: str
    received: list[Received] = field(default_factory=list)

    def wait_for(self, n: int, timeout_s: float = 20.0) -> list[Received]:
        deadline = time.monotonic() + timeout_s
        while len(self.received) < n and time.monotonic() < deadline:
            time.sleep(0.01)
        return list(self.received)


@contextmanager
def receiver(statuses: Sequence[int] = (200,), *, secret: str = SECRET, headers: dict[str, str] | None = None,
             delays_s: Sequence[float] = ()) -> Iterator[Receiver]:
    """``statuses`` in answer order (the last repeats); ``headers`` sent with every answer (e.g.
    Retry-After); ``delays_s``: how long to wait before answering each request (none beyond)."""
    lock = threading.Lock()
    closing = threading.Event()
    verifier = ReferenceVerifier(secret)
    state = Receiver(url="", statuses=list(statuses), secret=secret)

    class Handler(BaseHTTPRequestHandler):
        def do_POST(self) -> None:  # noqa: N802 (http.server's name)
            body = self.rfile.read(int(self.headers.get("content-length", "0")))
            request_headers = {k.lower(): v for k, v in self.headers.items()}
            try:
                verifier.verify(body, request_headers)
                verified = True
            except WebhookVerificationError:
                verified = False
            with lock:
                n = len(state.received)
                status = state.statuses[min(n, len(state.statuses) - 1)]
                state.received.append(Received(time.monotonic(), self.path, request_headers, body, verified, status))
            if n < len(delays_s):
                closing.wait(delays_s[n])
            self.send_response(status)
            for name, value in (headers or {}).items():
                self.send_header(name, value)
            self.send_header("content-length", "0")
            self.end_headers()

        def log_message(self, *_args) -> None:
            pass

        def handle(self) -> None:
            try:
                super().handle()
            except (BrokenPipeError, ConnectionResetError):  # the sender gave up (timeout, killed)
                pass

    server = ThreadingHTTPServer(("127.0.0.1", 0), Handler)
    state.url = f"http://127.0.0.1:{server.server_address[1]}/hooks/valves"
    thread = threading.Thread(target=server.serve_forever, kwargs={"poll_interval": 0.05}, daemon=True)
    thread.start()
    try:
        yield state
    finally:
        closing.set()
        server.shutdown()
        server.server_close()
        thread.join(5)
