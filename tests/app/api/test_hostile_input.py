"""Regression tests for the holes probing found (issue: hostile input): the key is checked before
any body is read, every body has a limit enforced while it streams, future sample times cannot
block a valve (and an admin can reset one), no input reaches a 500, work per request is capped,
and the small things (headers, JSON strictness, whole-pattern ids, short echoes)."""

from __future__ import annotations

import threading
import time

import orjson
import pytest

from tests.app.api.asgi_call import call, endless
from tests.app.conftest import API, T0, model_body

ADMIN_KEY, INGEST_KEY, READ_KEY = "adm-0123456789abcdef", "ing-0123456789abcdef", "rd-0123456789abcdef"
KEYS = f"{ADMIN_KEY}:admin,{INGEST_KEY}:ingest,{READ_KEY}:read"
ADMIN = {"Authorization": f"Bearer {ADMIN_KEY}"}
INGEST = {"Authorization": f"Bearer {INGEST_KEY}"}
JSON = {"content-type": "application/json"}


def _batch(t0: float, n: int = 3, **extra) -> dict:
    return {"t": [t0 + 0.1 * i for i in range(n)], "command_ma": [12.0] * n,
            "position_deg": [45.0] * n, **extra}


@pytest.fixture
def secured(make_client, db):
    """Keys on; model m1 (surrogate fitted) and valve v1 registered."""
    from app.worker import run_once

    client = make_client(api_keys=KEYS)
    assert client.put(f"{API}/models/m1", json=model_body(), headers=ADMIN).status_code == 201
    assert run_once(db) is not None
    assert client.put(f"{API}/valves/v1", json={"model_id": "m1"}, headers=ADMIN).status_code == 201
    return client


# -- 1. the key before the body; a limit on every body -------------------------------------------

@pytest.mark.parametrize("method, path", [("PUT", f"{API}/models/m2"), ("PUT", f"{API}/valves/v2"),
                                          ("POST", f"{API}/telemetry"), ("POST", f"{API}/valves/v1/telemetry"),
                                          ("POST", f"{API}/valves/v1/reset")])
@pytest.mark.parametrize("key", [None, "not-a-key-0123456789"])
def test_no_key_is_401_before_a_byte_of_the_body_is_read(secured, method, path, key):
    headers = {**JSON, "content-length": str(256 << 20)}  # a 256 MB body, streaming for ever
    if key:
        headers["authorization"] = f"Bearer {key}"
    result = call(secured.app, method, path, headers=headers, chunks=endless())
    assert result.status == 401, result.body
    assert result.chunks_read == 0
    assert result.headers["www-authenticate"] == "Bearer"


def test_deeply_nested_unauthenticated_body_is_401(secured):
    body = b"[" * 100_000 + b"]" * 100_000
    for path in (f"{API}/models/m2", f"{API}/valves/v2"):
        response = secured.put(path, content=body, headers=JSON)
        assert response.status_code == 401, response.text
        assert response.json() == {"detail": "missing API key: send Authorization: Bearer KEY", "type": "unauthorized"}


@pytest.mark.parametrize("declared", [True, False])
def test_an_authenticated_put_beyond_its_small_limit_is_413_without_reading_it_all(secured, declared):
    headers = {**JSON, **{k.lower(): v for k, v in ADMIN.items()}}
    if declared:
        headers["content-length"] = str(256 << 20)
    result = call(secured.app, "PUT", f"{API}/models/m2", headers=headers, chunks=endless(16 << 10))
    assert result.status == 413, result.body
    detail = orjson.loads(result.body)["detail"]
    if declared:
        assert result.chunks_read == 0
        assert detail == f"request body of {256 << 20} bytes exceeds this endpoint's limit of 65536 bytes"
    else:  # refused as soon as the streamed body passed 64 KiB: the fifth 16 KiB chunk
        assert result.chunks_read == 5
        assert detail == "request body exceeds this endpoint's limit of 65536 bytes"
    assert secured.get(f"{API}/models/m2", headers=ADMIN).status_code == 404


