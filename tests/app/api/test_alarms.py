"""Alarms: raised once per condition and cleared when it goes, acknowledged and silenced with the
name of the key, the full history kept; the listing's filters and every refusal."""

from __future__ import annotations

import time
from datetime import UTC, datetime, timedelta

import pytest

from app.services.alarms import raise_stale_alarms
from tests.app.conftest import API, T0, model_body

ADMIN_KEY, READ_KEY, PLAIN_ADMIN_KEY = "adm-0123456789abcdef", "rd-0123456789abcdef", "adm2-0123456789abcdef"
KEYS = f"{ADMIN_KEY}:admin:Alice Smith,{READ_KEY}:read:control room,{PLAIN_ADMIN_KEY}:admin"
ADMIN = {"Authorization": f"Bearer {ADMIN_KEY}"}
READ = {"Authorization": f"Bearer {READ_KEY}"}


@pytest.fixture
def keyed(make_client, db):
    """A keyed API with model m1 (surrogate fitted) and valves v1 (north), v2 (south)."""
    from app.worker import run_once

    client = make_client(api_keys=KEYS)
    assert client.put(f"{API}/models/m1", json=model_body(), headers=ADMIN).status_code == 201
    assert run_once(db) is not None
    for vid, site in (("v1", "north"), ("v2", "south")):
        assert client.put(f"{API}/valves/{vid}", json={"model_id": "m1", "site": site}, headers=ADMIN).status_code == 201
    return client


def _post(client, samples, start, stop, *, valve_id="v1", faults=()):
    body = samples.slice(start, stop).body()
    for i in faults:
        body["command_ma"][i] = 2.0
    response = client.post(f"{API}/valves/{valve_id}/telemetry", json=body, headers=ADMIN)
    assert response.status_code == 200, response.text
    return response.json()


def _alarms(client, **params):
    response = client.get(f"{API}/alarms", params=params, headers=READ)
    assert response.status_code == 200, response.text
    return response.json()


def test_raised_once_per_condition_and_cleared_when_it_goes(keyed, samples):
    _post(keyed, samples, 0, 100)  # learning: no alarm
    assert _alarms(keyed, state="all")["total"] == 0
    _post(keyed, samples, 100, 200, faults=(3,))
    _post(keyed, samples, 200, 300, faults=(5, 6))  # the same condition: no second alarm
    page = _alarms(keyed)
    assert page["total"] == 1
    alarm = page["items"][0]
    assert {k: alarm[k] for k in ("valve_id", "site", "life", "condition", "severity", "state", "acknowledged",
                                  "acknowledged_by", "silenced", "cleared_at")} == {
        "valve_id": "v1", "site": "north", "life": 1, "condition": "loop_fault", "severity": "check_function",
        "state": "active", "acknowledged": False, "acknowledged_by": None, "silenced": False, "cleared_at": None}
    assert alarm["message"].startswith("1 command samples outside 3.6..21 mA")  # as first raised
    _post(keyed, samples, 300, 400)  # clean again
    cleared = keyed.get(f"{API}/alarms/{alarm['id']}", headers=READ).json()
    assert cleared["state"] == "cleared" and cleared["cleared_at"] is not None
    assert [(h["kind"], h["by"]) for h in cleared["history"]] == [("raised", "system"), ("cleared", "system")]
    # cleared but not acknowledged: still open
    assert [a["id"] for a in _alarms(keyed)["items"]] == [alarm["id"]]
    assert _alarms(keyed, state="active")["total"] == 0
    # the condition returns: a new alarm
    _post(keyed, samples, 400, 500, faults=(0,))
    active = _alarms(keyed, state="active")["items"]
    assert len(active) == 1 and active[0]["id"] != alarm["id"]


