"""Settings: API key parsing, the loopback rule, URL normalization."""

from __future__ import annotations

import pytest

from app.cli import main
from app.db.engine import normalize_url
from app.settings import Settings, UnsafeSettingsError, is_loopback, parse_api_keys


def test_api_keys_parse_into_roles():
    assert parse_api_keys("a1:admin, r1:read,i1:ingest,") == {"a1": "admin", "r1": "read", "i1": "ingest"}
    assert parse_api_keys("") == {}


@pytest.mark.parametrize("spec, fragment", [
    ("k1:root", "'root'"),
    ("justakey", "'justakey'"),
    (":admin", "':admin'"),
    ("k:read,k:admin", "different role"),
])
def test_bad_api_keys_name_the_entry(spec, fragment):
    with pytest.raises(ValueError, match=fragment):
        parse_api_keys(spec)
    with pytest.raises(ValueError):
        Settings(api_keys=spec)


def test_settings_read_the_environment(monkeypatch):
    monkeypatch.setenv("VALVE_HEALTH_DATABASE_URL", "sqlite:///x.db")
    monkeypatch.setenv("VALVE_HEALTH_API_KEYS", "s3cret:admin")
    monkeypatch.setenv("VALVE_HEALTH_MAX_BODY_BYTES", "4096")
    settings = Settings()
    assert settings.database_url == "sqlite:///x.db"
    assert settings.api_key_roles == {"s3cret": "admin"}
    assert settings.max_body_bytes == 4096


def test_settings_refuse_an_open_api_off_loopback_and_so_does_create_app():
    from app.main import create_app

    with pytest.raises(UnsafeSettingsError, match="'0.0.0.0'"):
        Settings(host="0.0.0.0", api_keys="")
    Settings(host="0.0.0.0", api_keys="k:admin")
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
    Settings(api_keys="k:admin").check_safe_to_serve("0.0.0.0")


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
