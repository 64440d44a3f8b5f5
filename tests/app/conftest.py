"""Fixtures for the service tests: simulated telemetry, a registered model and valve, and the
worker's view of the database."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pytest
from prognostics import ValveParams
from prognostics.simulate import Scenario, paper_scenarios, simulate

API = "/api/v1"
T0 = 1_700_000_000.0  # batches use Unix-like times


@dataclass(frozen=True)
class Samples:
    t: np.ndarray
    command_ma: np.ndarray
    position_deg: np.ndarray

    def slice(self, start: int, stop: int) -> "Samples":
        return Samples(self.t[start:stop], self.command_ma[start:stop], self.position_deg[start:stop])

    def body(self, **extra) -> dict:
        return {"t": self.t.tolist(), "command_ma": self.command_ma.tolist(),
                "position_deg": self.position_deg.tolist(), **extra}

    def batches(self, size: int) -> list["Samples"]:
        return [self.slice(i, i + size) for i in range(0, self.t.size, size)]


def model_body(**overrides) -> dict:
    body = ValveParams().as_dict()
    body.update(overrides)
    return body


@pytest.fixture(scope="session")
def samples() -> Samples:
    """300 s of a fast-wearing valve at 10 Hz (3001 samples)."""
    friction = paper_scenarios()["friction"]
    sim = simulate(Scenario("test", friction.friction_wear_rate, 0.0, 0.8, duration_s=300.0),
                   rng=np.random.default_rng(7))
    tel = sim.telemetry
    return Samples(tel.t_s + T0, tel.command_ma, tel.position_deg)


@pytest.fixture
def db(database_url):
    from app.db.engine import Database

    database = Database.from_url(database_url)
    yield database
    database.dispose()


@pytest.fixture
def registered(client, db):
    """Model m1 (default physics, surrogate fitted) and valve v1 on it; returns the client.

    Without a ready surrogate every prediction simulates to EOL directly (~0.2 s each).
    """
    from app.worker import run_once

    assert client.put(f"{API}/models/m1", json=model_body()).status_code == 201
    assert run_once(db) is not None
    assert client.put(f"{API}/valves/v1", json={"model_id": "m1", "site": "north"}).status_code == 201
    return client
