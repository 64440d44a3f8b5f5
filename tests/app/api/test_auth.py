"""Roles: 401 without (or with an unknown) key, 403 with the wrong role, through every endpoint."""

from __future__ import annotations

import pytest

from tests.app.conftest import API, model_body

KEYS = "adm-0123456789abcdef:admin,ing-0123456789abcdef:ingest,rd-0123456789abcdef:read"
ROLE_KEY = {"admin": "adm-0123456789abcdef", "ingest": "ing-0123456789abcdef", "read": "rd-0123456789abcdef"}

# (method, path, body, kind of endpoint, status for a role that may call it); the telemetry
# bodies carry a batch_id so that a second allowed caller gets a duplicate, not a stale batch
ENDPOINTS = [
    ("PUT", f"{API}/models/m1", model_body(), "admin", 200),
    ("GET", f"{API}/models/m1", None, "read", 200),
    ("PUT", f"{API}/valves/v1", {"model_id": "m1"}, "admin", 200),
    ("GET", f"{API}/valves", None, "read", 200),
    ("POST", f"{API}/valves/v1/telemetry",
     {"t": [1.0], "command_ma": [12.0], "position_deg": [45.0], "batch_id": "b1"}, "ingest", 200),
    ("POST", f"{API}/telemetry",
     {"batches": [{"valve_id": "v1", "t": [2.0], "command_ma": [12.0], "position_deg": [45.0],
                   "batch_id": "b2"}]}, "ingest", 200),
    ("GET", f"{API}/valves/v1/prognosis", None, "read", 404),  # no batch accepted yet
    ("GET", f"{API}/valves/v1/history", None, "read", 200),
    ("GET", f"{API}/maintenance/due?horizon_s=1000", None, "read", 200),
    ("GET", f"{API}/prognoses", None, "read", 200),
    ("GET", f"{API}/valves/v1/samples", None, "read", 200),
]
ALLOWED = {"admin": {"admin"}, "ingest": {"ingest", "admin"}, "read": {"read", "admin"}}


@pytest.fixture
def secured(make_client):
    client = make_client(api_keys=KEYS)
    headers = {"Authorization": "Bearer adm-0123456789abcdef"}
    assert client.put(f"{API}/models/m1", json=model_body(), headers=headers).status_code == 201
    assert client.put(f"{API}/valves/v1", json={"model_id": "m1"}, headers=headers).status_code == 201
    return client


def _call(client, method, path, body, key=None, scheme="Bearer"):
    headers = {"Authorization": f"{scheme} {key}"} if key else {}
    return client.request(method, path, json=body, headers=headers)


@pytest.mark.parametrize("method, path, body, kind, allowed_status", ENDPOINTS,
                         ids=[f"{m} {p}" for m, p, *_ in ENDPOINTS])
def test_each_endpoint_checks_roles(secured, method, path, body, kind, allowed_status):
    response = _call(secured, method, path, body)
    assert response.status_code == 401, response.text
    assert response.headers["www-authenticate"] == "Bearer"
    assert _call(secured, method, path, body, key="nope").status_code == 401
    assert _call(secured, method, path, body, key="adm-0123456789abcdef", scheme="Basic").status_code == 401
    for role, key in ROLE_KEY.items():
        status = _call(secured, method, path, body, key=key).status_code
        assert status == (allowed_status if role in ALLOWED[kind] else 403), (role, status)


def test_wrong_role_changes_nothing(secured):
    response = _call(secured, "PUT", f"{API}/models/m1", model_body(friction=2.0), key="rd-0123456789abcdef")
    assert response.status_code == 403
    assert "'read'" in response.json()["detail"]
    assert _call(secured, "GET", f"{API}/models/m1", None, key="rd-0123456789abcdef").json()["version"] == 1


def test_healthz_is_open(secured):
    response = secured.get("/healthz")
    assert response.status_code == 200
    assert response.json()["status"] == "ok"


def test_no_keys_means_open_api(client):
    assert client.put(f"{API}/models/m1", json=model_body()).status_code == 201
    assert client.get(f"{API}/valves").status_code == 200


def test_one_authorization_function_for_every_caller():
    from fastapi import HTTPException

    from app.api.auth import authorize, bearer_key, role_for
    from app.settings import Settings

    settings = Settings(api_keys=KEYS)
    assert settings.api_key_roles is Settings(api_keys=KEYS).api_key_roles  # parsed once per spec
    assert [role_for(settings, k) for k in ("adm-0123456789abcdef", "ing-0123456789abcdef", "rd-0123456789abcdef", "nope", None)] == ["admin", "ingest", "read",
                                                                                  None, None]
    assert authorize(settings, "rd-0123456789abcdef", "read").role == "read"
    for key, kind, status in ((None, "read", 401), ("nope", "read", 401), ("ing-0123456789abcdef", "read", 403),
                              ("rd-0123456789abcdef", "admin", 403)):
        with pytest.raises(HTTPException) as exc:
            authorize(settings, key, kind)
        assert exc.value.status_code == status, (key, kind)
    assert authorize(Settings(api_keys=""), None, "admin").authenticated is False
    assert [bearer_key(h) for h in ("Bearer k", "bearer  k ", "Basic k", "Bearer ", None)] == ["k", "k", None,
                                                                                             None, None]
