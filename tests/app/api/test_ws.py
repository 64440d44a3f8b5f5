"""``/api/v1/ws``: roles refused before any data, a prognosis pushed within a second of each
accepted batch (the same object as GET /prognosis), filters, fan-out between app instances and
processes through the database, and clients that are slow or vanish never block ingestion."""

from __future__ import annotations

import asyncio
import json
import os
import socket
import subprocess
import sys
import time
from contextlib import ExitStack, contextmanager

import pytest
from websockets.exceptions import InvalidStatus
from websockets.sync.client import connect

from tests.app.conftest import API, model_body
from tests.live_server import serve

KEYS = "adm-0123456789abcdef:admin,ing-0123456789abcdef:ingest,rd-0123456789abcdef:read"
ADMIN = {"Authorization": "Bearer adm-0123456789abcdef"}
INGEST = {"Authorization": "Bearer ing-0123456789abcdef"}
PUSH_WITHIN_S = 1.0


@pytest.fixture
def servers(database_url, db):
    """``start(**settings)`` -> a LiveServer of a new app instance on the shared test database."""
    from app.main import create_app
    from app.settings import Settings

    with ExitStack() as stack:
        def start(**overrides):
            settings = Settings(database_url=database_url, **{"api_keys": KEYS, **overrides})
            return stack.enter_context(serve(create_app(settings)))

        yield start


@pytest.fixture
def fleet(servers, db):
    """A server with model m1 (surrogate fitted) and valves v1 (north), v2 (south); returns it."""
    import httpx

    from app.worker import run_once

    server = servers()
    with httpx.Client(base_url=server.url, headers=ADMIN) as http:
        assert http.put(f"{API}/models/m1", json=model_body()).status_code == 201
        assert run_once(db) is not None
        for valve_id, site in (("v1", "north"), ("v2", "south")):
            assert http.put(f"{API}/valves/{valve_id}", json={"model_id": "m1", "site": site}).status_code == 201
    return server


@contextmanager
def _ws(server, token="rd-0123456789abcdef", **filters):
    query = "&".join(f"{k}={v}" for k, v in {"token": token, **filters}.items() if v is not None)
    with connect(f"{server.ws_url}{API}/ws?{query}", open_timeout=5, close_timeout=1) as ws:
        hello = json.loads(ws.recv(timeout=2))
        assert hello["type"] == "hello"
        yield ws


def _post(server, samples, start, stop, valve_id="v1"):
    import httpx

    response = httpx.post(f"{server.url}{API}/valves/{valve_id}/telemetry", headers=INGEST, timeout=30,
                          json=samples.slice(start, stop).body(batch_id=f"{valve_id}-{start}"))
    assert response.status_code == 200, response.text
    return response.json()


def _recv(ws, timeout=PUSH_WITHIN_S):
    return json.loads(ws.recv(timeout=timeout))


def _nothing_more(ws, wait_s=0.4):
    with pytest.raises(TimeoutError):
        ws.recv(timeout=wait_s)


def test_refused_without_a_read_key_before_any_data(fleet):
    for token, status in ((None, 401), ("", 401), ("nope", 401), ("ing-0123456789abcdef", 403)):
        query = "" if token is None else f"?token={token}"
        with pytest.raises(InvalidStatus) as refused:
            connect(f"{fleet.ws_url}{API}/ws{query}", open_timeout=5)
        assert refused.value.response.status_code == status, token
    for token in ("rd-0123456789abcdef", "adm-0123456789abcdef"):
        with _ws(fleet, token=token):
            pass


def test_open_api_needs_no_token(servers):
    with _ws(servers(api_keys=""), token=None):
        pass


def test_bad_filter_is_refused(fleet):
    with pytest.raises(InvalidStatus):
        connect(f"{fleet.ws_url}{API}/ws?token=rd-0123456789abcdef&valve_id=bad%20id", open_timeout=5)