def test_telemetry_keeps_its_own_larger_limit(secured):
    body = orjson.dumps(_batch(T0, n=4000, batch_id="big"))
    assert 65536 < len(body) < 32 << 20
    response = secured.post(f"{API}/valves/v1/telemetry", content=body, headers={**JSON, **INGEST})
    assert response.status_code == 200, response.text
    assert response.json()["accepted"] == 4000
    padded = orjson.dumps({"model_id": "m1", "label": "x" * 100}) + b" " * 70_000
    response = secured.put(f"{API}/valves/v1", content=padded, headers={**JSON, **ADMIN})
    assert response.status_code == 413


def test_the_telemetry_limit_holds_while_streaming(make_client):
    client = make_client(max_body_bytes=4096)
    result = call(client.app, "POST", f"{API}/telemetry", headers=JSON, chunks=endless(1024))
    assert result.status == 413
    assert result.chunks_read == 5
    assert orjson.loads(result.body) == {"detail": "request body exceeds this endpoint's limit of 4096 bytes",
                                         "type": "payload_too_large"}


# -- 2. sample times from the future; resetting a valve -----------------------------------------

@pytest.mark.parametrize("bad_t", [1e308, 2.0**64, "tolerance"])
def test_a_future_time_is_422_and_does_not_block_the_valve(registered, bad_t):
    now = time.time()
    t = now + 3700.0 if bad_t == "tolerance" else bad_t
    for path, body in ((f"{API}/valves/v1/telemetry", {"t": [T0, t], "command_ma": [12.0, 12.0],
                                                       "position_deg": [45.0, 45.0]}),
                       (f"{API}/telemetry", {"batches": [{"valve_id": "v1", "t": [T0, t],
                                                          "command_ma": [12.0, 12.0],
                                                          "position_deg": [45.0, 45.0]}]})):
        response = registered.post(path, json=body)
        assert response.status_code == 422, response.text
        error = response.json()["errors"][0]
        loc = ["body", "t", 1] if "valves" in path else ["body", "batches", 0, "t", 1]
        assert error["loc"] == loc
        assert error["type"] == "future_time"
        assert "s ahead of the server's clock" in error["msg"]
    assert registered.get(f"{API}/valves/v1/prognosis").status_code == 404  # nothing was stored
    response = registered.post(f"{API}/valves/v1/telemetry", json=_batch(now + 3500.0))
    assert response.status_code == 200, response.text  # inside the tolerance
    response = registered.post(f"{API}/valves/v1/telemetry", json=_batch(now + 3550.0))
    assert response.status_code == 200, response.text


def test_old_history_of_any_age_is_accepted(registered):
    response = registered.post(f"{API}/valves/v1/telemetry", json=_batch(1.0))  # 1970
    assert response.status_code == 200, response.text
    assert response.json()["accepted"] == 3


def test_the_tolerance_is_a_setting(make_client, db):
    from app.worker import run_once

    client = make_client(future_tolerance_s=10.0)
    assert client.put(f"{API}/models/m1", json=model_body()).status_code == 201
    assert run_once(db) is not None
    assert client.put(f"{API}/valves/v1", json={"model_id": "m1"}).status_code == 201
    response = client.post(f"{API}/valves/v1/telemetry", json=_batch(time.time() + 20.0))
    assert response.status_code == 422
    assert "more than 10 s ahead" in response.json()["detail"]


