"""``python -m bench.soak`` for about a minute on a small fleet: every check it makes passes, and
it refuses what it must not run against."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

from tests.conftest import POSTGRES_URL


@pytest.mark.slow
@pytest.mark.postgres
@pytest.mark.skipif(not POSTGRES_URL, reason="VALVE_HEALTH_TEST_POSTGRES_URL is not set")
def test_short_soak_passes_every_check(tmp_path):
    out = tmp_path / "soak.json"
    run = subprocess.run([sys.executable, "-m", "bench.soak", "--database", POSTGRES_URL, "--duration", "60",
                          "--valves", "100", "--rate", "10", "--threads", "4", "--json", str(out)],
                         capture_output=True, text=True, timeout=600)
    assert run.returncode == 0, run.stdout[-3000:] + run.stderr[-3000:]
    report = json.loads(out.read_text())
    assert report["passed"] and all(report["checks"].values())
    assert report["errors"] == {}
    assert report["database"] == {"acknowledged_missing": 0, "acknowledged_stored_twice": 0,
                                  "stored_unacknowledged": 0, "valve_state_mismatches": 0}
    assert report["batches_acknowledged"] >= 540 and report["model_change"]["version"] == 2
    assert sum(report["hostile"].values()) >= 5 and all("as expected" in k for k in report["hostile"])


@pytest.mark.parametrize(("database", "message"), [
    ("postgresql://postgres@10.1.2.3:5432/test", "loopback only"),
    ("sqlite:///x.db", "must be a postgresql:// URL"),
])
def test_refuses_a_database_it_must_not_use(database, message):
    run = subprocess.run([sys.executable, "-m", "bench.soak", "--database", database], capture_output=True,
                         text=True, timeout=120)
    assert run.returncode == 2
    assert message in run.stderr and run.stderr.count("\n") == 1 and "Traceback" not in run.stderr
