"""Schemathesis against the service's own OpenAPI document, every check, on each backend: no
5xx, every status it answers is declared, schema-valid requests are accepted and invalid ones
refused (tests/app/contract/schemathesis.toml lists the stated exceptions)."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import httpx
import pytest

from tests.app.conftest import API, T0, model_body
from tests.live_server import serve

CONFIG = Path(__file__).with_name("schemathesis.toml")
ADMIN_KEY = "adm-0123456789abcdef"
KEYS = f"{ADMIN_KEY}:admin,ing-0123456789abcdef:ingest,rd-0123456789abcdef:read"
EXAMPLES_PER_OPERATION = 25


@pytest.mark.slow
def test_the_api_keeps_its_openapi_contract(database_url, db, tmp_path):
    from app.main import create_app
    from app.settings import Settings
    from app.models.types import utcnow
    from app.repositories import worker_heartbeats
    from app.worker import run_once

    # Schemathesis sends unknown keys on purpose (the ignored_auth check): a limit on them
    # would turn every later request into a 429
    # /readyz is ready: one worker heartbeat, counted as recent for the length of the run
    settings = Settings(database_url=database_url, api_keys=KEYS, auth_failures_per_minute=10**9,
                        worker_max_age_s=3600.0)
    with serve(create_app(settings)) as server:
        headers = {"Authorization": f"Bearer {ADMIN_KEY}"}
        with httpx.Client(base_url=server.url, headers=headers, timeout=30) as http:
            assert http.put(f"{API}/models/m1", json=model_body()).status_code == 201
            assert run_once(db) is not None
            with db.write() as session:
                worker_heartbeats.beat(session, "contract-worker", now=utcnow(), started_at=utcnow())
            assert http.get("/readyz").status_code == 200
            assert http.put(f"{API}/valves/v1", json={"model_id": "m1"}).status_code == 201
            body = {"t": [T0, T0 + 0.1], "command_ma": [12.0, 12.0], "position_deg": [45.0, 45.0]}
            assert http.post(f"{API}/valves/v1/telemetry", json=body).status_code == 200
            document = http.get("/openapi.json").json()
        operations = sum(len(item) for item in document["paths"].values())
        command = [str(Path(sys.executable).with_name("schemathesis")), "--no-color", "--config-file", str(CONFIG),
                   "run", f"{server.url}/openapi.json", "--checks", "all", "--header", f"Authorization: Bearer {ADMIN_KEY}",
                   "--max-examples", str(EXAMPLES_PER_OPERATION), "--seed", "20151", "--workers", "1",
                   "--request-timeout", "60", "--output-truncate", "true"]
        run = subprocess.run(command, cwd=tmp_path, capture_output=True, text=True, timeout=1200)
    report = run.stdout + run.stderr
    assert run.returncode == 0, report[-20_000:]
    assert f"Tested: {operations}" in report, report[-5000:]  # every operation was exercised
