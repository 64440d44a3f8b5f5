"""Core statements compiled once per dialect and run on the driver's cursor (the hot paths)."""

from __future__ import annotations

from collections.abc import Callable, Hashable, Sequence
from typing import Any, NamedTuple
from weakref import WeakKeyDictionary

from sqlalchemy.engine import Dialect
from sqlalchemy.orm import Session


class DriverStatement:
    """A Core statement compiled once for a dialect and run on the DB-API cursor of the
    session's connection, inside the session's transaction.

    The SQL text and the value conversions are SQLAlchemy's own (the compiled string with the
    dialect's paramstyle, each column type's bind and result processors), so what is stored
    and read back is identical to executing the statement through SQLAlchemy; what is skipped
    is the per-execution work (cache key, execution context, result wrapping), about 0.15 ms
    a statement, which is most of the database time of a telemetry request. For the hot paths
    only: build the statement with explicit ``bindparam`` names (no expanding IN lists).
    """

    def __init__(self, stmt: Any, dialect: Dialect) -> None:
        compiled = stmt.compile(dialect=dialect)
        self.sql: str = compiled.string
        self.names: list[str] = list(compiled.positiontup or compiled.binds)
        self.positional = compiled.positiontup is not None
        binds = compiled.binds
        self.processors = [(name, p) for name in dict.fromkeys(self.names)
                           if (p := binds[name].type.dialect_impl(dialect).bind_processor(dialect))]
        self.dialect = dialect
        self.columns = list(stmt.selected_columns) if stmt.is_select else []
        self.row_type = NamedTuple("Row", [(c.key, Any) for c in self.columns])  # type: ignore[misc]
        self.result_processors: list[tuple[int, Callable]] | None = None  # from the first result

    def _result_processors(self, description) -> list[tuple[int, Callable]]:
        # a column's result processor may depend on the driver's type code (cursor.description)
        d = self.dialect
        return [(i, p) for i, (c, desc) in enumerate(zip(self.columns, description))
                if (p := c.type.dialect_impl(d).result_processor(d, desc[1]))]

    def _params(self, values: dict[str, Any], done: dict[tuple[str, int], tuple[Any, Any]] | None = None) -> Any:
        """The driver's parameters of one row. ``done`` remembers, across the rows of one call,
        each processed value by identity (rows of a request share e.g. its time: the SQLite
        datetime conversion is ~3 us); processors are pure, and the rows cannot change while
        they are converted."""
        if self.processors:
            values = dict(values)
            for name, process in self.processors:
                value = values[name]
                if done is None:
                    values[name] = process(value)
                    continue
                key = (name, id(value))
                hit = done.get(key)
                if hit is None or hit[0] is not value:
                    hit = done[key] = (value, process(value))  # holding value keeps its id unique
                values[name] = hit[1]
        return [values[n] for n in self.names] if self.positional else values

    def execute_many(self, session: Session, rows: Sequence[dict[str, Any]]) -> None:
        cursor = session.connection().connection.cursor()
        done: dict[tuple[str, int], tuple[Any, Any]] = {}
        try:
            cursor.executemany(self.sql, [self._params(r, done) for r in rows])
        finally:
            cursor.close()

    def fetch_all(self, session: Session, values: dict[str, Any]) -> list[Any]:
        cursor = session.connection().connection.cursor()
        try:
            cursor.execute(self.sql, self._params(values))
            rows = cursor.fetchall()
            if self.result_processors is None:
                self.result_processors = self._result_processors(cursor.description)
        finally:
            cursor.close()
        out = []
        for row in rows:
            if self.result_processors:
                row = list(row)
                for i, process in self.result_processors:
                    row[i] = process(row[i])
            out.append(self.row_type._make(row))
        return out


# per dialect instance (an engine's serializers live on its dialect), gone with the engine
_STATEMENTS: WeakKeyDictionary[Dialect, dict[Hashable, DriverStatement]] = WeakKeyDictionary()


def driver_statement(session: Session, key: Hashable, build: Callable[[], Any]) -> DriverStatement:
    """The ``DriverStatement`` for ``key`` on the session's dialect, compiled on first use."""
    dialect = session.get_bind().dialect
    cache = _STATEMENTS.get(dialect)
    if cache is None:
        cache = _STATEMENTS.setdefault(dialect, {})
    stmt = cache.get(key)
    if stmt is None:
        stmt = cache[key] = DriverStatement(build(), dialect)
    return stmt
