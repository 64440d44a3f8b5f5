"""Telemetry to a signed webhook through the running service: a served app with its in-process
worker, a batch over HTTP with a broken 4-20 mA loop raises an alarm, and the receiver on
loopback gets alarm.raised (after a failed first try), then alarm.acknowledged and alarm.cleared,
each verified with the Standard Webhooks reference library."""

from __future__ import annotations

import json
import time

import httpx

from tests.app.conftest import API, model_body
from tests.app.webhook_receiver import SECRET, receiver
from tests.live_server import serve

ADMIN_KEY = "adm-0123456789abcdef"
EVENTS = ["alarm.raised", "alarm.acknowledged", "alarm.cleared"]


def test_a_loop_fault_alarm_reaches_the_receiver_signed(database_url, samples):
    from app.main import create_app
    from app.settings import Settings

    settings = Settings(database_url=database_url, api_keys=f"{ADMIN_KEY}:admin:Alice Smith", webhook_poll_s=0.05,
                        webhook_backoff_base_s=0.2, webhook_hosts="127.0.0.1")
    with receiver([500, 200]) as hook, serve(create_app(settings, start_worker=True)) as server, httpx.Client(
            base_url=server.url, headers={"Authorization": f"Bearer {ADMIN_KEY}"}, timeout=30) as http:
        assert http.put(f"{API}/webhooks/ops", json={"url": hook.url, "secret": SECRET, "events": EVENTS}
                        ).status_code == 201
        assert http.put(f"{API}/models/m1", json=model_body()).status_code == 201
        assert http.put(f"{API}/valves/v1", json={"model_id": "m1", "site": "north"}).status_code == 201
        faulty = samples.slice(0, 100).body()
        faulty["command_ma"][3] = 2.0  # NE 43: a broken loop
        assert http.post(f"{API}/valves/v1/telemetry", json=faulty).status_code == 200
        raised = hook.wait_for(2)
        [alarm] = http.get(f"{API}/alarms").json()["items"]
        assert http.post(f"{API}/alarms/{alarm['id']}/ack", json={"note": "loop checked"}).status_code == 200
        hook.wait_for(3)
        assert http.post(f"{API}/valves/v1/telemetry", json=samples.slice(100, 200).body()).status_code == 200
        got = hook.wait_for(4)
        deadline = time.monotonic() + 20
        while (deliveries := http.get(f"{API}/webhooks/ops").json())["deliveries"]["delivered"] < 3:
            assert time.monotonic() < deadline, deliveries  # the worker records the last answer
            time.sleep(0.05)
    assert [r.status for r in got] == [500, 200, 200, 200]
    assert all(r.verified for r in got)
    bodies = [json.loads(r.body) for r in got]
    assert [b["type"] for b in bodies] == ["alarm.raised", "alarm.raised", "alarm.acknowledged", "alarm.cleared"]
    assert raised[0].headers["webhook-id"] == raised[1].headers["webhook-id"]  # the retry: the same id
    assert len({r.headers["webhook-id"] for r in got}) == 3
    first = bodies[0]["data"]
    assert {k: first[k] for k in ("id", "valve_id", "site", "condition", "severity", "state", "acknowledged")} == {
        "id": alarm["id"], "valve_id": "v1", "site": "north", "condition": "loop_fault",
        "severity": "check_function", "state": "active", "acknowledged": False}
    assert (bodies[2]["data"]["acknowledged_by"], bodies[2]["data"]["ack_note"]) == ("Alice Smith", "loop checked")
    assert bodies[3]["data"]["state"] == "cleared"
    assert deliveries["deliveries"] == {"pending": 0, "delivered": 3, "dead": 0}
    assert [d["attempts"] for d in deliveries["recent"]] == [1, 1, 2]  # newest first
