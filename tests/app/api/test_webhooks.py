"""PUT/GET/DELETE /webhooks: admin-only registration of outbound webhooks; URL, host allow-list,
secret and event types checked with 422s naming the field (the secret never echoed, never
returned); maintenance events queued for their subscribers in the event's own transaction."""

from __future__ import annotations

import pytest

from app.db.engine import Database
from app.models import WebhookDelivery
from app.services.webhooks import enqueue
from tests.app.conftest import API, model_body
from tests.app.webhook_receiver import SECRET

ADMIN, READ = "adm-0123456789abcdef", "rd-0123456789abcdef"
KEYS = f"{ADMIN}:admin,{READ}:read"
HOOK = {"url": "https://hooks.example.com/valves", "secret": SECRET, "events": ["alarm.raised", "alarm.cleared"]}


def _auth(key: str) -> dict[str, str]:
    return {"Authorization": f"Bearer {key}"}


def test_register_change_list_and_delete(make_client):
    client = make_client(api_keys=KEYS)
    created = client.put(f"{API}/webhooks/ops", json=HOOK, headers=_auth(ADMIN))
    assert created.status_code == 201
    view = created.json()
    assert {k: view[k] for k in ("webhook_id", "url", "events", "secret_hint", "deliveries", "recent",
                                 "dead_letters")} == {
        "webhook_id": "ops", "url": HOOK["url"], "events": ["alarm.cleared", "alarm.raised"],
        "secret_hint": "whsec_…LaSw", "deliveries": {"pending": 0, "delivered": 0, "dead": 0},
        "recent": [], "dead_letters": []}
    changed = client.put(f"{API}/webhooks/ops", headers=_auth(ADMIN), json=HOOK | {
        "url": "http://hooks.example.com:8080/v2?site=north", "events": ["maintenance.recorded"]})
    assert changed.status_code == 200
    assert (changed.json()["url"], changed.json()["events"]) == ("http://hooks.example.com:8080/v2?site=north",
                                                                 ["maintenance.recorded"])
    listing = client.get(f"{API}/webhooks", headers=_auth(ADMIN))
    assert listing.status_code == 200
    assert [w["webhook_id"] for w in listing.json()["items"]] == ["ops"]
    assert set(listing.json()["event_types"]) == {"alarm.raised", "alarm.acknowledged", "alarm.silenced",
                                                  "alarm.cleared", "maintenance.recorded"}
    one = client.get(f"{API}/webhooks/ops", headers=_auth(ADMIN))
    assert one.status_code == 200 and one.json()["events"] == ["maintenance.recorded"]
    for response in (created, changed, listing, one):  # the secret is never returned
        assert SECRET[len("whsec_"):][:8] not in response.text
    assert client.delete(f"{API}/webhooks/ops", headers=_auth(ADMIN)).status_code == 204
    assert client.get(f"{API}/webhooks/ops", headers=_auth(ADMIN)).status_code == 404
    assert client.delete(f"{API}/webhooks/ops", headers=_auth(ADMIN)).status_code == 404
    assert client.get(f"{API}/webhooks", headers=_auth(ADMIN)).json()["items"] == []


def test_only_admins_see_or_change_webhooks(make_client):
    client = make_client(api_keys=KEYS)
    assert client.put(f"{API}/webhooks/ops", json=HOOK, headers=_auth(READ)).status_code == 403
    assert client.put(f"{API}/webhooks/ops", json=HOOK).status_code == 401
    assert client.put(f"{API}/webhooks/ops", json=HOOK, headers=_auth(ADMIN)).status_code == 201
    assert client.get(f"{API}/webhooks", headers=_auth(READ)).status_code == 403
    assert client.get(f"{API}/webhooks/ops", headers=_auth(READ)).status_code == 403
    assert client.delete(f"{API}/webhooks/ops", headers=_auth(READ)).status_code == 403
    assert client.get(f"{API}/webhooks/ops", headers=_auth(ADMIN)).status_code == 200


