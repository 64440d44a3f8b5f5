"""A known stream of four small batches and the hand-computed rollups of its first three minutes."""

from __future__ import annotations

from datetime import timedelta

from tests.app.conftest import API

M = 1_700_000_040.0  # a minute boundary
# (t offset from M, command_ma, position_deg) per batch; 12 mA asks for 45 deg, 20 for 90, 4 for 0
KNOWN = [
    [(58, 12, 45.0), (59, 12, 44.0), (60, 20, 40.0), (61, 20, 60.0)],
    [(62, 20, 89.5), (119, 20, 90.0), (120, 4, 90.5)],
    [(121, 4, 50.0), (122, 4, 0.5)],
    [(180, 4, 0.2), (181, 12, 1.0)],
]
# the minutes of the first three batches (hand-computed; deadband 0.02 rad = 1.146 deg, gaps > 2 s)
KNOWN_ROLLUPS = [
    (M, 2, 44.0, 45.0, 44.5, 1, 0.0),
    (M + 60, 4, 40.0, 90.0, 69.875, 1, 2.0),
    (M + 120, 3, 0.5, 90.5, 47.0, 0, 2.0),
]
OLD = timedelta(days=3)


def post_one(client, rows, batch_id):
    body = {"batch_id": batch_id, "t": [M + r[0] for r in rows], "command_ma": [float(r[1]) for r in rows],
            "position_deg": [r[2] for r in rows]}
    response = client.post(f"{API}/valves/v1/telemetry", json=body)
    assert response.status_code == 200, response.text


def post_known(client) -> None:
    for i, rows in enumerate(KNOWN):
        post_one(client, rows, f"b{i}")
