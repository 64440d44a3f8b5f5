"""Alembic: upgrade head and downgrade base on each backend, and the migrated schema matches
the ORM metadata exactly."""

from __future__ import annotations

import uuid

import pytest
import sqlalchemy as sa
from alembic.autogenerate import compare_metadata
from alembic.migration import MigrationContext

import app.models  # noqa: F401
from app.db.engine import Base, make_engine, normalize_url
from app.db.migrate import downgrade, upgrade
from tests.conftest import POSTGRES_URL, _with_search_path

TABLES = {"valve_models", "surrogates", "refit_jobs", "valves", "telemetry_batches", "telemetry_rollups",
          "prognosis_snapshots", "webhooks", "webhook_deliveries"}


@pytest.fixture
def fresh_url(backend, tmp_path):
    if backend == "sqlite":
        yield f"sqlite:///{tmp_path / 'fresh.db'}"
        return
    schema = f"vh_mig_{uuid.uuid4().hex[:10]}"
    admin = make_engine(POSTGRES_URL)
    with admin.begin() as conn:
        conn.execute(sa.text(f'CREATE SCHEMA "{schema}"'))
    try:
        yield _with_search_path(normalize_url(POSTGRES_URL), schema)
    finally:
        with admin.begin() as conn:
            conn.execute(sa.text(f'DROP SCHEMA "{schema}" CASCADE'))
        admin.dispose()


def test_upgrade_then_downgrade(fresh_url):
    upgrade(fresh_url)
    engine = make_engine(fresh_url)
    try:
        assert TABLES <= set(sa.inspect(engine).get_table_names())
        with engine.connect() as conn:
            diff = compare_metadata(MigrationContext.configure(conn), Base.metadata)
        assert diff == [], f"migrations and ORM models disagree: {diff}"
        downgrade(fresh_url)
        engine.dispose()
        assert set(sa.inspect(engine).get_table_names()) & TABLES == set()
        upgrade(fresh_url)  # and back up again: downgrade left nothing behind
        engine.dispose()
        assert TABLES <= set(sa.inspect(engine).get_table_names())
    finally:
        engine.dispose()


def test_migrate_command_upgrades(monkeypatch, tmp_path):
    from app.cli import main
    from app.settings import get_settings

    url = f"sqlite:///{tmp_path / 'cli.db'}"
    monkeypatch.setenv("VALVE_HEALTH_DATABASE_URL", url)
    get_settings.cache_clear()
    try:
        assert main(["migrate"]) == 0
        engine = sa.create_engine(url)
        assert TABLES <= set(sa.inspect(engine).get_table_names())
        assert main(["migrate", "--downgrade", "base"]) == 0
        engine.dispose()
        assert not TABLES & set(sa.inspect(engine).get_table_names())
        engine.dispose()
    finally:
        get_settings.cache_clear()