def test_acknowledge_records_the_keys_name_when_and_a_note(keyed, samples):
    _post(keyed, samples, 0, 100, faults=(1,))
    alarm_id = _alarms(keyed)["items"][0]["id"]
    assert keyed.post(f"{API}/alarms/{alarm_id}/ack", json={}, headers=READ).status_code == 403
    before = datetime.now(UTC)
    acked = keyed.post(f"{API}/alarms/{alarm_id}/ack", json={"note": "loop checked, WO-12"}, headers=ADMIN)
    assert acked.status_code == 200, acked.text
    view = acked.json()
    assert (view["acknowledged"], view["acknowledged_by"], view["ack_note"], view["state"]) == (
        True, "Alice Smith", "loop checked, WO-12", "active")
    assert before <= datetime.fromisoformat(view["acknowledged_at"]) <= datetime.now(UTC)
    again = keyed.post(f"{API}/alarms/{alarm_id}/ack", json={}, headers=ADMIN)
    assert again.status_code == 409 and again.json()["type"] == "already_acknowledged"
    assert again.json()["detail"].startswith(f"alarm {alarm_id} was already acknowledged by Alice Smith at ")
    missing = keyed.post(f"{API}/alarms/999999/ack", json={}, headers=ADMIN)
    assert missing.status_code == 404 and missing.json()["errors"][0]["loc"] == ["path", "alarm_id"]
    assert missing.json()["detail"] == "alarm 999999 does not exist"
    assert keyed.post(f"{API}/alarms/0/ack", json={}, headers=ADMIN).status_code == 422
    assert keyed.post(f"{API}/alarms/{alarm_id}/ack", json={"bogus": 1}, headers=ADMIN).status_code == 422
    assert keyed.post(f"{API}/alarms/{alarm_id}/ack", json={"note": "x" * 501}, headers=ADMIN).status_code == 422
    assert _alarms(keyed, state="acknowledged")["total"] == 1 and _alarms(keyed, state="unacknowledged")["total"] == 0
    # acknowledged and cleared: no longer open, and the history says who
    _post(keyed, samples, 100, 200)
    assert _alarms(keyed)["total"] == 0
    history = keyed.get(f"{API}/alarms/{alarm_id}", headers=READ).json()["history"]
    assert [(h["kind"], h["by"], h["note"]) for h in history] == [
        ("raised", "system", None), ("acknowledged", "Alice Smith", "loop checked, WO-12"), ("cleared", "system", None)]


def test_an_unnamed_key_is_shown_by_its_role_and_a_fingerprint(keyed, samples):
    import hashlib

    _post(keyed, samples, 0, 100, faults=(1,))
    alarm_id = _alarms(keyed)["items"][0]["id"]
    view = keyed.post(f"{API}/alarms/{alarm_id}/ack", json={},
                      headers={"Authorization": f"Bearer {PLAIN_ADMIN_KEY}"}).json()
    assert view["acknowledged_by"] == "admin key " + hashlib.sha256(PLAIN_ADMIN_KEY.encode()).hexdigest()[:6]
    assert PLAIN_ADMIN_KEY not in str(view)


def test_silence_until_a_time_and_its_refusals(keyed, samples):
    _post(keyed, samples, 0, 100, faults=(1,))
    alarm_id = _alarms(keyed)["items"][0]["id"]
    url = f"{API}/alarms/{alarm_id}/silence"
    past = (datetime.now(UTC) - timedelta(minutes=1)).isoformat()
    refused = keyed.post(url, json={"until": past}, headers=ADMIN)
    assert refused.status_code == 422 and refused.json()["errors"][0]["loc"] == ["body", "until"]
    assert refused.json()["type"] == "past_time"
    for body in ({}, {"until": "2030-01-01T00:00:00Z", "for_s": 60}, {"for_s": 0}, {"for_s": 1e9},
                 {"until": "2030-01-01T00:00:00"}, {"until": "tomorrow"}):
        assert keyed.post(url, json=body, headers=ADMIN).status_code == 422, body
    assert keyed.post(url, json={"for_s": 60}, headers=READ).status_code == 403
    assert keyed.post(f"{API}/alarms/424242/silence", json={"for_s": 60}, headers=ADMIN).status_code == 404
    assert keyed.get(f"{API}/alarms/{alarm_id}", headers=READ).json()["history"][-1]["kind"] == "raised"
    silenced = keyed.post(url, json={"for_s": 3600, "note": "loop rework tonight"}, headers=ADMIN)
    assert silenced.status_code == 200, silenced.text
    view = silenced.json()
    until = datetime.fromisoformat(view["silenced_until"])
    assert view["silenced"] is True and timedelta(seconds=3590) < until - datetime.now(UTC) <= timedelta(seconds=3600)
    assert [a["id"] for a in _alarms(keyed, state="silenced")["items"]] == [alarm_id]
    later = keyed.post(url, json={"until": "2099-01-01T00:00:00Z"}, headers=ADMIN)
    assert later.status_code == 422 and later.json()["type"] == "too_far"
    history = keyed.get(f"{API}/alarms/{alarm_id}", headers=READ).json()["history"]
    assert [(h["kind"], h["by"], h["note"]) for h in history] == [
        ("raised", "system", None), ("silenced", "Alice Smith", "loop rework tonight")]
    assert datetime.fromisoformat(history[-1]["silenced_until"]) == until
    _post(keyed, samples, 100, 200)  # cleared: nothing left to silence
    cleared = keyed.post(url, json={"for_s": 60}, headers=ADMIN)
    assert cleared.status_code == 409 and cleared.json()["type"] == "alarm_cleared"


