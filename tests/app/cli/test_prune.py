"""``valve-health prune``: one clear line without a retention period, a JSON report with one."""

from __future__ import annotations

import json

import pytest

from app.cli import main
from app.models.types import utcnow
from tests.app.known_telemetry import KNOWN_ROLLUPS, M, OLD, post_known
from tests.app.stored import age_batches, rollups_of


@pytest.fixture
def env(monkeypatch, database_url):
    from app.settings import get_settings

    monkeypatch.setenv("VALVE_HEALTH_DATABASE_URL", database_url)
    monkeypatch.delenv("VALVE_HEALTH_RAW_RETENTION_DAYS", raising=False)
    get_settings.cache_clear()
    yield monkeypatch
    get_settings.cache_clear()


def test_without_a_retention_period_it_says_so(env, capsys):
    assert main(["prune"]) == 2
    err = capsys.readouterr().err
    assert err == ("valve-health prune: no retention period: set VALVE_HEALTH_RAW_RETENTION_DAYS "
                   "or pass --days\n")


@pytest.mark.parametrize("argv", [["prune", "--days", "0"], ["prune", "--days", "-1"],
                                  ["prune", "--days", "1", "--max-batches", "0"]])
def test_non_positive_arguments_are_refused(env, argv, capsys):
    with pytest.raises(SystemExit) as exc:
        main(argv)
    assert exc.value.code == 2
    assert "must be positive" in capsys.readouterr().err


@pytest.mark.parametrize("from_env", [False, True])
def test_prunes_and_reports(env, registered, db, capsys, from_env):
    post_known(registered)
    with db.write() as session:
        age_batches(session, "v1", before_t=M + 150, received_at=utcnow() - OLD)
    if from_env:
        env.setenv("VALVE_HEALTH_RAW_RETENTION_DAYS", "2")
        argv = ["prune", "--max-batches", "1"]
    else:
        argv = ["prune", "--days", "2"]
    assert main(argv) == 0
    assert json.loads(capsys.readouterr().out) == {"valves": 1, "batches": 3, "samples": 9, "minutes": 3}
    with db.read() as session:
        assert rollups_of(session, "v1") == KNOWN_ROLLUPS
