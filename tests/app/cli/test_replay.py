"""``valve-health replay VALVE_ID``: runs the replay here with a progress bar and prints the job;
an unknown valve or one without telemetry is one line and exit status 1."""

from __future__ import annotations

import json

import pytest

from app.cli import main
from tests.app.conftest import API, model_body
from tests.app.services.test_replay import BATCH, _stream


@pytest.fixture
def env(monkeypatch, database_url):
    from app.settings import get_settings

    monkeypatch.setenv("VALVE_HEALTH_DATABASE_URL", database_url)
    get_settings.cache_clear()
    yield monkeypatch
    get_settings.cache_clear()


def test_replays_with_a_progress_bar(env, registered, db, samples, capsys):
    batches = samples.batches(BATCH)
    _stream(registered, "v1", batches)
    assert registered.put(f"{API}/models/m1", json=model_body(friction=1.1)).status_code == 200
    assert main(["replay", "v1", "--chunk-batches", "8"]) == 0
    out, err = capsys.readouterr()
    job = json.loads(out)
    assert (job["state"], job["reason"], job["model_version"], job["batches_done"]) == ("done", "request", 2,
                                                                                        len(batches))
    frames = err.split("\r")
    assert "0/? batches  queued" in frames[1] and frames[-1].startswith(f"[{'#' * 30}] 100%")
    assert f"  8/{len(batches)} batches  running" in err
    prognosis = registered.get(f"{API}/valves/v1/prognosis").json()
    assert (prognosis["model_version"], prognosis["estimate_model_version"]) == (2, 2)


@pytest.mark.parametrize(("valve", "message"), [
    ("nope", "valve-health replay: valve 'nope' is not registered\n"),
    ("v1", "valve-health replay: valve 'v1' has no telemetry in its current life (life 1): nothing to replay\n"),
])
def test_what_cannot_be_replayed_is_one_line(env, registered, capsys, valve, message):
    assert main(["replay", valve]) == 1
    out, err = capsys.readouterr()
    assert (out, err) == ("", message)
