"""The dashboard's reads: /session, /prognoses, /valves/{id}/samples (decoded packed batches,
the command as a set-point in degrees), and the pages and vendored chart library it serves."""

from __future__ import annotations

import re

import numpy as np
import pytest

from tests.app.conftest import API

KEYS = "adm-0123456789abcdef:admin,ing-0123456789abcdef:ingest,rd-0123456789abcdef:read"


def test_session_reports_what_a_key_may_do(make_client):
    client = make_client(api_keys=KEYS)
    assert client.get(f"{API}/session").json() == {"auth_required": True, "role": None, "can_read": False,
                                                   "can_act": False}
    for key, role, can_read, can_act in (("rd-0123456789abcdef", "read", True, False),
                                         ("adm-0123456789abcdef", "admin", True, True),
                                         ("ing-0123456789abcdef", "ingest", False, False), ("nope", None, False, False)):
        response = client.get(f"{API}/session", headers={"Authorization": f"Bearer {key}"})
        assert response.status_code == 200
        assert response.json() == {"auth_required": True, "role": role, "can_read": can_read, "can_act": can_act}


def test_session_on_an_open_api(client):
    assert client.get(f"{API}/session").json() == {"auth_required": False, "role": None, "can_read": True,
                                                   "can_act": True}


@pytest.mark.parametrize("path, status", [(f"{API}/prognoses", 200), (f"{API}/valves/v1/samples", 404)])
def test_reads_need_a_read_role(make_client, path, status):
    client = make_client(api_keys=KEYS)
    assert client.get(path).status_code == 401
    assert client.get(path, headers={"Authorization": "Bearer ing-0123456789abcdef"}).status_code == 403
    assert client.get(path, headers={"Authorization": "Bearer rd-0123456789abcdef"}).status_code == status  # no valve v1


def test_fleet_prognoses_in_full_lowest_rul_first(registered, samples):
    client = registered
    assert client.put(f"{API}/valves/v2", json={"model_id": "m1", "site": "south"}).status_code == 201
    assert client.put(f"{API}/valves/v3", json={"model_id": "m1", "site": "south"}).status_code == 201
    for valve_id in ("v1", "v2"):
        assert client.post(f"{API}/valves/{valve_id}/telemetry", json=samples.slice(0, 200).body()).status_code == 200
    page = client.get(f"{API}/prognoses").json()
    assert page["total"] == 3
    ids = [item["valve_id"] for item in page["items"]]
    assert ids[-1] == "v3" and page["items"][-1]["prognosis"] is None  # no prognosis: last
    full = client.get(f"{API}/valves/v1/prognosis").json()
    assert full.pop("replay") is None  # only the latest prognosis says where a replay stands
    assert next(i for i in page["items"] if i["valve_id"] == "v1")["prognosis"] == full
    south = client.get(f"{API}/prognoses", params={"site": "south"}).json()
    assert {i["valve_id"] for i in south["items"]} == {"v2", "v3"}


def test_recent_samples_decode_the_stored_batches(registered, samples):
    client = registered
    assert client.get(f"{API}/valves/v1/samples").json()["t"] == []
    for batch in samples.slice(0, 1000).batches(300):
        assert client.post(f"{API}/valves/v1/telemetry", json=batch.body()).status_code == 200
    body = client.get(f"{API}/valves/v1/samples", params={"seconds": 30}).json()
    expected = samples.slice(0, 1000)
    keep = expected.t >= expected.t[-1] - 30
    assert body["t"] == expected.t[keep].tolist()  # exact: packed float64 round trip
    assert body["position_deg"] == expected.position_deg[keep].tolist()
    assert body["command_ma"] == expected.command_ma[keep].tolist()
    np.testing.assert_allclose(body["command_deg"], (expected.command_ma[keep] - 4.0) / 16.0 * 90.0)
    assert client.get(f"{API}/valves/v1/samples", params={"seconds": 0}).status_code == 422
    assert client.get(f"{API}/valves/nope/samples").status_code == 404


def test_pages_and_vendored_uplot_are_served(client):
    for path in ("/", "/valves/v1"):
        page = client.get(path)
        assert page.status_code == 200
        assert page.headers["content-type"].startswith("text/html")
        assert page.headers["referrer-policy"] == "no-referrer"
        # everything the page loads comes from the app itself: no CDN
        sources = re.findall(r'(?:src|href)="([^"]+)"', page.text)
        assert sources and all(s[0] in "/#" or s.startswith("data:") for s in sources), sources
        for source in sources:
            if source.startswith("/static/"):
                assert client.get(source).status_code == 200, source
    script = client.get("/static/vendor/uplot/uPlot.iife.min.js")
    assert "javascript" in script.headers["content-type"]
    assert script.text.startswith("/*! https://github.com/leeoniya/uPlot (v1.6.32) */")
    for module in ("session", "format", "fleet", "valve"):
        assert client.get(f"/static/js/{module}.js").status_code == 200
    assert client.get("/valves/bad%20id").status_code == 422
