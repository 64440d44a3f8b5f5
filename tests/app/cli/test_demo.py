"""``valve-health demo`` end to end on a short horizon: it serves, registers a fleet of >= 12
valves with every damage mode, streams their telemetry through the HTTP API and exits."""

from __future__ import annotations

import json
import socket

import sqlalchemy as sa

from app.cli.demo import fleet, run_demo


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_default_fleet_mixes_modes_fractions_and_wear():
    from prognostics import ValveParams

    members = fleet(12, ValveParams())
    assert len(members) == 12
    scenarios = [m.scenario for m in members]
    assert any(s.friction_wear_rate > 0 and s.resistance_wear_rate == 0 for s in scenarios)
    assert any(s.resistance_wear_rate > 0 and s.friction_wear_rate == 0 for s in scenarios)
    assert any(s.resistance_wear_rate > 0 and s.friction_wear_rate > 0 for s in scenarios)
    assert len({s.moving_fraction for s in scenarios}) >= 3
    assert len({(s.friction_wear_rate, s.resistance_wear_rate) for s in scenarios}) >= 6


def test_demo_streams_a_fleet_through_the_api(tmp_path, capsys):
    """Two lives of 150 s per valve: the first ends with a replacement, the second streams."""
    port = _free_port()
    database = tmp_path / "demo.db"
    code = run_demo(valves=12, speed=2000.0, batch_s=0.05, port=port, database=str(database),
                    exit_when_done=True, max_usage_s=150.0, replace_after_s=0.2, lives=2)
    assert code == 0
    out = capsys.readouterr().out
    assert f"http://127.0.0.1:{port}/docs" in out
    engine = sa.create_engine(f"sqlite:///{database}")
    with engine.connect() as conn:
        rows = conn.execute(sa.text("SELECT valve_id, samples, life, prognosis FROM valves")).all()
        jobs = conn.execute(sa.text("SELECT status FROM refit_jobs")).scalars().all()
        events = conn.execute(sa.text("SELECT valve_id, kind, life FROM maintenance_events")).all()
        snapshots = dict(conn.execute(sa.text("SELECT life, sum(samples = 1501) FROM prognosis_snapshots "
                                              "GROUP BY life")).all())
    engine.dispose()
    assert len(rows) == 12
    assert all(samples == 1501 and life == 2 for _, samples, life, _ in rows)  # 150 s at 10 Hz, once
    assert all(json.loads(prognosis)["life"] == 2 for *_, prognosis in rows)
    # lives that did not reach their end are replaced without a failure
    assert sorted(events) == sorted((f"valve-{i:02d}", "replaced", 1) for i in range(1, 13))
    assert snapshots == {1: 12, 2: 12}  # each life's last snapshot has all its samples
    assert jobs == ["done"]
