"""``GET /metrics``: Prometheus text format with batches and samples by outcome and reason,
latency per route template, filter time per sample, WebSocket clients, the pool, and the
fleet's figures read from the database; scraping takes a metrics, read or admin key."""

from __future__ import annotations

from datetime import timedelta

import pytest
from prometheus_client.parser import text_string_to_metric_families

from app.models import RefitJob
from app.models.types import utcnow
from tests.app.conftest import API

KEYS = "metrics-key-0123456789:metrics,read-key-0123456789ab:read,ingest-key-0123456789a:ingest"


def scrape(client, **headers) -> dict[tuple[str, tuple], float]:
    r = client.get("/metrics", headers=headers)
    assert r.status_code == 200, r.text
    assert r.headers["content-type"].startswith("text/plain; version=")
    return {(s.name, tuple(sorted(s.labels.items()))): s.value
            for family in text_string_to_metric_families(r.text) for s in family.samples}


def value(samples: dict, name: str, **labels) -> float:
    return samples.get((name, tuple(sorted(labels.items()))), 0.0)


def test_batches_and_samples_by_outcome_and_reason(registered, samples):
    before = scrape(registered)
    ok = registered.post(f"{API}/valves/v1/telemetry", json=samples.slice(0, 100).body(batch_id="b0"))
    dup = registered.post(f"{API}/valves/v1/telemetry", json=samples.slice(0, 100).body(batch_id="b0"))
    stale = registered.post(f"{API}/valves/v1/telemetry", json=samples.slice(50, 80).body(batch_id="b1"))
    unknown = registered.post(f"{API}/valves/nobody/telemetry", json=samples.slice(100, 110).body())
    bad = registered.post(f"{API}/valves/v1/telemetry", json={"t": [1.0, 0.5], "command_ma": [12, 12],
                                                               "position_deg": [1, 2]})
    fleet = registered.post(f"{API}/telemetry", json={"batches": [
        {"valve_id": "v1", **samples.slice(100, 140).body(batch_id="f0")},
        {"valve_id": "v1", **samples.slice(140, 200).body(batch_id="f1")}]})
    assert [r.status_code for r in (ok, dup, stale, unknown, bad, fleet)] == [200, 200, 409, 404, 422, 200]
    after = scrape(registered)

    def delta(name, **labels):
        return value(after, name, **labels) - value(before, name, **labels)

    batches, samples_ = "valve_health_telemetry_batches_total", "valve_health_telemetry_samples_total"
    assert delta(batches, outcome="accepted", reason="") == 3
    assert delta(samples_, outcome="accepted", reason="") == 100 + 40 + 60
    assert delta(batches, outcome="duplicate", reason="") == 1
    assert delta(samples_, outcome="duplicate", reason="") == 100
    assert delta(batches, outcome="rejected", reason="stale") == 1
    assert delta(samples_, outcome="rejected", reason="stale") == 30
    assert delta(batches, outcome="rejected", reason="unknown_valve") == 1
    assert delta(samples_, outcome="rejected", reason="unknown_valve") == 10
    assert delta(batches, outcome="rejected", reason="invalid") == 1  # did not parse: no samples counted
    assert delta(samples_, outcome="rejected", reason="invalid") == 0
    per_sample = "valve_health_filter_seconds_per_sample"
    assert delta(per_sample + "_count") == 2  # one observation per request that ran the filter
    assert 0 < delta(per_sample + "_sum") < 1e-2


def test_latency_is_labelled_by_route_template_not_raw_path(registered):
    before = scrape(registered)
    for vid in ("v1", "ghost"):
        registered.get(f"{API}/valves/{vid}/prognosis")
    registered.get("/no/such/page")
    after = scrape(registered)
    name = "valve_health_http_request_duration_seconds_count"
    route = f"{API}/valves/{{valve_id}}/prognosis"
    assert value(after, name, route=route, method="GET", status="404") - value(
        before, name, route=route, method="GET", status="404") == 2  # v1 has no prognosis yet, ghost no valve
    assert value(after, name, route="unmatched", method="GET", status="404") - value(
        before, name, route="unmatched", method="GET", status="404") == 1
    assert not [k for k in after if "ghost" in str(k) or "/v1/prognosis" in str(k)]
    bucket = [k for k in after if k[0] == "valve_health_http_request_duration_seconds_bucket"
              and dict(k[1]).get("route") == route]
    assert {dict(k[1])["le"] for k in bucket} >= {"0.005", "0.1", "1.0", "+Inf"}