# the secret's bad forms: none may be echoed (only what the problem is)
BAD_SECRETS = [
    ("c2VjcmV0LXNlY3JldC1zZWNyZXQtc2VjcmV0", "secret: must start with 'whsec_' followed by base64 "
                                             "(Standard Webhooks)"),
    ("whsec_not*base64!characters-at-all-xyz", "secret: the part after 'whsec_' must be base64 (A-Z a-z 0-9 + /, "
                                               "optional = padding) of 24-64 bytes"),
    ("whsec_c2hvcnQtc2hvcnQtc2hvcnQ=", "secret: decodes to 17 bytes; the key must be 24-64 random bytes"),
    ("whsec_Q", "secret: the part after 'whsec_' is not valid base64"),
    ("whsec_" + "QUJD" * 30, "secret: decodes to 90 bytes; the key must be 24-64 random bytes"),
    ("whsec_" + "QUJD" * 40, "secret: the part after 'whsec_' must be base64 (A-Z a-z 0-9 + /, "
                             "optional = padding) of 24-64 bytes"),
]


@pytest.mark.parametrize(("secret", "msg"), BAD_SECRETS)
def test_a_bad_secret_is_a_422_that_never_repeats_it(client, secret, msg):
    response = client.put(f"{API}/webhooks/ops", json=HOOK | {"secret": secret})
    assert response.status_code == 422
    assert response.json()["errors"] == [{"loc": ["body", "secret"], "msg": msg, "type": "invalid_secret"}]
    assert secret[len("whsec_"):] not in response.text
    assert client.get(f"{API}/webhooks/ops").status_code == 404  # nothing stored


BAD_URLS = [
    ("ftp://hooks.example.com/x", "url: scheme must be http or https, was 'ftp'", "invalid_url"),
    ("hooks.example.com/x", "url: scheme must be http or https, was ''", "invalid_url"),
    ("https:///no-host", "url: has no host", "invalid_url"),
    ("https://user:pw@hooks.example.com/x", "url: must not carry credentials (user:password@); the signature "
                                            "authenticates the deliveries", "invalid_url"),
    ("https://hooks.example.com:99999/x", "url: is not a URL (Port out of range 0-65535)", "invalid_url"),
    ("https://hooks.example.com/a b", "url: must not hold spaces or control characters", "invalid_url"),
    ("https://hooks.example.com/x#frag", "url: must not have a #fragment", "invalid_url"),
]


@pytest.mark.parametrize(("url", "msg", "type_"), BAD_URLS)
def test_a_bad_url_is_a_422_naming_it(client, url, msg, type_):
    response = client.put(f"{API}/webhooks/ops", json=HOOK | {"url": url})
    assert response.status_code == 422
    assert response.json()["errors"] == [{"loc": ["body", "url"], "msg": msg, "type": type_}]
    assert client.get(f"{API}/webhooks/ops").status_code == 404


def test_hosts_are_limited_by_the_allow_list(make_client):
    client = make_client(webhook_hosts="hooks.example.com, 127.0.0.1,[::1]")
    for url in ("https://HOOKS.example.com/x", "http://127.0.0.1:9/x", "http://[::1]:9/x"):
        assert client.put(f"{API}/webhooks/ops", json=HOOK | {"url": url}).status_code in (200, 201), url
    refused = client.put(f"{API}/webhooks/ops", json=HOOK | {"url": "https://evil.example.net/x"})
    assert refused.status_code == 422
    assert refused.json()["errors"] == [{
        "loc": ["body", "url"], "type": "host_not_allowed",
        "msg": "url: host 'evil.example.net' is not in VALVE_HEALTH_WEBHOOK_HOSTS (hooks.example.com, 127.0.0.1, ::1)"}]
    assert client.get(f"{API}/webhooks/ops").json()["url"] == "http://[::1]:9/x"  # the refused PUT changed nothing


def test_the_allow_list_setting_refuses_urls_for_hosts():
    from pydantic import ValidationError

    from app.settings import Settings

    with pytest.raises(ValidationError, match=r"entry 1 \('https://x.example.com'\) is not a host name"):
        Settings(webhook_hosts="a.example.com,https://x.example.com")


