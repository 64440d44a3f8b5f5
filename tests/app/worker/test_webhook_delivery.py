"""Webhook delivery against a receiver on loopback that verifies every signature with the
Standard Webhooks reference library: retries with exponential backoff and the same webhook-id
until delivered, dead letters after the last try (visible in the API), 410, Retry-After,
timeouts, the host allow-list, several workers sharing the outbox, and a worker process killed
mid-request whose delivery another worker finishes."""

from __future__ import annotations

import json
import re
import threading
import time
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import replace
from pathlib import Path

import pytest

from app.services.webhooks import enqueue
from app.worker.webhook_delivery import USER_AGENT, DeliveryPolicy, DeliveryThread
from bench.processes import start_worker
from tests.app.conftest import API
from tests.app.webhook_receiver import SECRET, receiver

POLICY = DeliveryPolicy(max_attempts=4, backoff_base_s=0.2, backoff_cap_s=5.0, timeout_s=2.0, lease_s=10.0,
                        poll_s=0.02, concurrency=2)
ALARM = {"alarm_id": 7, "valve_id": "v1", "category": "maintenance_required"}
SLACK_S = 0.6  # poll period, thread wake-ups and a loaded 2-core machine


@contextmanager
def delivering(db, policy: DeliveryPolicy = POLICY, workers: int = 1) -> Iterator[None]:
    stop = threading.Event()
    threads = [DeliveryThread(db, policy, stop=stop, worker_id=f"test-{i}") for i in range(workers)]
    for thread in threads:
        thread.start()
    try:
        yield
    finally:
        stop.set()
        for thread in threads:
            thread.join(30)


def _documented_verify():
    """The ``verify`` function docs/api.md shows receivers."""
    text = (Path(__file__).parents[3] / "docs" / "api.md").read_text()
    [code] = [block for block in re.findall(r"```python\n(.*?)```", text, re.DOTALL) if "def verify(" in block]
    namespace: dict = {}
    exec(code, namespace)  # noqa: S102 (our own documentation)
    return namespace["verify"]


def _register(client, url, webhook_id="ops", events=("alarm.raised",)):
    response = client.put(f"{API}/webhooks/{webhook_id}", json={"url": url, "secret": SECRET, "events": list(events)})
    assert response.status_code == 201, response.text


def _enqueue(db, event_type="alarm.raised", data=ALARM) -> None:
    with db.write() as session:
        assert enqueue(session, event_type, data) >= 1


def _wait_state(client, state, webhook_id="ops", n=1, timeout_s=20.0) -> dict:
    deadline = time.monotonic() + timeout_s
    while True:
        view = client.get(f"{API}/webhooks/{webhook_id}").json()
        if view["deliveries"][state] >= n or time.monotonic() > deadline:
            return view
        time.sleep(0.02)


def test_retries_back_off_keep_the_id_and_end_delivered(client, db):
    with receiver([500, 500, 200]) as hook:
        _register(client, hook.url)
        _enqueue(db)
        with delivering(db):
            view = _wait_state(client, "delivered")
            time.sleep(3 * POLICY.backoff_base_s)  # nothing after the success
        got = hook.received
    assert [r.status for r in got] == [500, 500, 200]
    assert all(r.verified for r in got)  # the reference library accepts every signature
    verify = _documented_verify()
    assert all(verify(SECRET, r.headers, r.body) for r in got)  # and so does the function in the docs
    assert not verify(SECRET, got[0].headers, got[0].body + b" ")
    assert len({r.headers["webhook-id"] for r in got}) == 1 and got[0].headers["webhook-id"].startswith("msg_")
    assert len({r.body for r in got}) == 1  # byte for byte the same body on every try
    body = json.loads(got[0].body)
    assert set(body) == {"type", "timestamp", "data"}
    assert (body["type"], body["data"]) == ("alarm.raised", ALARM)
    for r in got:
        assert abs(int(r.headers["webhook-timestamp"]) - time.time()) < 30
        assert r.headers["webhook-signature"].startswith("v1,")
        assert (r.path, r.headers["content-type"], r.headers["user-agent"]) == (
            "/hooks/valves", "application/json", USER_AGENT)
    gaps = [b.at - a.at for a, b in zip(got, got[1:])]
    # try n waits min(cap, base 2^(n-1)) less up to 20%: 0.16-0.2 s, then 0.32-0.4 s
    assert 0.8 * 0.2 - 0.01 <= gaps[0] <= 0.2 + SLACK_S, gaps
    assert 0.8 * 0.4 - 0.01 <= gaps[1] <= 0.4 + SLACK_S, gaps
    assert view["deliveries"] == {"pending": 0, "delivered": 1, "dead": 0}
    [delivery] = view["recent"]
    assert {k: delivery[k] for k in ("message_id", "event_type", "state", "attempts", "last_status", "last_error",
                                     "next_attempt_at")} == {
        "message_id": got[0].headers["webhook-id"], "event_type": "alarm.raised", "state": "delivered",
        "attempts": 3, "last_status": 200, "last_error": None, "next_attempt_at": None}
    assert delivery["delivered_at"] is not None and view["dead_letters"] == []