def test_fleet_figures_come_from_the_database(registered, db, samples):
    registered.put(f"{API}/valves/v2", json={"model_id": "m1"})
    assert registered.post(f"{API}/valves/v1/telemetry", json=samples.slice(0, 300).body()).status_code == 200
    with db.write() as session:  # a finished job whose fit took 42 s, one failed, one queued
        now = utcnow()
        session.add_all([
            RefitJob(model_id="m1", model_version=1, status="done", attempts=1,
                     claimed_at=now - timedelta(seconds=42), finished_at=now, created_at=now),
            RefitJob(model_id="m1", model_version=1, status="failed", attempts=3,
                     claimed_at=now - timedelta(seconds=5), finished_at=now, created_at=now),
            RefitJob(model_id="m1", model_version=1, status="queued", attempts=0, created_at=now)])
    status = registered.get(f"{API}/valves/v1/prognosis").json()["status"]
    m = scrape(registered)
    assert value(m, "valve_health_database_up") == 1
    assert value(m, "valve_health_valves", status=status) == 1
    assert value(m, "valve_health_valves", status="none") == 1  # v2: no prognosis yet
    assert 0 <= value(m, "valve_health_oldest_prognosis_age_seconds") < 60
    assert value(m, "valve_health_refit_jobs_total", outcome="done") == 2  # the fixture's fit and ours
    assert value(m, "valve_health_refit_jobs_total", outcome="failed") == 1
    assert value(m, "valve_health_refit_jobs_open", status="queued") == 1
    hist = "valve_health_refit_job_duration_seconds"
    assert value(m, hist + "_count") == 3
    assert value(m, hist + "_bucket", le="30.0") == 2 and value(m, hist + "_bucket", le="60.0") == 3
    assert 47 <= value(m, hist + "_sum") < 60


def test_websocket_clients_and_pool_gauges(registered):
    """The gauge follows the hub's subscriptions (a real socket on each of two processes: the
    ``serve --workers`` test)."""
    gauge = "valve_health_websocket_clients"
    hub = registered.app.state.events
    before = value(scrape(registered), gauge)
    first = registered.portal.call(lambda: hub.subscribe(owner="a"))
    second = registered.portal.call(lambda: hub.subscribe(valve_id="v1", owner="b"))
    assert value(scrape(registered), gauge) == before + 2
    registered.portal.call(hub.unsubscribe, second)
    registered.portal.call(hub.unsubscribe, second)  # twice: counted once
    assert value(scrape(registered), gauge) == before + 1
    registered.portal.call(hub.unsubscribe, first)
    m = scrape(registered)
    assert value(m, gauge) == before
    assert value(m, "valve_health_database_connections_open") >= 1
    assert value(m, "valve_health_database_connections_in_use") >= 0


@pytest.mark.parametrize("key, status", [(None, 401), ("wrong-key-0123456789", 401), ("ingest-key-0123456789a", 403),
                                         ("metrics-key-0123456789", 200), ("read-key-0123456789ab", 200)])
def test_scraping_needs_a_metrics_or_read_key(make_client, key, status):
    client = make_client(api_keys=KEYS)
    headers = {"Authorization": f"Bearer {key}"} if key else {}
    assert client.get("/metrics", headers=headers).status_code == status


def test_a_metrics_key_may_do_nothing_else(make_client):
    client = make_client(api_keys=KEYS)
    r = client.get(f"{API}/valves", headers={"Authorization": "Bearer metrics-key-0123456789"})
    assert r.status_code == 403 and "role 'metrics' may not do this" in r.json()["detail"]
