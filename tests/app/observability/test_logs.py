"""``VALVE_HEALTH_LOG_FORMAT=json``: every line of a real ``valve-health serve`` is one JSON
object; a request's lines carry its request id (the client's ``X-Request-ID`` echoed) and valve
id; the start-up line names the database without its password, whether keys are required and
the processes; no key, token or telemetry value reaches any line."""

from __future__ import annotations

import logging

import httpx
import orjson
import pytest
from websockets.sync.client import connect

from app.cli.startup_checks import safe_url
from app.observability.logs import JsonFormatter
from app.observability.requests import request_id_var, valve_id_var
from bench.processes import start_server
from tests.app.conftest import API, model_body

ADMIN, READ = "admin-key-0123456789abcdef", "read-key-0123456789abcdef"
POSITION = 47.123456789  # a telemetry value that must not appear in any log


def test_a_served_process_logs_json_lines_with_ids_and_no_secrets(sqlite_database, samples, tmp_path):
    sqlite_database.reset()
    env = {"VALVE_HEALTH_LOG_FORMAT": "json", "VALVE_HEALTH_API_KEYS": f"{ADMIN}:admin,{READ}:read"}
    server = start_server(sqlite_database.url, env=env, log_dir=tmp_path, log_level="info", worker=False)
    try:
        admin = {"Authorization": f"Bearer {ADMIN}"}
        with httpx.Client(base_url=server.base_url + API, timeout=30, headers=admin) as c:
            assert c.put("/models/m1", json=model_body()).status_code == 201
            assert c.put("/valves/v1", json={"model_id": "m1"}).status_code == 201
            body = samples.slice(0, 50).body(batch_id="b0")
            body["position_deg"][7] = POSITION
            r = c.post("/valves/v1/telemetry", json=body, headers={"X-Request-ID": "logger7-0001"})
            assert r.status_code == 200 and r.headers["x-request-id"] == "logger7-0001"
            bad = c.get("/valves/v1/prognosis", headers={"X-Request-ID": "no spaces; allowed"})
            assert bad.headers["x-request-id"] != "no spaces; allowed" and len(bad.headers["x-request-id"]) == 32
            assert c.get("/valves", headers={"Authorization": "Bearer not-a-key-0123456789"}).status_code == 401
        with connect(f"{server.base_url.replace('http', 'ws')}{API}/ws?token={READ}", open_timeout=10) as ws:
            ws.recv(timeout=10)
    finally:
        server.stop()
    text = server.log_path.read_text()
    lines = [orjson.loads(line) for line in text.splitlines() if line.strip()]  # each line is JSON
    assert ADMIN not in text and READ not in text and "not-a-key" not in text
    assert repr(POSITION) not in text and "47.1234" not in text
    (startup,) = [ln for ln in lines if ln.get("event") == "startup"]
    assert (startup["database"], startup["keys_required"], startup["workers"], startup["refit_worker"]) == (
        sqlite_database.url, True, 1, False)
    access = [ln for ln in lines if ln.get("event") == "request"]
    (posted,) = [ln for ln in access if ln["request_id"] == "logger7-0001"]
    assert (posted["valve_id"], posted["route"], posted["method"], posted["status"]) == (
        "v1", f"{API}/valves/{{valve_id}}/telemetry", "POST", 200)
    assert posted["path"] == f"{API}/valves/v1/telemetry" and posted["duration_ms"] > 0
    # refused by the request guard before any route ran
    assert [(ln["status"], ln["route"]) for ln in access if ln["path"] == f"{API}/valves"] == [(401, "unmatched")]
    ws_line = next(ln for ln in access if ln["path"] == f"{API}/ws")
    assert "token" not in orjson.dumps(ws_line).decode().lower().replace("token=redacted", "")
    assert all({"time", "level", "logger", "message"} <= set(ln) for ln in lines)


def test_json_formatter_adds_ids_extra_fields_and_redacts():
    record = logging.LogRecord("valve_health", logging.WARNING, __file__, 1, "GET /x?token=%s failed", ("s3cret",),
                               None)
    record.event = "probe"
    tokens = request_id_var.set("req-1"), valve_id_var.set("FV-101")
    try:
        doc = orjson.loads(JsonFormatter().format(record))
    finally:
        request_id_var.reset(tokens[0])
        valve_id_var.reset(tokens[1])
    assert doc["message"] == "GET /x?token=REDACTED failed"
    assert (doc["level"], doc["logger"], doc["request_id"], doc["valve_id"], doc["event"]) == (
        "warning", "valve_health", "req-1", "FV-101", "probe")


@pytest.mark.parametrize("url, shown", [
    ("postgresql://svc:s3cret@db.example:5432/fleet", "postgresql://svc@db.example:5432/fleet"),
    ("postgresql://db.example/fleet", "postgresql://db.example/fleet"),
    ("sqlite:///./valve_health.db", "sqlite:///./valve_health.db"),
])
def test_the_startup_database_has_no_password(url, shown):
    assert safe_url(url) == shown


def test_request_id_is_echoed_or_made(client):
    assert client.get("/healthz", headers={"X-Request-ID": "abc-123"}).headers["x-request-id"] == "abc-123"
    made = client.get("/healthz").headers["x-request-id"]
    assert len(made) == 32 and made != client.get("/healthz").headers["x-request-id"]
    assert client.get("/healthz", headers={"X-Request-ID": "x" * 65}).headers["x-request-id"] != "x" * 65