def test_prognosis_pushed_after_post(fleet, samples):
    import httpx

    with _ws(fleet) as ws:
        result = _post(fleet, samples, 0, 100)  # its response comes after the commit
        message = _recv(ws)  # within PUSH_WITHIN_S of it
        prognosis = httpx.get(f"{fleet.url}{API}/valves/v1/prognosis", headers=ADMIN).json()
        assert prognosis.pop("replay") is None  # only the latest prognosis says where a replay stands
        assert message == {"type": "prognosis", "valve_id": "v1", "site": "north", "prognosis": prognosis}
        assert message["prognosis"] == result["prognosis"]
        _post(fleet, samples, 100, 200)  # every accepted batch, in order
        assert _recv(ws)["prognosis"]["samples"] == 200
        # a duplicate batch changes nothing and pushes nothing
        _post(fleet, samples, 100, 200)
        _nothing_more(ws)


def test_filters_by_valve_and_site(fleet, samples):
    import httpx

    with _ws(fleet) as everything, _ws(fleet, valve_id="v1") as only_v1, _ws(fleet, site="south") as south:
        body = {"batches": [{**samples.slice(0, 50).body(), "valve_id": "v1"},
                            {**samples.slice(0, 50).body(), "valve_id": "v2"}]}
        assert httpx.post(f"{fleet.url}{API}/telemetry", json=body, headers=INGEST).status_code == 200
        assert {_recv(everything)["valve_id"], _recv(everything)["valve_id"]} == {"v1", "v2"}
        assert _recv(only_v1)["valve_id"] == "v1"
        assert _recv(south)["valve_id"] == "v2"
        for ws in (everything, only_v1, south):
            _nothing_more(ws, 0.3)


def test_alarm_transitions_are_pushed_to_every_instance(fleet, servers, samples):
    """Raised on one instance, seen on another through the database; acknowledged likewise."""
    import httpx

    other = servers()
    with _ws(other) as ws, _ws(fleet, site="south") as south:
        body = samples.slice(0, 100).body(batch_id="faulty")
        body["command_ma"][4] = 1.0  # a broken loop: NE 43
        assert httpx.post(f"{fleet.url}{API}/valves/v1/telemetry", json=body, headers=INGEST).status_code == 200
        first = [_recv(ws), _recv(ws)]
        assert sorted(m["type"] for m in first) == ["alarm", "prognosis"]
        raised = next(m for m in first if m["type"] == "alarm")
        listed = httpx.get(f"{fleet.url}{API}/alarms", headers=ADMIN).json()["items"]
        assert raised == {"type": "alarm", "transition": "raised", "valve_id": "v1", "site": "north",
                          "alarm": listed[0]}
        assert raised["alarm"]["condition"] == "loop_fault"
        acked = httpx.post(f"{other.url}{API}/alarms/{listed[0]['id']}/ack", json={"note": "seen"}, headers=ADMIN)
        assert acked.status_code == 200
        message = _recv(ws)
        assert (message["transition"], message["alarm"]) == ("acknowledged", acked.json())
        _nothing_more(south, 0.3)


def test_fan_out_between_app_instances_through_the_database(fleet, servers, samples):
    """Each app has its own hub: a message on the other instance can only come through the database."""
    other = servers()
    assert other.app.state.events is not fleet.app.state.events
    with _ws(other, valve_id="v1") as ws:
        result = _post(fleet, samples, 0, 100)
        assert _recv(ws)["prognosis"] == result["prognosis"]