def test_an_admin_reset_lets_a_valve_start_over(secured):
    for k in range(2):
        response = secured.post(f"{API}/valves/v1/telemetry", json=_batch(T0 + 10.0 * k, batch_id=f"b{k}"),
                                headers=INGEST)
        assert response.status_code == 200, response.text
    earlier = _batch(T0 - 100.0, batch_id="b0")
    assert secured.post(f"{API}/valves/v1/telemetry", json={**earlier, "batch_id": "x"},
                        headers=INGEST).status_code == 409
    for key in (INGEST_KEY, READ_KEY):
        response = secured.post(f"{API}/valves/v1/reset", headers={"Authorization": f"Bearer {key}"})
        assert response.status_code == 403
    assert secured.post(f"{API}/valves/nope/reset", headers=ADMIN).status_code == 404
    response = secured.post(f"{API}/valves/v1/reset", headers=ADMIN)
    assert response.status_code == 200, response.text
    body = response.json()
    assert (body["deleted_batches"], body["deleted_snapshots"]) == (2, 2)
    valve = body["valve"]
    assert (valve["samples"], valve["batches"], valve["usage_time_s"], valve["last_t"], valve["prognosis"]) == \
        (0, 0, 0.0, None, None)
    assert secured.get(f"{API}/valves/v1/prognosis", headers=ADMIN).status_code == 404
    assert secured.get(f"{API}/valves/v1/history", headers=ADMIN).json()["items"] == []
    # the registration stays, and the old batch id and an earlier time are new again
    response = secured.post(f"{API}/valves/v1/telemetry", json=earlier, headers=INGEST)
    assert response.status_code == 200, response.text
    assert response.json()["duplicate"] is False
    listed = secured.get(f"{API}/valves", headers=ADMIN).json()["items"][0]
    assert (listed["valve_id"], listed["model_id"], listed["samples"], listed["batches"]) == ("v1", "m1", 3, 1)


# -- 3. no input reaches a 500 -----------------------------------------------------------------

@pytest.mark.parametrize("path", [f"{API}/valves", f"{API}/prognoses"])
@pytest.mark.parametrize("offset, status", [(2**63, 422), (2**64, 422), (2**53, 422), (-1, 422),
                                            (2**53 - 1, 200)])
def test_offsets_are_bounded(client, path, offset, status):
    response = client.get(path, params={"offset": offset})
    assert response.status_code == status, response.text
    if status == 200:
        assert response.json()["items"] == []
    else:
        assert response.json()["errors"][0]["loc"] == ["query", "offset"]


@pytest.mark.parametrize("char", ["\x00", "\x1f", "\x7f", "\n"])
def test_control_characters_are_422_in_every_string(registered, char):
    for body in ({"model_id": "m1", "label": f"a{char}b"}, {"model_id": "m1", "site": f"a{char}b"},
                 {"model_id": f"m1{char}"}):
        response = registered.put(f"{API}/valves/v1", json=body)
        assert response.status_code == 422, (body, response.text)
    for path, params in ((f"{API}/valves", {}), (f"{API}/prognoses", {}), (f"{API}/maintenance/due", {"horizon_s": 1})):
        response = registered.get(path, params={**params, "site": f"north{char}"})
        assert response.status_code == 422, (path, response.text)
        assert response.json()["errors"][0]["loc"] == ["query", "site"]
    response = registered.post(f"{API}/valves/v1/telemetry", json=_batch(T0, batch_id=f"b{char}"))
    assert response.status_code == 422
    assert response.json()["errors"][0]["loc"] == ["body", "batch_id"]
    response = registered.post(f"{API}/telemetry", json={"batches": [{"valve_id": "v1", **_batch(T0, batch_id=f"b{char}")}]})
    assert response.status_code == 422
    assert response.json()["errors"][0]["loc"] == ["body", "batches", 0, "batch_id"]
    valve = registered.get(f"{API}/valves").json()["items"][0]
    assert (valve["label"], valve["site"], valve["samples"]) == (None, "north", 0)  # nothing changed


@pytest.mark.parametrize("field, value", [("position_noise", 1e300), ("inertia", 1e308), ("friction", 1e-9),
                                          ("supply_voltage", 1e6), ("deadband", 0.6)])
def test_physics_outside_its_bounds_is_422(client, field, value):
    response = client.put(f"{API}/models/m1", json=model_body(**{field: value}))
    assert response.status_code == 422, response.text
    error = response.json()["errors"][0]
    assert error["loc"] == ["body", field]
    assert error["msg"].startswith(f"{field}: Input should be") and error["msg"].endswith(f"was {value!r}")
    assert client.get(f"{API}/models/m1").status_code == 404


@pytest.mark.parametrize("field, value", [("max_substep_s", 1e-6), ("gap_s", 1e9), ("sigma_alpha", 1e-3),
                                          ("initial_wear_rel_std", 1e3), ("rul_cap_s", 1e300),
                                          ("gap_s", None)])
