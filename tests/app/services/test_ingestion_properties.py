"""Property: whatever a valve's loggers and its attackers send (valid batches, repeats, batches
out of order, malformed and hostile requests, alone or mixed in fleet requests), the valve ends
in exactly the state an uninterrupted run of the batches that were new when they arrived gives,
applied once each in order; and every request gets the status that rule predicts."""

from __future__ import annotations

import itertools

import orjson
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from sqlalchemy import select

from app.models import PrognosisSnapshot, TelemetryBatch, Valve
from tests.app.conftest import API, model_body

ADMIN_KEY, INGEST_KEY, READ_KEY = "adm-0123456789abcdef", "ing-0123456789abcdef", "rd-0123456789abcdef"
KEYS = f"{ADMIN_KEY}:admin,{INGEST_KEY}:ingest,{READ_KEY}:read"
INGEST = {"Authorization": f"Bearer {INGEST_KEY}"}
JSON = {"content-type": "application/json", **INGEST}
_valve_numbers = itertools.count()

# corruption -> (how it changes a batch body or its raw bytes, the status it must get)
CORRUPTIONS = {
    "string sample": (lambda b: b["command_ma"].__setitem__(0, "12"), 422),
    "boolean sample": (lambda b: b["position_deg"].__setitem__(-1, True), 422),
    "not increasing": (lambda b: b["t"].__setitem__(-1, b["t"][0]), 422),
    "command out of band": (lambda b: b["command_ma"].__setitem__(-1, 25.0), 422),
    "position out of band": (lambda b: b["position_deg"].__setitem__(0, 400.0), 422),
    "columns of unequal length": (lambda b: b["position_deg"].pop(), 422),
    "from the far future": (lambda b: b["t"].__setitem__(-1, 1e308), 422),
    "NUL in batch_id": (lambda b: b.__setitem__("batch_id", "x\x00y"), 422),
    "empty columns": (lambda b: b.update(t=[], command_ma=[], position_deg=[]), 422),
    "unknown field": (lambda b: b.__setitem__("extra", 1), 422),
}
RAW_CORRUPTIONS = {
    "NaN": (lambda raw: raw.replace(b"]", b", NaN]", 1), 422),
    "repeated key": (lambda raw: raw[:-1] + b', "t": [1.0]}', 422),
    "truncated": (lambda raw: raw[: len(raw) // 2], 422),
}
# hostile requests around a valid batch body -> (headers, status)
HOSTILE = {
    "no key": ({"content-type": "application/json"}, 401),
    "unknown key": ({"content-type": "application/json", "Authorization": "Bearer guess-0000000000000000"}, 401),
    "read key": ({"content-type": "application/json", "Authorization": f"Bearer {READ_KEY}"}, 403),
    "form body": ({"content-type": "application/x-www-form-urlencoded", **INGEST}, 415),
}

step = st.one_of(
    st.tuples(st.just("send"), st.lists(st.integers(0, 7), min_size=1, max_size=3)),
    st.tuples(st.just("corrupt"), st.integers(0, 7), st.sampled_from(sorted(CORRUPTIONS)), st.booleans()),
    st.tuples(st.just("raw"), st.integers(0, 7), st.sampled_from(sorted(RAW_CORRUPTIONS))),
    st.tuples(st.just("hostile"), st.integers(0, 7), st.sampled_from(sorted(HOSTILE))),
    st.tuples(st.just("unknown valve"), st.integers(0, 7)),
)


class Oracle:
    """What the service must decide for each batch: new (after the last accepted sample, id
    unseen), duplicate (id seen), or stale (409, and the whole request is refused)."""

    def __init__(self) -> None:
        self.last_t: float | None = None
        self.seen: set[str] = set()
        self.accepted: list[dict] = []

    def apply(self, batches: list[dict]) -> tuple[int, list[bool]]:
        last_t, seen, new, duplicates = self.last_t, set(self.seen), [], []
        for b in batches:
            if b.get("batch_id") is not None and b["batch_id"] in seen:
                duplicates.append(True)
                continue
            if last_t is not None and not b["t"][0] > last_t:
                return 409, []
            last_t = b["t"][-1]
            if b.get("batch_id") is not None:
                seen.add(b["batch_id"])
            new.append(b)
            duplicates.append(False)
        self.last_t, self.seen = last_t, seen
        self.accepted += new
        return 200, duplicates


def _state(db, valve_id: str) -> dict:
    """Everything stored for a valve, with its own id taken out."""
    with db.read() as session:
        valve = session.get(Valve, valve_id)
        batches = session.scalars(select(TelemetryBatch).where(TelemetryBatch.valve_id == valve_id)
                                  .order_by(TelemetryBatch.t0)).all()
        snapshots = session.scalars(select(PrognosisSnapshot).where(PrognosisSnapshot.valve_id == valve_id)
                                    .order_by(PrognosisSnapshot.last_t)).all()
        prognosis = dict(valve.prognosis or {})
        prognosis.pop("valve_id", None)
        return {
            "valve": (valve.estimate, valve.samples, valve.batches, valve.usage_time_s, valve.last_t, prognosis,
                      valve.rul_p50_s, valve.rul_p10_s, valve.status, valve.converged),
            "batches": [(b.batch_id, b.t0, b.t1, b.n, b.t_s, b.command_ma, b.position_deg, b.model_version)
                        for b in batches],
            "snapshots": [(s.last_t, s.usage_time_s, s.samples, s.model_version, s.rul_p50_s,
                           {k: v for k, v in s.prognosis.items() if k != "valve_id"}) for s in snapshots],
        }


@pytest.fixture
def service(make_client, db):
    from app.worker import run_once

    client = make_client(api_keys=KEYS, auth_failures_per_minute=10**9)
    admin = {"Authorization": f"Bearer {ADMIN_KEY}"}
    assert client.put(f"{API}/models/m1", json=model_body(), headers=admin).status_code == 201
    assert run_once(db) is not None
    return client, admin


@pytest.mark.slow
@settings(max_examples=30, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture,
                                                                  HealthCheck.too_slow])
@given(lengths=st.lists(st.integers(5, 120), min_size=2, max_size=8),
       with_ids=st.lists(st.booleans(), min_size=8, max_size=8),
       steps=st.lists(step, min_size=1, max_size=14))
def test_any_mix_of_requests_leaves_the_state_of_the_new_batches_applied_once_in_order(
        service, db, samples, lengths, with_ids, steps):
    client, admin = service
    n = next(_valve_numbers)
    valve, reference = f"p{n}", f"r{n}"
    for vid in (valve, reference):
        assert client.put(f"{API}/valves/{vid}", json={"model_id": "m1"}, headers=admin).status_code == 201
    valid, start = [], 0
    for k, length in enumerate(lengths):
        part = samples.slice(start, start + length)
        start += length
        valid.append(part.body(**({"batch_id": f"b{k}"} if with_ids[k] else {})))
    oracle = Oracle()
    before = _state(db, valve)

    def post_one(body_or_raw, headers=JSON):
        raw = body_or_raw if isinstance(body_or_raw, bytes) else orjson.dumps(body_or_raw)
        return client.post(f"{API}/valves/{valve}/telemetry", content=raw, headers=headers)

    def post_fleet(batches):
        return client.post(f"{API}/telemetry", content=orjson.dumps({"batches": batches}), headers=JSON)

    for kind, *args in steps:
        if kind == "send":
            chosen = [valid[i % len(valid)] for i in args[0]]
            status, duplicates = oracle.apply(chosen)
            if len(chosen) == 1:
                response = post_one(chosen[0])
                got = [response.json()["duplicate"]] if response.status_code == 200 else []
            else:
                response = post_fleet([{"valve_id": valve, **b} for b in chosen])
                got = [r["duplicate"] for r in response.json()["results"]] if response.status_code == 200 else []
            assert response.status_code == status, (kind, args, response.text)
            assert got == duplicates
        else:
            i = args[0] % len(valid)
            body = orjson.loads(orjson.dumps(valid[i]))  # a copy
            if kind == "corrupt":
                corrupt, status = CORRUPTIONS[args[1]]
                corrupt(body)
                if args[2]:  # inside a fleet request, after a batch that alone would be new
                    response = post_fleet([{"valve_id": valve, **valid[-1]}, {"valve_id": valve, **body}])
                else:
                    response = post_one(body)
            elif kind == "raw":
                corrupt, status = RAW_CORRUPTIONS[args[1]]
                response = post_one(corrupt(orjson.dumps(body)))
            elif kind == "hostile":
                headers, status = HOSTILE[args[1]]
                response = post_one(body, headers=headers)
            else:  # a fleet request naming a valve nobody registered, after a good batch
                status = 404
                response = post_fleet([{"valve_id": valve, **body}, {"valve_id": "nobody", **body}])
            assert response.status_code == status, (kind, args, response.text)

    for b in oracle.accepted:  # the uninterrupted run
        response = client.post(f"{API}/valves/{reference}/telemetry", json=b, headers=INGEST)
        assert response.status_code == 200 and response.json()["duplicate"] is False, response.text
    state = _state(db, valve)
    assert state == _state(db, reference)
    if not oracle.accepted:
        assert state == before
    assert state["valve"][1] == sum(len(b["t"]) for b in oracle.accepted)  # every sample exactly once