def test_fan_out_to_another_process(fleet, database_url, samples, tmp_path):
    """``valve-health serve`` in its own process pushes what this process ingested."""
    sock = socket.socket()
    sock.bind(("127.0.0.1", 0))
    port = sock.getsockname()[1]
    sock.close()
    env = {**os.environ, "VALVE_HEALTH_DATABASE_URL": database_url, "VALVE_HEALTH_API_KEYS": KEYS}
    process = subprocess.Popen([sys.executable, "-m", "app.cli", "serve", "--no-worker", "--port", str(port),
                                "--log-level", "warning"], env=env, stdout=subprocess.DEVNULL,
                               stderr=open(tmp_path / "serve.log", "wb"))
    try:
        deadline = time.monotonic() + 60
        while True:
            try:
                socket.create_connection(("127.0.0.1", port), timeout=1).close()
                break
            except OSError:
                if process.poll() is not None or time.monotonic() > deadline:
                    raise AssertionError((tmp_path / "serve.log").read_text()) from None
                time.sleep(0.2)
        with connect(f"ws://127.0.0.1:{port}{API}/ws?token=rd-0123456789abcdef", open_timeout=5) as ws:
            assert json.loads(ws.recv(timeout=2))["type"] == "hello"
            result = _post(fleet, samples, 0, 100)
            assert _recv(ws)["prognosis"] == result["prognosis"]
    finally:
        process.terminate()
        process.wait(15)


def _raw_websocket(server, rcvbuf=4096) -> socket.socket:
    """A client that completes the upgrade and then never reads (a tiny receive buffer)."""
    sock = socket.socket()
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, rcvbuf)
    sock.connect((server.host, server.port))
    sock.sendall((f"GET {API}/ws?token=rd-0123456789abcdef HTTP/1.1\r\nHost: {server.host}:{server.port}\r\n"
                  "Upgrade: websocket\r\nConnection: Upgrade\r\nSec-WebSocket-Version: 13\r\n"
                  "Sec-WebSocket-Key: dGhlIHNhbXBsZSBub25jZQ==\r\n\r\n").encode())
    head = b""
    while b"\r\n\r\n" not in head:
        head += sock.recv(1)
    assert head.startswith(b"HTTP/1.1 101"), head
    return sock


def _flood(server, n=400, size=50_000):
    """Dispatch ``n`` synthetic ~``size``-byte events on the server's loop (more than any socket buffers)."""
    from app.events.protocol import PrognosisEvent

    hub = server.app.state.events
    event = PrognosisEvent(valve_id="v1", site="north", last_t=0.0, prognosis={"pad": "x" * size})

    async def flood():
        for _ in range(n):
            hub.dispatch(event)
            await asyncio.sleep(0)

    asyncio.run_coroutine_threadsafe(flood(), hub.loop).result(30)


def _wait_for(condition, timeout_s=5.0):
    deadline = time.monotonic() + timeout_s
    while not condition():
        assert time.monotonic() < deadline, "condition not reached"
        time.sleep(0.05)


def test_slow_client_is_dropped_and_ingestion_never_waits(fleet, samples, monkeypatch):
    hub = fleet.app.state.events
    monkeypatch.setattr(hub, "queue_size", 8)  # new subscriptions fall behind sooner
    stuck = _raw_websocket(fleet)
    try:
        _wait_for(lambda: hub.subscribers == 1)
        _flood(fleet)
        _wait_for(lambda: hub.dropped_clients == 1 and hub.subscribers == 0)
        started = time.perf_counter()
        with _ws(fleet) as healthy:
            _post(fleet, samples, 0, 100)
            assert _recv(healthy)["valve_id"] == "v1"
        assert time.perf_counter() - started < 5
    finally:
        stuck.close()


def test_vanished_clients_are_forgotten(fleet, samples):
    """Clients that disconnect abruptly, one of them mid-message, leave no subscription behind."""
    import struct

    hub = fleet.app.state.events
    gone = _raw_websocket(fleet, rcvbuf=1 << 16)
    _wait_for(lambda: hub.subscribers == 1)
    gone.setsockopt(socket.SOL_SOCKET, socket.SO_LINGER, struct.pack("ii", 1, 0))  # close with RST
    _flood(fleet, n=40)  # the server is writing to it when it goes
    gone.close()
    with _ws(fleet) as quiet:
        quiet.socket.shutdown(socket.SHUT_RDWR)  # gone without a close frame
    _wait_for(lambda: hub.subscribers == 0)
    with _ws(fleet) as ws:
        _post(fleet, samples, 0, 100)
        assert _recv(ws)["valve_id"] == "v1"