def test_listing_filters_by_state_valve_and_site(keyed, samples):
    _post(keyed, samples, 0, 100, faults=(1,))
    _post(keyed, samples, 0, 100, valve_id="v2", faults=(2,))
    assert _alarms(keyed)["total"] == 2
    assert [a["valve_id"] for a in _alarms(keyed, valve_id="v2")["items"]] == ["v2"]
    assert [a["site"] for a in _alarms(keyed, site="north")["items"]] == ["north"]
    assert _alarms(keyed, site="east")["total"] == 0
    assert _alarms(keyed, state="cleared")["total"] == 0
    assert keyed.get(f"{API}/alarms", params={"state": "bogus"}, headers=READ).status_code == 422
    assert keyed.get(f"{API}/alarms", params={"valve_id": "bad id"}, headers=READ).status_code == 422
    assert keyed.get(f"{API}/alarms").status_code == 401
    assert keyed.get(f"{API}/alarms/77", headers=READ).status_code == 404
    page = _alarms(keyed, state="all", limit=1, offset=1)
    assert (page["total"], len(page["items"]), page["limit"], page["offset"]) == (2, 1, 1, 1)


def test_stale_telemetry_raises_an_alarm_once_and_a_new_batch_clears_it(client, db, samples):
    body = model_body()
    body["ne107"] = {"stale_after_s": 0.3}
    client.put(f"{API}/models/m1", json=body)
    client.put(f"{API}/valves/v1", json={"model_id": "m1", "site": "north"})
    client.post(f"{API}/valves/v1/telemetry", json=samples.slice(0, 50).body())
    assert raise_stale_alarms(db) == 0  # not stale yet
    time.sleep(0.4)
    assert raise_stale_alarms(db) == 1
    assert raise_stale_alarms(db) == 0  # raised once
    alarm = client.get(f"{API}/alarms").json()["items"][0]
    assert (alarm["condition"], alarm["severity"], alarm["state"]) == ("stale_telemetry", "check_function", "active")
    assert alarm["message"].endswith("(limit 0.3 s)")
    client.post(f"{API}/valves/v1/telemetry", json=samples.slice(50, 100).body())
    assert client.get(f"{API}/alarms/{alarm['id']}").json()["state"] == "cleared"
    time.sleep(0.4)
    assert raise_stale_alarms(db) == 1  # stale again: a new alarm


def test_a_replacement_clears_the_valves_alarms(client, samples):
    from app.worker import run_once  # noqa: F401

    client.put(f"{API}/models/m1", json=model_body())
    client.put(f"{API}/valves/v1", json={"model_id": "m1"})
    body = samples.slice(0, 50).body()
    body["command_ma"][0] = 23.0
    client.post(f"{API}/valves/v1/telemetry", json=body)
    alarm_id = client.get(f"{API}/alarms").json()["items"][0]["id"]
    event = client.post(f"{API}/valves/v1/events", json={"kind": "replaced", "t": T0 + 60.0, "note": "WO-1"})
    assert event.status_code == 201
    alarm = client.get(f"{API}/alarms/{alarm_id}").json()
    assert alarm["state"] == "cleared" and alarm["history"][-1]["note"] == "the valve was replaced"
    assert alarm["acknowledged_by"] is None
    # the open API acknowledges as "open API"
    assert client.post(f"{API}/alarms/{alarm_id}/ack", json={}).json()["acknowledged_by"] == "open API"


def test_every_transition_queues_its_webhook_event(client, db, samples):
    from sqlalchemy import select

    from app.models import WebhookDelivery

    secret = "whsec_MfKQ9r8GKYqrTwjUPD8ILPZIo2LaLaSw"
    events = ["alarm.raised", "alarm.acknowledged", "alarm.silenced", "alarm.cleared"]
    hook = {"url": "https://hooks.example.com/alarms", "secret": secret, "events": events}
    assert client.put(f"{API}/webhooks/ops", json=hook).status_code == 201
    client.put(f"{API}/models/m1", json=model_body())
    client.put(f"{API}/valves/v1", json={"model_id": "m1", "site": "north"})
    faulty = samples.slice(0, 50).body()
    faulty["command_ma"][0] = 1.0
    client.post(f"{API}/valves/v1/telemetry", json=faulty)
    alarm_id = client.get(f"{API}/alarms").json()["items"][0]["id"]
    client.post(f"{API}/alarms/{alarm_id}/silence", json={"for_s": 60})
    client.post(f"{API}/alarms/{alarm_id}/ack", json={"note": "seen"})
    client.post(f"{API}/valves/v1/telemetry", json=samples.slice(50, 100).body())
    with db.read() as session:
        queued = session.scalars(select(WebhookDelivery).order_by(WebhookDelivery.id)).all()
        bodies = [(d.event_type, __import__("orjson").loads(d.body)) for d in queued]
    assert [t for t, _ in bodies] == ["alarm.raised", "alarm.silenced", "alarm.acknowledged", "alarm.cleared"]
    final = client.get(f"{API}/alarms/{alarm_id}").json()
    del final["history"]
    assert bodies[-1][1]["data"] == final  # the alarm as it stood after the transition
    assert [b["data"]["acknowledged_by"] for _, b in bodies] == [None, None, "open API", "open API"]
