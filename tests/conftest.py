"""Shared fixtures: a migrated database per backend (SQLite always, PostgreSQL when
VALVE_HEALTH_TEST_POSTGRES_URL is set, in a private schema), emptied before each test."""

from __future__ import annotations

import os
import uuid
from collections.abc import Callable, Iterator
from urllib.parse import quote

import pytest
import sqlalchemy as sa

POSTGRES_URL = os.environ.get("VALVE_HEALTH_TEST_POSTGRES_URL")

BACKENDS = [
    pytest.param("sqlite", id="sqlite"),
    pytest.param("postgresql", id="postgresql", marks=[
        pytest.mark.postgres,
        pytest.mark.skipif(not POSTGRES_URL, reason="VALVE_HEALTH_TEST_POSTGRES_URL is not set"),
    ]),
]


def _with_search_path(url: str, schema: str) -> str:
    sep = "&" if "?" in url else "?"
    return f"{url}{sep}options={quote(f'-csearch_path={schema}')}"


class MigratedDatabase:
    """A database at the head revision; ``reset()`` empties every table."""

    def __init__(self, url: str) -> None:
        from app.db.engine import make_engine

        self.url = url
        self.engine = make_engine(url)

    def reset(self) -> None:
        import app.models  # noqa: F401
        from app.db.engine import Base

        tables = list(reversed(Base.metadata.sorted_tables))
        with self.engine.begin() as conn:
            if self.engine.dialect.name == "postgresql":
                conn.execute(sa.text("TRUNCATE " + ", ".join(t.name for t in tables)
                                     + " RESTART IDENTITY CASCADE"))
            else:
                for table in tables:
                    conn.execute(table.delete())


@pytest.fixture(scope="session")
def sqlite_database(tmp_path_factory) -> Iterator[MigratedDatabase]:
    from app.db.migrate import upgrade

    url = f"sqlite:///{tmp_path_factory.mktemp('db') / 'valve_health.db'}"
    upgrade(url)
    db = MigratedDatabase(url)
    yield db
    db.engine.dispose()


@pytest.fixture(scope="session")
def postgresql_database() -> Iterator[MigratedDatabase]:
    from app.db.engine import make_engine, normalize_url
    from app.db.migrate import upgrade

    assert POSTGRES_URL
    schema = f"vh_test_{uuid.uuid4().hex[:12]}"
    admin = make_engine(POSTGRES_URL)
    with admin.begin() as conn:
        conn.execute(sa.text(f'CREATE SCHEMA "{schema}"'))
    url = _with_search_path(normalize_url(POSTGRES_URL), schema)
    upgrade(url)
    db = MigratedDatabase(url)
    yield db
    db.engine.dispose()
    with admin.begin() as conn:
        conn.execute(sa.text(f'DROP SCHEMA "{schema}" CASCADE'))
    admin.dispose()


@pytest.fixture(params=BACKENDS)
def backend(request) -> str:
    return request.param


@pytest.fixture
def database_url(backend, request) -> str:
    """URL of an empty, migrated database of the test's backend."""
    db: MigratedDatabase = request.getfixturevalue(f"{backend}_database")
    db.reset()
    return db.url


@pytest.fixture
def postgres_url(request) -> str:
    """An empty migrated PostgreSQL database (tests that only make sense there)."""
    if not POSTGRES_URL:
        pytest.skip("VALVE_HEALTH_TEST_POSTGRES_URL is not set")
    db: MigratedDatabase = request.getfixturevalue("postgresql_database")
    db.reset()
    return db.url


@pytest.fixture
def make_client(database_url) -> Iterator[Callable[..., object]]:
    """``make_client(api_keys="k:admin", **settings)`` -> an entered TestClient."""
    from fastapi.testclient import TestClient

    from app.main import create_app
    from app.settings import Settings

    clients: list[TestClient] = []

    def factory(**overrides) -> TestClient:
        settings = Settings(database_url=database_url, **overrides)
        client = TestClient(create_app(settings))
        client.__enter__()
        clients.append(client)
        return client

    yield factory
    for client in reversed(clients):
        client.__exit__(None, None, None)


@pytest.fixture
def client(make_client):
    """An open API (no keys) on the test database."""
    return make_client()