@pytest.mark.postgres
def test_large_prognosis_travels_by_reference(postgres_url, monkeypatch, samples):
    """Past the NOTIFY payload limit only (valve_id, last_t) is sent; the listener loads the snapshot."""
    import httpx

    from app.db.engine import Database
    from app.events import protocol
    from app.main import create_app
    from app.settings import Settings
    from app.worker import run_once

    monkeypatch.setattr(protocol, "NOTIFY_PAYLOAD_LIMIT", 10)
    with serve(create_app(Settings(database_url=postgres_url, api_keys=KEYS))) as server:
        db = Database.from_url(postgres_url)
        with httpx.Client(base_url=server.url, headers=ADMIN) as http:
            assert http.put(f"{API}/models/m1", json=model_body()).status_code == 201
            run_once(db)
            db.dispose()
            assert http.put(f"{API}/valves/v1", json={"model_id": "m1", "site": "north"}).status_code == 201
        with _ws(server) as ws:
            result = _post(server, samples, 0, 100)
            message = _recv(ws)
            assert message["site"] == "north"
            assert message["prognosis"] == result["prognosis"]


def _refusal(url, **kwargs):
    with pytest.raises(InvalidStatus) as refused:
        connect(url, open_timeout=5, **kwargs)
    response = refused.value.response
    return response.status_code, json.loads(response.body)["detail"], response.headers


def test_a_bearer_header_opens_the_stream_without_a_key_in_the_url(fleet):
    with connect(f"{fleet.ws_url}{API}/ws", additional_headers={"Authorization": "Bearer rd-0123456789abcdef"},
                 open_timeout=5) as ws:
        assert json.loads(ws.recv(timeout=2))["type"] == "hello"
    status, msg, _ = _refusal(f"{fleet.ws_url}{API}/ws", additional_headers={"Authorization": "Bearer ing-0123456789abcdef"})
    assert (status, msg) == (403, "role 'ingest' may not do this; it needs one of read, admin")


def test_refusals_say_why(fleet):
    assert _refusal(f"{fleet.ws_url}{API}/ws") == (
        401, "missing API key: send Authorization: Bearer KEY or connect with ?token=KEY", ANY_HEADERS)
    assert _refusal(f"{fleet.ws_url}{API}/ws?token=nope-nope-nope-nope")[:2] == (401, "unknown API key")


class _AnyHeaders:
    def __eq__(self, other):
        return True


ANY_HEADERS = _AnyHeaders()


def test_connections_are_capped_per_key_and_overall(servers):
    server = servers(ws_max_connections_per_key=2, ws_max_connections=3)
    with _ws(server), _ws(server):
        status, msg, headers = _refusal(f"{server.ws_url}{API}/ws?token=rd-0123456789abcdef")
        assert (status, msg) == (429, "this key already holds 2 live connections, the most one key may; close one first")
        assert headers["Retry-After"] == "5"
        with _ws(server, token="adm-0123456789abcdef"):
            status, msg, _ = _refusal(f"{server.ws_url}{API}/ws?token=adm-0123456789abcdef")
            assert (status, msg) == (429, "the server holds its maximum of 3 live connections; retry later")
    deadline = time.monotonic() + 5
    while server.app.state.events.subscribers and time.monotonic() < deadline:
        time.sleep(0.02)
    with _ws(server), _ws(server):  # closed connections free their places
        pass


def test_a_browser_origin_must_be_the_service_or_an_allowed_one(servers):
    server = servers(ws_allowed_origins="https://dash.example.com, http://10.0.0.5:8080")
    url = f"{server.ws_url}{API}/ws?token=rd-0123456789abcdef"
    status, msg, _ = _refusal(url, origin="https://evil.example.com")
    assert (status, msg) == (403, "origin 'https://evil.example.com' may not open this WebSocket; "
                                  "VALVE_HEALTH_WS_ALLOWED_ORIGINS lists the allowed ones")
    for origin in (server.url, "https://dash.example.com", "http://10.0.0.5:8080"):
        with connect(url, origin=origin, open_timeout=5) as ws:
            assert json.loads(ws.recv(timeout=2))["type"] == "hello"


