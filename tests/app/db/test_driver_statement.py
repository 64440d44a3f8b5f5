"""DriverStatement (statements on the driver's cursor) against SQLAlchemy's own execution of the
same statement: what one writes the other reads back identically, on every backend."""

from __future__ import annotations

from datetime import UTC, datetime

import pytest
from sqlalchemy import bindparam, insert, select, update

from app.db.driver_statement import driver_statement

from app.db.engine import Database
from app.models import Valve, ValveModel

DOC = {"mean": [0.1, -2.5e-7, 1e300], "nested": {"q": [None, True, "s"]}, "n": 3}


@pytest.fixture
def db(database_url):
    database = Database.from_url(database_url)
    now = datetime(2026, 12, 13, 5, 0, 0, 123456, tzinfo=UTC)
    with database.write() as s:
        s.add(ValveModel(model_id="m", version=1, params={"a": 1}, tuning={}, created_at=now, updated_at=now))
    yield database
    database.dispose()


def _row(valve_id: str) -> dict:
    return {"valve_id": valve_id, "model_id": "m", "label": None, "site": "pad-39A", "estimate": DOC,
            "samples": 2**40, "batches": 3, "usage_time_s": 12.5, "last_t": 1.7e9 + 0.1,
            "prognosis": {"rul_s": {"p50": 1.5e4}}, "rul_p50_s": None, "converged": True,
            "created_at": datetime(2026, 1, 2, 3, 4, 5, 6, tzinfo=UTC),
            "updated_at": datetime(2026, 12, 13, 5, 0, 0, 999999, tzinfo=UTC)}


def _insert_on_the_driver(db, rows: list[dict]) -> tuple[str, ...]:
    """Insert ``rows`` into valves with one driver statement; returns the columns."""
    columns = tuple(rows[0])
    with db.write() as s:
        stmt = driver_statement(s, ("test.insert", columns),
                                lambda: insert(Valve.__table__).values({c: bindparam(c) for c in columns}))
        stmt.execute_many(s, rows)
    return columns


def test_insert_on_the_driver_reads_back_through_sqlalchemy(db):
    rows = [_row("A1"), _row("A2")]
    columns = _insert_on_the_driver(db, rows)
    with db.read() as s:
        stored = {v.valve_id: v for v in s.scalars(select(Valve).where(Valve.valve_id.in_(["A1", "A2"])))}
        for row in rows:
            got = stored[row["valve_id"]]
            for c in columns:
                assert getattr(got, c) == row[c], c


def test_select_on_the_driver_equals_sqlalchemy(db):
    with db.write() as s:
        s.connection().execute(insert(Valve.__table__), [_row("B1"), _row("B2"), _row("B3")])
    v = Valve.__table__.c
    cols = (v.valve_id, v.site, v.estimate, v.samples, v.last_t, v.converged, v.updated_at, v.rul_p50_s)

    def build():
        return (select(*cols).where(v.valve_id.in_([bindparam("id_0"), bindparam("id_1")]))
                .order_by(v.valve_id).with_for_update())

    with db.write() as s:
        ours = driver_statement(s, ("test.select", 2), build).fetch_all(s, {"id_0": "B3", "id_1": "B1"})
        theirs = s.connection().execute(select(*cols).where(v.valve_id.in_(["B1", "B3"])).order_by(v.valve_id)).all()
    assert [tuple(r) for r in ours] == [tuple(r) for r in theirs]
    assert ours[0].estimate == DOC and ours[1].valve_id == "B3"


def test_update_on_the_driver_and_rollback(db):
    with db.write() as s:
        s.connection().execute(insert(Valve.__table__), [_row("C1")])
    table = Valve.__table__

    def build():
        return (update(table).where(table.c.valve_id == bindparam("key"))
                .values(estimate=bindparam("estimate"), last_t=bindparam("last_t")))

    with db.write() as s:
        driver_statement(s, "test.update", build).execute_many(s, [{"key": "C1", "estimate": {"x": [1.0]}, "last_t": 2.0}])
    with pytest.raises(RuntimeError), db.write() as s:  # the driver's statements share the transaction
        driver_statement(s, "test.update", build).execute_many(s, [{"key": "C1", "estimate": None, "last_t": 9.0}])
        raise RuntimeError("roll back")
    with db.read() as s:
        got = s.get(Valve, "C1")
        assert got.estimate == {"x": [1.0]} and got.last_t == 2.0


def test_rows_sharing_values_are_each_stored_with_their_own(db):
    """Values converted once per object within a call: shared objects, equal but distinct ones
    and different ones, interleaved, each row reads back its own."""
    shared_time = datetime(2026, 5, 6, 7, 8, 9, 10, tzinfo=UTC)
    shared_doc = {"a": [1.0, 2.0]}
    rows = []
    for i in range(6):
        row = _row(f"D{i}")
        row["created_at"] = shared_time if i % 2 else datetime(2026, 5, 6, 7, 8, 9, i, tzinfo=UTC)
        row["updated_at"] = shared_time
        row["estimate"] = shared_doc if i < 3 else {"a": [float(i)]}
        row["prognosis"] = None if i == 4 else {"i": i}
        rows.append(row)
    columns = _insert_on_the_driver(db, rows)
    with db.read() as s:
        stored = {v.valve_id: v for v in s.scalars(select(Valve).where(Valve.valve_id.like("D%")))}
        for row in rows:
            got = stored[row["valve_id"]]
            assert [getattr(got, c) for c in columns] == [row[c] for c in columns], row["valve_id"]
