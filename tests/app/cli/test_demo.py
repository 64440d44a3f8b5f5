"""``valve-health demo`` end to end on a short horizon: it serves, registers a fleet of >= 12
valves with every damage mode, streams their telemetry through the HTTP API and exits."""

from __future__ import annotations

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
    port = _free_port()
    database = tmp_path / "demo.db"
    code = run_demo(valves=12, speed=2000.0, batch_s=0.05, port=port, database=str(database),
                    exit_when_done=True, max_usage_s=150.0)
    assert code == 0
    out = capsys.readouterr().out
    assert f"http://127.0.0.1:{port}/docs" in out
    engine = sa.create_engine(f"sqlite:///{database}")
    with engine.connect() as conn:
        rows = conn.execute(sa.text("SELECT valve_id, samples, rul_p50_s FROM valves")).all()
        jobs = conn.execute(sa.text("SELECT status FROM refit_jobs")).scalars().all()
    engine.dispose()
    assert len(rows) == 12
    assert all(samples == 1501 for _, samples, _ in rows)  # 150 s at 10 Hz, every sample once
    assert all(rul is not None for _, _, rul in rows)
    assert jobs == ["done"]
