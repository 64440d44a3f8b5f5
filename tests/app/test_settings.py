"""Settings: API key parsing, the loopback rule, URL normalization."""

from __future__ import annotations

import pytest

from app.cli import main
from app.db.engine import normalize_url
from app.settings import Settings, UnsafeSettingsError, is_loopback, parse_api_keys

A1, R1, I1, K = "a1" * 8, "r1" * 8, "i1" * 8, "k" * 16


def test_api_keys_parse_into_roles():
    assert parse_api_keys(f"{A1}:admin, {R1}:read,{I1}:ingest,") == {A1: "admin", R1: "read", I1: "ingest"}
    assert parse_api_keys("") == {}


def test_named_keys_and_unnamed_keys_shown_by_role_and_fingerprint():
    colon_key = "with:colon:" + "c" * 10
    settings = Settings(api_keys=f"{A1}:admin:Alice Smith, {R1}:read,{colon_key}:admin:night shift")
    assert settings.api_key_roles == {A1: "admin", R1: "read", colon_key: "admin"}
    names = settings.api_key_names
    assert (names[A1], names[colon_key]) == ("Alice Smith", "night shift")
    assert names[R1] == "read key " + __import__("hashlib").sha256(R1.encode()).hexdigest()[:6]
    assert R1 not in names[R1]


@pytest.mark.parametrize("spec, fragment", [
    (f"{K}:root", "'root'"),
    ("justakey-justakey", "entry 0 must look like 'key:role' or 'key:role:name' \\(it has no role\\)"),
    (":admin", "entry 0 must look like 'key:role' or 'key:role:name' \\(it has no key\\)"),
    (f"{K}:admin:", "entry 0 \\(role 'admin'\\) has a name that is empty"),
    (f"{K}:admin:{'n' * 65}", "longer than 64 characters"),
    (f"{K}:admin:alice,{K}:admin:bob", "entry 1 \\(role 'admin'\\) repeats a key with another name"),
    (f"{K}:boss:root", "entry 0 has role 'root'; roles are admin, ingest, read"),
    (f"read:{K}", "entry 0 \\(role of 16 characters\\) is 4 characters long"),  # written the wrong way round
    (f"{K}:read,{K}:admin", "different role"),
    (f"{A1}:admin,short-key:read", "entry 1 \\(role 'read'\\) is 9 characters long; keys must have at least 16"),
    (f"{A1}:admin,{'x' * 15}\x00:read", "entry 1 \\(role 'read'\\) holds a space or control character"),
])
def test_bad_api_keys_name_the_entry_but_never_the_key(spec, fragment):
    with pytest.raises(ValueError, match=fragment) as raised:
        parse_api_keys(spec)
    for key in spec.replace(",", ":").split(":"):
        if key not in ("admin", "read", "root", ""):
            assert key not in str(raised.value)
    with pytest.raises(ValueError):
        Settings(api_keys=spec)


def test_settings_read_the_environment(monkeypatch):
    monkeypatch.setenv("VALVE_HEALTH_DATABASE_URL", "sqlite:///x.db")
    monkeypatch.setenv("VALVE_HEALTH_API_KEYS", f"{K}:admin")
    monkeypatch.setenv("VALVE_HEALTH_MAX_BODY_BYTES", "4096")
    settings = Settings()
    assert settings.database_url == "sqlite:///x.db"
    assert settings.api_key_roles == {K: "admin"}
    assert settings.max_body_bytes == 4096


def test_settings_refuse_an_open_api_off_loopback_and_so_does_create_app():
    from app.main import create_app

    with pytest.raises(UnsafeSettingsError, match="'0.0.0.0'"):
        Settings(host="0.0.0.0", api_keys="")
    Settings(host="0.0.0.0", api_keys=f"{K}:admin")
    copied = Settings().model_copy(update={"host": "0.0.0.0"})  # a copy skips validation
    with pytest.raises(UnsafeSettingsError):
        create_app(copied)


@pytest.mark.parametrize("host, loopback", [
    ("127.0.0.1", True), ("localhost", True), ("::1", True), ("127.0.0.2", True),
    ("0.0.0.0", False), ("192.168.1.4", False), ("example.com", False), ("::", False),
])
def test_loopback_detection(host, loopback):
    assert is_loopback(host) is loopback


def test_open_api_refused_off_loopback():
    with pytest.raises(UnsafeSettingsError, match="'0.0.0.0'"):
        Settings(api_keys="").check_safe_to_serve("0.0.0.0")
    Settings(api_keys="").check_safe_to_serve("127.0.0.1")
    Settings(api_keys=f"{K}:admin").check_safe_to_serve("0.0.0.0")


def test_serve_command_refuses_to_start_without_keys_on_public_host(monkeypatch, capsys):
    monkeypatch.delenv("VALVE_HEALTH_API_KEYS", raising=False)
    from app.settings import get_settings

    get_settings.cache_clear()
    try:
        assert main(["serve", "--host", "0.0.0.0", "--port", "8999"]) == 2
    finally:
        get_settings.cache_clear()
    assert "refusing to serve on non-loopback host '0.0.0.0'" in capsys.readouterr().err


@pytest.mark.parametrize("url, expected", [
    ("postgresql://u@h:5432/db", "postgresql+psycopg://u@h:5432/db"),
    ("postgres://u:p@h/db", "postgresql+psycopg://u:p@h/db"),
    ("postgresql+psycopg://u@h/db", "postgresql+psycopg://u@h/db"),
    ("sqlite:///./x.db", "sqlite:///./x.db"),
])
def test_database_urls_use_psycopg3(url, expected):
    assert normalize_url(url) == expected


@pytest.mark.parametrize("command", [["serve", "--port", "8999"], ["worker"], ["migrate"]])
def test_a_short_key_stops_every_command_with_one_line_naming_the_variable(monkeypatch, capsys, command):
    monkeypatch.setenv("VALVE_HEALTH_API_KEYS", f"{A1}:admin,tiny-secret:read")
    from app.settings import get_settings

    get_settings.cache_clear()
    try:
        assert main(command) == 2
    finally:
        get_settings.cache_clear()
    err = capsys.readouterr().err
    assert err == (f"valve-health {command[0]}: VALVE_HEALTH_API_KEYS: API key entry 1 (role 'read') "
                   "is 11 characters long; keys must have at least 16\n")
    assert "tiny-secret" not in err and A1 not in err