def test_tuning_outside_its_bounds_is_422(client, field, value):
    response = client.put(f"{API}/models/m1", json=model_body(tuning={field: value}))
    assert response.status_code == 422, response.text
    assert response.json()["errors"][0]["loc"] == ["body", "tuning", field]


def test_derived_tuning_may_be_null_and_a_bounded_tuning_is_accepted(client):
    tuning = {"initial_wear_rate": None, "process_noise_speed": None, "gap_s": 1.0, "max_substep_s": 0.05}
    response = client.put(f"{API}/models/m1", json=model_body(tuning=tuning))
    assert response.status_code == 201, response.text
    assert response.json()["tuning"]["gap_s"] == 1.0


def test_every_valve_type_of_the_supported_envelope_fits_the_bounds():
    import numpy as np
    from prognostics.family import draw_valve_type

    from app.schemas.valve_model import PHYSICS_BOUNDS, ValveModelIn

    rng = np.random.default_rng(11)
    for k in range(300):
        params = draw_valve_type(rng, f"t{k}").params.as_dict()
        ValveModelIn.model_validate(params)
        for name, (lo, hi, _) in PHYSICS_BOUNDS.items():
            assert lo * 10 <= params[name] <= hi / 10 or name == "deadband", (name, params[name])


# -- 5. work per request ------------------------------------------------------------------------

def test_batches_per_request_and_per_valve_are_capped(make_client, db):
    from app.worker import run_once

    client = make_client(max_request_batches=4, max_valve_batches_per_request=2)
    assert client.put(f"{API}/models/m1", json=model_body()).status_code == 201
    assert run_once(db) is not None
    for v in ("v1", "v2", "v3"):
        assert client.put(f"{API}/valves/{v}", json={"model_id": "m1"}).status_code == 201
    five = [{"valve_id": f"v{1 + k % 3}", **_batch(T0 + 10.0 * k)} for k in range(5)]
    response = client.post(f"{API}/telemetry", json={"batches": five})
    assert response.status_code == 413
    assert response.json()["detail"] == "batches has 5 entries; a request holds at most 4"
    three_of_one = [{"valve_id": "v1", **_batch(T0 + 10.0 * k)} for k in range(3)]
    response = client.post(f"{API}/telemetry", json={"batches": three_of_one})
    assert response.status_code == 413
    assert response.json()["errors"][0]["loc"] == ["body", "batches", 2, "valve_id"]
    assert client.get(f"{API}/valves").json()["items"][0]["samples"] == 0
    response = client.post(f"{API}/telemetry", json={"batches": three_of_one[:2] + five[1:3]})
    assert response.status_code == 200, response.text


@pytest.fixture
def writer_lock(database_url):
    """``hold()`` blocks ingestion into valve v1 (SQLite: the write lock; PostgreSQL: v1's row
    lock) until ``release()``."""
    import sqlalchemy as sa

    engine = sa.create_engine(database_url.replace("postgresql://", "postgresql+psycopg://"))
    conn = engine.connect()

    class Lock:
        def hold(self) -> None:
            if engine.dialect.name == "sqlite":
                conn.exec_driver_sql("BEGIN IMMEDIATE")
            else:
                conn.begin()
                conn.execute(sa.text("SELECT valve_id FROM valves WHERE valve_id = 'v1' FOR UPDATE"))

        def release(self) -> None:
            conn.rollback() if engine.dialect.name != "sqlite" else conn.exec_driver_sql("ROLLBACK")

    yield Lock()
    conn.close()
    engine.dispose()


