"""The schema and the hot queries leave room for Citus: ``valve_id`` is the distribution column
of every per-valve table, and every statement that the hot paths (ingesting a batch, reading a
prognosis, listing one valve's history, samples, minutes and events) run against those tables
filters on it (or, inserting, sets it), so each goes to one shard. The statements are captured
as SQLite runs them (``set_trace_callback`` sees even those run on the driver's cursor); the
SQL is the same on PostgreSQL."""

from __future__ import annotations

import re

import pytest
from sqlalchemy import event

import app.models  # noqa: F401
from app.db.engine import Base
from app.events.sources import SQLitePoller
from tests.app.conftest import API

DISTRIBUTION_COLUMN = "valve_id"
DISTRIBUTED = {"valves", "telemetry_batches", "prognosis_snapshots", "telemetry_rollups", "maintenance_events",
               "valve_lives", "alarms", "valve_replays"}
REFERENCE = {"valve_models", "surrogates", "refit_jobs", "worker_heartbeats", "webhooks"}  # small, on every node
LOCAL = {"webhook_deliveries"}  # the webhook outbox: the worker's queue, kept on the coordinator
# per-valve rows without the column yet: they gain valve_id before distribution (docs/operations.md)
TO_EXTEND = {"alarm_transitions"}
_NOT_SQL = re.compile(r"^\s*(BEGIN|COMMIT|ROLLBACK|SAVEPOINT|RELEASE|PRAGMA|SELECT 1\b)", re.I)
_FILTER = re.compile(rf"\b{DISTRIBUTION_COLUMN}\b\s*(=|IN\b)", re.I)


# tables whose primary key is a bare surrogate ``id``: on Citus it becomes (valve_id, id)
# (docs/operations.md); nothing looks a row up by ``id`` alone on PostgreSQL
REKEYED = {"telemetry_batches", "prognosis_snapshots", "telemetry_rollups", "maintenance_events", "alarms",
           "valve_replays"}


def test_every_table_is_distributed_by_valve_id_or_a_reference_table():
    tables = Base.metadata.tables
    assert set(tables) == DISTRIBUTED | REFERENCE | LOCAL | TO_EXTEND
    assert all(DISTRIBUTION_COLUMN not in tables[n].c for n in TO_EXTEND)  # else: move it to DISTRIBUTED
    for name in DISTRIBUTED:
        table = tables[name]
        assert DISTRIBUTION_COLUMN in table.c, name
        for constraint in table.constraints:
            columns = {c.name for c in constraint.columns} if hasattr(constraint, "columns") else set()
            kind = type(constraint).__name__
            if kind in ("PrimaryKeyConstraint", "UniqueConstraint"):
                # Citus: a unique key of a distributed table must hold the distribution column
                assert DISTRIBUTION_COLUMN in columns or (columns == {"id"} and name in REKEYED), (name, columns)
            if kind == "ForeignKeyConstraint" and constraint.referred_table.name in DISTRIBUTED:
                assert columns == {DISTRIBUTION_COLUMN}, (name, columns)  # co-located by valve_id
        assert not [i for i in table.indexes if i.unique and DISTRIBUTION_COLUMN not in {c.name for c in i.columns}]
    assert {n for n in DISTRIBUTED if {c.name for c in tables[n].primary_key.columns} == {"id"}} == REKEYED


@pytest.fixture
def paused_poller(monkeypatch):
    """SQLite's event poller does nothing (its cursor query is not a request's)."""

    async def paused(self) -> None:
        import asyncio

        await asyncio.Event().wait()

    monkeypatch.setattr(SQLitePoller, "_run", paused)


@pytest.fixture
def captured(registered):
    """The SQL every pooled connection runs from now on."""
    statements: list[str] = []
    engine = registered.app.state.db.engine
    if engine.dialect.name != "sqlite":
        pytest.skip("statements are captured on SQLite")

    def trace(dbapi_connection, *_args) -> None:
        dbapi_connection.set_trace_callback(statements.append)

    event.listen(engine, "checkout", trace)
    yield statements
    event.remove(engine, "checkout", trace)


def _offending(statements: list[str]) -> list[str]:
    bad = []
    for sql in statements:
        if _NOT_SQL.match(sql):
            continue
        touched = {t for t in DISTRIBUTED if re.search(rf"\b{t}\b", sql)}
        if not touched:
            continue  # reference tables only
        if sql.lstrip().upper().startswith("INSERT"):
            columns = sql[sql.index("(") + 1: sql.index(")")]
            if not re.search(rf"\b{DISTRIBUTION_COLUMN}\b", columns):
                bad.append(sql)
            continue
        where = re.split(r"\bWHERE\b", sql, maxsplit=1, flags=re.I)
        if len(where) < 2 or not _FILTER.search(where[1]):
            bad.append(sql)
    return bad


def test_hot_queries_filter_on_the_distribution_column(paused_poller, registered, captured, samples):
    client = registered
    assert client.post(f"{API}/valves/v1/telemetry", json=samples.slice(0, 300).body(batch_id="a")).status_code == 200
    assert client.post(f"{API}/telemetry", json={"batches": [
        {"valve_id": "v1", **samples.slice(300, 600).body(batch_id="b")}]}).status_code == 200
    ingest = list(captured)
    for path in ("/valves/v1/prognosis", "/valves/v1", "/valves/v1/history", "/valves/v1/samples",
                 "/valves/v1/minutes", "/valves/v1/events"):
        assert client.get(API + path).status_code == 200, path
    assert len(ingest) > 5 and len(captured) > len(ingest)  # the capture saw them
    assert any(re.match(r"\s*INSERT INTO telemetry_batches", s) for s in ingest)
    assert _offending(captured) == []


def test_the_check_catches_a_statement_without_the_filter():
    assert _offending(["SELECT max(id) FROM prognosis_snapshots",
                       "SELECT * FROM valves v JOIN valve_models m ON m.model_id = v.model_id WHERE m.version = 1",
                       "INSERT INTO telemetry_rollups (minute_t, n) VALUES (1, 2)"]) == [
        "SELECT max(id) FROM prognosis_snapshots",
        "SELECT * FROM valves v JOIN valve_models m ON m.model_id = v.model_id WHERE m.version = 1",
        "INSERT INTO telemetry_rollups (minute_t, n) VALUES (1, 2)"]
    assert _offending(["SELECT batch_id FROM telemetry_batches WHERE telemetry_batches.valve_id IN (?)",
                       "UPDATE valves SET samples=? WHERE valves.valve_id = ?",
                       "INSERT INTO prognosis_snapshots (valve_id, last_t) VALUES (?, ?)"]) == []
