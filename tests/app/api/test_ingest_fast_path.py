"""The ingest fast path answers every telemetry POST exactly as FastAPI's routing of the same
routes does: the same request sequence against an app with it and one without, statuses,
headers and bodies compared (errors included), and what each stored."""

from __future__ import annotations

import orjson
import pytest
import sqlalchemy as sa
from fastapi.testclient import TestClient

from app.api.ingest_fast_path import IngestFastPath
from app.db.engine import Database
from app.db.migrate import upgrade
from app.main import create_app
from app.settings import Settings
from app.worker import run_once
from tests.app.conftest import API, model_body

ADMIN, INGEST, READ = "admin-key-0123456789", "ingest-key-0123456789", "read-key-0123456789"
KEYS = f"{ADMIN}:admin,{INGEST}:ingest,{READ}:read"


def _client(tmp_path, name: str, *, fast_path: bool) -> tuple[TestClient, str]:
    url = f"sqlite:///{tmp_path / name}.db"
    upgrade(url)
    app = create_app(Settings(database_url=url, api_keys=KEYS))
    assert any(m.cls is IngestFastPath for m in app.user_middleware)
    if not fast_path:
        app.user_middleware[:] = [m for m in app.user_middleware if m.cls is not IngestFastPath]
    client = TestClient(app)
    client.__enter__()
    admin = {"Authorization": f"Bearer {ADMIN}"}
    assert client.put(f"{API}/models/m1", json=model_body(), headers=admin).status_code == 201
    db = Database.from_url(url)
    assert run_once(db) is not None
    db.dispose()
    for vid in ("v1", "v2"):
        assert client.put(f"{API}/valves/{vid}", json={"model_id": "m1"}, headers=admin).status_code == 201
    return client, url


def _requests(samples) -> list[tuple[str, bytes | str, dict[str, str]]]:
    ingest = {"Authorization": f"Bearer {INGEST}", "content-type": "application/json"}
    batches = samples.slice(0, 900).batches(300)
    one = orjson.dumps(batches[0].body(batch_id="b0"))
    fleet = orjson.dumps({"batches": [{"valve_id": "v2", **batches[1].body()},
                                      {"valve_id": "v1", **batches[1].body(batch_id="b1")}]})
    return [
        (f"{API}/valves/v1/telemetry", one, ingest),
        (f"{API}/valves/v1/telemetry", one, ingest),  # the same batch_id: a duplicate
        (f"{API}/valves/v1/telemetry", orjson.dumps(batches[0].body()), ingest),  # stale: 409
        (f"{API}/telemetry", fleet, ingest),
        (f"{API}/telemetry", orjson.dumps({"batches": [{"valve_id": "v1", **batches[2].body()},
                                                       {"valve_id": "nope", **batches[2].body()}]}), ingest),
        (f"{API}/telemetry", b'{"batches": []}', ingest),
        (f"{API}/valves/v1/telemetry", b"{", ingest),
        (f"{API}/valves/v1/telemetry", b'{"t": [1.0], "command_ma": [12.0], "position_deg": [1.0, 2.0]}', ingest),
        (f"{API}/valves/v1/telemetry", b'{"t": [1.0], "command_ma": [12.0], "position_deg": [500.0]}', ingest),
        (f"{API}/valves/unknown/telemetry", orjson.dumps(batches[2].body()), ingest),
        (f"{API}/valves/-not-an-id/telemetry", orjson.dumps(batches[2].body()), ingest),
        (f"{API}/valves/v1/telemetry", orjson.dumps(batches[2].body()), {**ingest, "Authorization": f"Bearer {READ}"}),
        (f"{API}/valves/v1/telemetry", orjson.dumps(batches[2].body()), {**ingest, "Authorization": "Bearer unknown-key-0123456789"}),
        (f"{API}/valves/v1/telemetry", orjson.dumps(batches[2].body()), {**ingest, "content-type": "text/plain"}),
        (f"{API}/valves/v1/telemetry/", orjson.dumps(batches[2].body()), ingest),
        (f"{API}/valves/v1/telemetry", orjson.dumps(batches[2].body()), ingest),
    ]


def _answer(response) -> tuple[int, list[tuple[str, str]], bytes]:
    headers = sorted((k, v) for k, v in response.headers.items() if k != "x-request-id")
    return response.status_code, headers, response.content


def _stored(url: str) -> dict[str, list]:
    engine = sa.create_engine(url)
    with engine.connect() as conn:
        out = {
            "batches": conn.execute(sa.text(
                "SELECT valve_id, batch_id, t0, t1, n, t_s, command_ma, position_deg FROM telemetry_batches "
                "ORDER BY valve_id, t0")).all(),
            "valves": conn.execute(sa.text(
                "SELECT valve_id, estimate, prognosis, samples, batches, last_t, ne107, travel FROM valves "
                "ORDER BY valve_id")).all(),
        }
    engine.dispose()
    return out


@pytest.mark.parametrize("backend", ["sqlite"])
def test_the_fast_path_answers_and_stores_as_the_routes_do(tmp_path, samples, backend):
    fast, fast_url = _client(tmp_path, "fast", fast_path=True)
    routed, routed_url = _client(tmp_path, "routed", fast_path=False)
    try:
        for path, body, headers in _requests(samples):
            a = _answer(fast.post(path, content=body, headers=headers, follow_redirects=False))
            b = _answer(routed.post(path, content=body, headers=headers, follow_redirects=False))
            assert a == b, (path, body[:80])
        assert _stored(fast_url) == _stored(routed_url)
    finally:
        fast.__exit__(None, None, None)
        routed.__exit__(None, None, None)