def test_the_receiver_refuses_a_signature_made_with_another_secret(client, db):
    with receiver([200], secret="whsec_" + "QUJD" * 8) as hook:  # the oracle itself: not our secret
        _register(client, hook.url)
        _enqueue(db)
        with delivering(db):
            _wait_state(client, "delivered")
    assert [r.verified for r in hook.received] == [False]


def test_a_delivery_is_dead_after_the_last_try_and_shows_as_a_dead_letter(client, db):
    policy = replace(POLICY, max_attempts=3)
    with receiver([503]) as hook:
        _register(client, hook.url)
        _enqueue(db)
        with delivering(db, policy):
            view = _wait_state(client, "dead")
            time.sleep(1.0)  # the backoff after try 3 would be 0.8 s: no fourth try
        got = hook.received
    assert [r.status for r in got] == [503, 503, 503]
    assert len({r.headers["webhook-id"] for r in got}) == 1 and all(r.verified for r in got)
    assert view["deliveries"] == {"pending": 0, "delivered": 0, "dead": 1}
    [dead] = view["dead_letters"]
    assert {k: dead[k] for k in ("state", "attempts", "last_status", "last_error", "delivered_at",
                                 "next_attempt_at")} == {
        "state": "dead", "attempts": 3, "last_status": 503, "last_error": "HTTP 503", "delivered_at": None,
        "next_attempt_at": None}
    assert dead["payload"]["data"] == ALARM and view["recent"] == [dead]
    assert client.get(f"{API}/webhooks").json()["items"][0]["deliveries"] == {"pending": 0, "delivered": 0,
                                                                              "dead": 1}


def test_a_dead_letter_can_be_sent_again_with_the_same_id(client, db):
    policy = replace(POLICY, max_attempts=2)
    with receiver([503, 503, 200]) as hook:
        _register(client, hook.url)
        _register(client, hook.url, "other", events=("alarm.cleared",))
        _enqueue(db)
        with delivering(db, policy):
            dead = _wait_state(client, "dead")["dead_letters"][0]
            retry = f"{API}/webhooks/ops/deliveries/{dead['id']}/retry"
            assert client.post(f"{API}/webhooks/other/deliveries/{dead['id']}/retry").status_code == 404
            assert client.post(f"{API}/webhooks/ops/deliveries/999999/retry").status_code == 404
            again = client.post(retry)
            assert again.status_code == 200, again.text
            assert (again.json()["state"], again.json()["attempts"], again.json()["message_id"]) == (
                "pending", 0, dead["message_id"])
            view = _wait_state(client, "delivered")
            assert client.post(retry).status_code == 200  # a delivered one may be sent again too
            hook.wait_for(4)
            _wait_state(client, "delivered")
    assert [r.status for r in hook.received] == [503, 503, 200, 200]
    assert {r.headers["webhook-id"] for r in hook.received} == {dead["message_id"]}
    assert all(r.verified for r in hook.received)
    assert view["recent"][0]["attempts"] == 1 and view["dead_letters"] == []


def test_a_pending_delivery_is_not_retried_by_hand(client, db):
    _register(client, "https://hooks.example.com/x")
    _enqueue(db)
    [pending] = client.get(f"{API}/webhooks/ops").json()["recent"]
    response = client.post(f"{API}/webhooks/ops/deliveries/{pending['id']}/retry")
    assert response.status_code == 409
    body = response.json()
    assert body["type"] == "delivery_pending"
    assert body["detail"] == (f"delivery {pending['id']} is pending (0 tries so far); the worker tries it "
                              "again by itself")
    assert client.get(f"{API}/webhooks/ops").json()["recent"] == [pending]  # nothing changed


def test_gone_stops_at_once_and_retry_after_is_honoured(client, db):
    with receiver([410]) as gone, receiver([429, 200], headers={"Retry-After": "1"}) as busy:
        _register(client, gone.url, "gone")
        _register(client, busy.url, "busy")
        _enqueue(db)
        with delivering(db):
            _wait_state(client, "dead", "gone")
            busy_view = _wait_state(client, "delivered", "busy")
            time.sleep(0.5)
    assert [r.status for r in gone.received] == [410]
    dead = client.get(f"{API}/webhooks/gone").json()["dead_letters"][0]
    assert (dead["attempts"], dead["last_status"], dead["last_error"]) == (
        1, 410, "410 Gone: the receiver wants no more deliveries")
    assert [r.status for r in busy.received] == [429, 200]
    assert busy.received[1].at - busy.received[0].at >= 1.0 - 0.01  # Retry-After: 1 over a 0.2 s backoff
    assert busy_view["recent"][0]["attempts"] == 2
    # one event, two receivers: the same webhook-id for both
    assert gone.received[0].headers["webhook-id"] == busy.received[0].headers["webhook-id"]