def test_a_full_ingestion_queue_answers_429_with_retry_after(make_client, db, writer_lock):
    from app.worker import run_once

    client = make_client(max_queued_ingest_bytes=1024)
    assert client.put(f"{API}/models/m1", json=model_body()).status_code == 201
    assert run_once(db) is not None
    for v in ("v1", "v2"):
        assert client.put(f"{API}/valves/{v}", json={"model_id": "m1"}).status_code == 201
    first = orjson.dumps(_batch(T0, n=60, batch_id="first"))
    assert len(first) > 1024  # admitted alone although it is larger than the bound
    writer_lock.hold()
    results = {}
    blocked = threading.Thread(target=lambda: results.update(
        first=client.post(f"{API}/valves/v1/telemetry", content=first, headers=JSON)))
    blocked.start()
    admission = client.app.state.ingest_admission
    deadline = time.monotonic() + 10
    while admission.queued_bytes == 0 and time.monotonic() < deadline:
        time.sleep(0.01)
    assert admission.queued_bytes == len(first)
    response = client.post(f"{API}/valves/v2/telemetry", json=_batch(T0, n=5))
    assert response.status_code == 429, response.text
    assert response.headers["retry-after"] == "1"
    writer_lock.release()
    blocked.join(30)
    assert results["first"].status_code == 200, results["first"].text
    assert admission.queued_bytes == 0
    response = client.post(f"{API}/valves/v2/telemetry", json=_batch(T0, n=5))
    assert response.status_code == 200
    assert [v["samples"] for v in client.get(f"{API}/valves").json()["items"]] == [60, 5]


# -- 6. headers, keys, JSON, identifiers, echoes -------------------------------------------------

def test_every_response_carries_the_csp_and_nosniff(secured):
    for path, status in (("/", 200), ("/valves/v1", 200), ("/static/js/fleet.js", 200), ("/healthz", 200),
                         (f"{API}/valves", 401), (f"{API}/session", 200), ("/openapi.json", 200),
                         ("/no/such/page", 404), ("/docs", 200)):
        response = secured.get(path)
        assert response.status_code == status, path
        assert response.headers["x-content-type-options"] == "nosniff", path
        csp = response.headers["content-security-policy"]
        assert "frame-ancestors 'none'" in csp, path
        assert ("cdn.jsdelivr.net" in csp) == (path == "/docs"), path
    response = secured.get(f"{API}/valves", headers=ADMIN)
    assert response.status_code == 200
    assert response.headers["content-security-policy"].startswith("default-src 'self'")


def test_failed_keys_are_rate_limited_per_address(make_client):
    client = make_client(api_keys=KEYS, auth_failures_per_minute=3)
    for k in range(3):
        response = client.get(f"{API}/session", headers={"Authorization": f"Bearer guess-{k:016d}"})
        assert response.status_code == 200 and response.json()["role"] is None
    for path in (f"{API}/session", f"{API}/valves"):
        for key in ("guess-9999999999999999", READ_KEY):  # even the right key: guessing gains nothing
            response = client.get(path, headers={"Authorization": f"Bearer {key}"})
            assert response.status_code == 429, (path, key)
            assert 1 <= int(response.headers["retry-after"]) <= 60
            assert response.json()["detail"].startswith("too many unknown API keys from this address")
    other = call(client.app, "GET", f"{API}/valves", headers={"authorization": f"Bearer {READ_KEY}"})
    assert other.status == 200  # another address (the ASGI client is 203.0.113.7)


def test_the_failed_key_window_slides():
    from app.api.auth import FailedKeyLimiter

    now = [1000.0]
    limiter = FailedKeyLimiter(2, clock=lambda: now[0])
    limiter.record_failure("a")
    now[0] += 30
    limiter.record_failure("a")
    assert limiter.retry_after_s("a") == 30
    assert limiter.retry_after_s("b") is None
    now[0] += 30.5
    assert limiter.retry_after_s("a") is None  # the first failure is a minute old
    limiter.record_failure("a")
    assert limiter.retry_after_s("a") == 30
    small = FailedKeyLimiter(1, max_clients=2, clock=lambda: now[0])
    for client in ("x", "y", "z"):
        small.record_failure(client)
    assert small.retry_after_s("x") is None and small.retry_after_s("z") == 60  # bounded memory