def test_failed_keys_on_the_websocket_count_against_the_address(servers):
    server = servers(auth_failures_per_minute=2)
    for k in range(2):
        assert _refusal(f"{server.ws_url}{API}/ws?token=guess-{k:016d}")[0] == 401
    status, msg, headers = _refusal(f"{server.ws_url}{API}/ws?token=rd-0123456789abcdef")
    assert status == 429 and msg.startswith("too many unknown API keys from this address")
    assert 1 <= int(headers["Retry-After"]) <= 60


@pytest.mark.slow
def test_no_key_reaches_the_server_log(database_url, tmp_path):
    """``valve-health serve`` at log level info (uvicorn's access log on): dashboard and WebSocket
    URLs with ?token=, accepted and refused, for every role, leave no key in its output."""
    import httpx

    sock = socket.socket()
    sock.bind(("127.0.0.1", 0))
    port = sock.getsockname()[1]
    sock.close()
    env = {**os.environ, "VALVE_HEALTH_DATABASE_URL": database_url, "VALVE_HEALTH_API_KEYS": KEYS}
    log = tmp_path / "serve.log"
    process = subprocess.Popen([sys.executable, "-m", "app.cli", "serve", "--no-worker", "--port", str(port),
                                "--log-level", "info"], env=env, stdout=open(log, "wb"), stderr=subprocess.STDOUT)
    keys = [entry.split(":")[0] for entry in KEYS.split(",")] + ["wrong-key-0123456789"]
    base = f"http://127.0.0.1:{port}"
    try:
        deadline = time.monotonic() + 60
        while True:
            try:
                socket.create_connection(("127.0.0.1", port), timeout=1).close()
                break
            except OSError:
                if process.poll() is not None or time.monotonic() > deadline:
                    raise AssertionError(log.read_text()) from None
                time.sleep(0.2)
        for key in keys:
            assert httpx.get(f"{base}/?token={key}").status_code == 200
            httpx.get(f"{base}/valves/v1?x=1&token={key}")
            httpx.get(f"{base}{API}/valves?token={key}", headers={"Authorization": f"Bearer {key}"})
            try:
                with connect(f"ws://127.0.0.1:{port}{API}/ws?token={key}", open_timeout=5) as ws:
                    ws.recv(timeout=2)
            except InvalidStatus:
                pass
    finally:
        process.terminate()
        process.wait(15)
    text = log.read_text()
    assert "GET /?token=REDACTED HTTP/1.1" in text  # the access log is on
    assert "WebSocket /api/v1/ws?token=REDACTED" in text
    for key in keys:
        assert key not in text


@pytest.mark.parametrize("line, expected", [
    ('127.0.0.1:5 - "GET /?token=abc HTTP/1.1" 200', '127.0.0.1:5 - "GET /?token=REDACTED HTTP/1.1" 200'),
    ("GET /ws?valve_id=v1&token=abc&site=n", "GET /ws?valve_id=v1&token=REDACTED&site=n"),
    ("GET /ws?TOKEN%3Dabc", "GET /ws?TOKEN%3DREDACTED"),
    ("Authorization: Bearer abc.def", "Authorization: Bearer REDACTED"),
    ("no key here: tokens=3", "no key here: tokens=3"),
    ("[parameters: ('ops', 'https://h/x', 'whsec_MfKQ9r8G+/KY=', '[]')]",
     "[parameters: ('ops', 'https://h/x', 'whsec_REDACTED', '[]')]"),
])
def test_redaction_of_one_line(line, expected):
    from app.log_redaction import redact

    assert redact(line) == expected