def test_a_request_that_times_out_is_tried_again(client, db):
    policy = replace(POLICY, timeout_s=0.3)
    with receiver([200], delays_s=[2.0]) as hook:
        _register(client, hook.url)
        _enqueue(db)
        with delivering(db, policy):
            view = _wait_state(client, "delivered")
    assert len(hook.received) == 2 and hook.received[0].headers["webhook-id"] == hook.received[1].headers["webhook-id"]
    assert view["recent"][0]["attempts"] == 2


def test_a_host_no_longer_allowed_is_never_called(client, db):
    policy = replace(POLICY, max_attempts=2, hosts=("hooks.example.com",))
    with receiver([200]) as hook:
        _register(client, hook.url)  # registered while any host was allowed
        _enqueue(db)
        with delivering(db, policy):
            view = _wait_state(client, "dead")
    assert hook.received == []
    dead = view["dead_letters"][0]
    assert (dead["attempts"], dead["last_status"], dead["last_error"]) == (
        2, None, "host '127.0.0.1' is not in VALVE_HEALTH_WEBHOOK_HOSTS; not sent")


def test_several_workers_deliver_each_event_once(client, db):
    with receiver([200]) as hook:
        _register(client, hook.url)
        for k in range(30):
            _enqueue(db, data={"alarm_id": k})
        with delivering(db, workers=3):
            _wait_state(client, "delivered", n=30)
        ids = [r.headers["webhook-id"] for r in hook.received]
    assert len(ids) == 30 and len(set(ids)) == 30  # each event once (nothing claimed twice)
    assert sorted(json.loads(r.body)["data"]["alarm_id"] for r in hook.received) == list(range(30))


@pytest.mark.slow
def test_a_worker_killed_mid_request_leaves_the_delivery_to_the_next(client, db, database_url, tmp_path):
    env = {"VALVE_HEALTH_WEBHOOK_TIMEOUT_S": "3", "VALVE_HEALTH_WEBHOOK_LEASE_S": "10",
           "VALVE_HEALTH_WEBHOOK_POLL_S": "0.05", "VALVE_HEALTH_WEBHOOK_BACKOFF_BASE_S": "0.2"}
    with receiver([200], delays_s=[60.0]) as hook:
        _register(client, hook.url)
        _enqueue(db)
        first = start_worker(database_url, log_dir=tmp_path, env=env)
        try:
            assert len(hook.wait_for(1, timeout_s=60)) == 1, first.log_tail()
            first.kill()  # SIGKILL while the receiver holds the request open
        finally:
            first.stop()
        pending = client.get(f"{API}/webhooks/ops").json()["recent"][0]
        assert (pending["state"], pending["attempts"]) == ("pending", 1)
        second = start_worker(database_url, log_dir=tmp_path, env=env)
        try:
            view = _wait_state(client, "delivered", timeout_s=60)
        finally:
            second.stop()
    assert [r.headers["webhook-id"] for r in hook.received] == [pending["message_id"]] * 2
    assert all(r.verified for r in hook.received)
    # the second try came once the dead worker's claim (10 s) had run out, not before
    assert hook.received[1].at - hook.received[0].at >= 10 - 1
    assert (view["recent"][0]["state"], view["recent"][0]["attempts"]) == ("delivered", 2), second.log_tail()


def test_finished_deliveries_are_deleted_after_the_keep_period(client, db):
    from datetime import timedelta

    from sqlalchemy import select, update

    from app.models import WebhookDelivery
    from app.models.types import utcnow
    from app.worker.webhook_delivery import prune_finished

    _register(client, "https://hooks.example.com/x")
    for k in range(4):
        _enqueue(db, data={"alarm_id": k})
    old, recent = utcnow() - timedelta(days=31), utcnow() - timedelta(days=29)
    with db.write() as session:
        ids = list(session.scalars(select(WebhookDelivery.id).order_by(WebhookDelivery.id)))
        for delivery_id, state, last in zip(ids, ("delivered", "dead", "delivered", "pending"),
                                            (old, old, recent, old)):
            session.execute(update(WebhookDelivery).where(WebhookDelivery.id == delivery_id)
                            .values(state=state, last_attempt_at=last))
    assert prune_finished(db, replace(POLICY, keep_days=30)) == 2
    with db.read() as session:
        left = session.execute(select(WebhookDelivery.id, WebhookDelivery.state).order_by(WebhookDelivery.id)).all()
    assert [tuple(r) for r in left] == [(ids[2], "delivered"), (ids[3], "pending")]  # never a pending one