@pytest.mark.parametrize(("events", "loc", "fragment"), [
    (["alarm.raised", "alarm.exploded"], ["body", "events", 1], "events: Input should be 'alarm.raised'"),
    ([], ["body", "events"], "events: List should have at least 1 item"),
    ("alarm.raised", ["body", "events"], "events: Input should be a valid list"),
])
def test_unknown_event_types_are_a_422(client, events, loc, fragment):
    response = client.put(f"{API}/webhooks/ops", json=HOOK | {"events": events})
    assert response.status_code == 422
    [item] = response.json()["errors"]
    assert item["loc"] == loc and item["msg"].startswith(fragment), item
    assert client.get(f"{API}/webhooks/ops").status_code == 404


def test_maintenance_events_are_queued_for_subscribers_only(client, database_url):
    assert client.put(f"{API}/models/m1", json=model_body()).status_code == 201
    assert client.put(f"{API}/valves/v1", json={"model_id": "m1"}).status_code == 201
    assert client.put(f"{API}/webhooks/ops", json=HOOK | {"events": ["maintenance.recorded"]}).status_code == 201
    assert client.put(f"{API}/webhooks/alarms-only", json=HOOK).status_code == 201
    event = client.post(f"{API}/valves/v1/events", json={"kind": "inspected", "t": 1_700_000_000.0,
                                                         "note": "WO-4711"})
    assert event.status_code == 201
    [delivery] = client.get(f"{API}/webhooks/ops").json()["recent"]
    assert {k: delivery[k] for k in ("event_type", "state", "attempts", "last_status", "delivered_at")} == {
        "event_type": "maintenance.recorded", "state": "pending", "attempts": 0, "last_status": None,
        "delivered_at": None}
    assert delivery["message_id"].startswith("msg_") and len(delivery["message_id"]) == 36
    payload = delivery["payload"]
    assert payload["type"] == "maintenance.recorded" and payload["timestamp"].endswith("Z")
    assert {k: payload["data"][k] for k in ("id", "valve_id", "kind", "t", "note", "life", "starts_life")} == {
        "id": event.json()["id"], "valve_id": "v1", "kind": "inspected", "t": 1_700_000_000.0, "note": "WO-4711",
        "life": 1, "starts_life": None}
    assert client.get(f"{API}/webhooks/ops").json()["deliveries"] == {"pending": 1, "delivered": 0, "dead": 0}
    assert client.get(f"{API}/webhooks/alarms-only").json()["recent"] == []
    # an event refused (409: before the valve's last event) queues nothing
    assert client.post(f"{API}/valves/v1/events", json={"kind": "inspected", "t": 1.0}).status_code == 409
    assert len(client.get(f"{API}/webhooks/ops").json()["recent"]) == 1


def test_enqueue_writes_in_the_callers_transaction(client, database_url):
    assert client.put(f"{API}/webhooks/a", json=HOOK).status_code == 201
    assert client.put(f"{API}/webhooks/b", json=HOOK | {"events": ["alarm.raised"]}).status_code == 201
    db = Database.from_url(database_url)
    try:
        with pytest.raises(RuntimeError), db.write() as session:
            assert enqueue(session, "alarm.raised", {"alarm_id": 1}) == 2
            raise RuntimeError("the change it reports failed")
        with db.write() as session:
            assert enqueue(session, "alarm.cleared", {"alarm_id": 1}) == 1  # only a subscribes to it
            assert enqueue(session, "alarm.silenced", {"alarm_id": 1}) == 0
            with pytest.raises(ValueError, match="'alarm.exploded' is not in the registry"):
                enqueue(session, "alarm.exploded", {})
        with db.read() as session:
            rows = session.query(WebhookDelivery).all()
            assert [(r.webhook_id, r.event_type, r.state) for r in rows] == [("a", "alarm.cleared", "pending")]
    finally:
        db.dispose()