def test_a_repeated_json_key_is_422(registered):
    raw = b'{"model_id": "m1", "site": "a", "site": "b"}'
    response = registered.put(f"{API}/valves/v1", content=raw, headers=JSON)
    assert response.status_code == 422
    assert response.json() == {"detail": "key 'site' appears more than once in one JSON object",
                               "type": "json_duplicate_key",
                               "errors": [{"msg": "key 'site' appears more than once in one JSON object",
                                           "type": "json_duplicate_key", "loc": ["body", "site"]}]}
    raw = orjson.dumps(model_body())[:-1] + b', "tuning": {"gap_s": 1.0, "gap_s": 3.0}}'
    assert registered.put(f"{API}/models/m1", content=raw, headers=JSON).status_code == 422
    raw = b'{"t": [1.0], "command_ma": [12.0], "position_deg": [45.0], "t": [2.0]}'
    response = registered.post(f"{API}/valves/v1/telemetry", content=raw, headers=JSON)
    assert response.status_code == 422
    assert registered.get(f"{API}/valves").json()["items"][0]["site"] == "north"


@pytest.mark.parametrize("content_type", ["text/plain", "application/x-www-form-urlencoded", None,
                                          "multipart/form-data; boundary=x"])
def test_a_body_that_is_not_json_is_415(registered, content_type):
    headers = {"content-type": content_type} if content_type else {}
    body = orjson.dumps({"model_id": "m1"})
    for method, path in (("PUT", f"{API}/valves/v1"), ("POST", f"{API}/valves/v1/telemetry"),
                         ("POST", f"{API}/telemetry")):
        request = registered.build_request(method, path, content=body, headers=headers)
        assert ("content-type" in request.headers) == (content_type is not None)
        response = registered.send(request)
        assert response.status_code == 415, (method, path, response.text)
    for good in ("application/json", "application/json; charset=utf-8", "application/merge-patch+json"):
        response = registered.put(f"{API}/valves/v1", content=body, headers={"content-type": good})
        assert response.status_code == 200, good


def test_identifiers_are_matched_whole(registered):
    for path in (f"{API}/valves/v1%0A", f"{API}/models/m1%0A", f"{API}/valves/v1%0A/prognosis"):
        response = registered.request("PUT" if path.count("/") == 4 else "GET", path,
                                      json={"model_id": "m1"} if "valves" in path else model_body())
        assert response.status_code == 422, (path, response.text)
    response = registered.put(f"{API}/valves/v9", json={"model_id": "m1\n"})
    assert response.status_code == 422
    response = registered.post(f"{API}/telemetry", json={"batches": [{"valve_id": "v1\n", **_batch(T0)}]})
    assert response.status_code == 422
    assert response.json()["errors"][0]["loc"] == ["body", "batches", 0, "valve_id"]
    assert registered.get(f"{API}/valves").json()["total"] == 1


def test_echoed_bad_values_are_cut_short(registered):
    huge = "x" * 1_000_000
    for response in (registered.put(f"{API}/valves/v1", json={"model_id": huge[:60_000]}),
                     registered.post(f"{API}/telemetry", json={"batches": [{"valve_id": huge[:60_000], **_batch(T0)}]}),
                     registered.get(f"{API}/valves", params={"sort": huge[:8000]})):
        assert response.status_code == 422
        assert len(response.content) < 2000, len(response.content)
        assert "x" * 64 + "…" in response.text or "x" * 63 + "…" in response.text


@pytest.mark.parametrize("physics, fragment", [
    # schema-valid once, then a 500 on the first batch (division by zero in the RUL draws)
    ({"inertia": 1e-4, "motor_constant": 1e-3, "resistance": 0.1, "friction": 1e-3, "supply_voltage": 1.0,
      "deadband": 0.0, "min_steady_speed": 1e-4, "position_noise": 9.0}, "Input should be greater than or equal to"),
    (model_body(motor_constant=0.005, supply_voltage=1.2), "the nominal steady speed Vu K / (K^2 + b R) = 0.0006 rad/s is outside 0.01..12.0 rad/s"),
    (model_body(min_steady_speed=0.01), "min_steady_speed = 0.01 rad/s is below 5% of the nominal steady speed"),
])
def test_models_outside_the_envelope_by_more_than_a_decade_are_422(client, physics, fragment):
    response = client.put(f"{API}/models/m1", json=physics)
    assert response.status_code == 422, response.text
    assert fragment in response.json()["detail"]
