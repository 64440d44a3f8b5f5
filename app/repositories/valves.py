"""Valves: registration, row locks for ingestion, fleet listing and the maintenance query."""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from datetime import datetime
from typing import Any

from prognostics.quantile_interpolation import interpolation_weight
from sqlalchemy import ColumnElement, Row, and_, bindparam, case, func, select, update
from sqlalchemy.orm import Session

from app.db.driver_statement import driver_statement
from app.models import Valve
from app.models.types import utcnow

SORT_COLUMNS = {
    "valve_id": Valve.valve_id,
    "rul": Valve.rul_p50_s,
    "rul_p10": Valve.rul_p10_s,
    "usage_time_s": Valve.usage_time_s,
    "site": Valve.site,
    "ne107": Valve.ne107_rank,  # at the time of the query: ne107_rank_expression
}


def get(session: Session, valve_id: str) -> Valve | None:
    return session.get(Valve, valve_id)


def latest_prognosis(session: Session, valve_id: str) -> Row | None:
    """The valve's latest prognosis with its stored NE 107 status and receive times (``prognosis``,
    ``ne107``, ``received_at``, ``ne107_stale_at``), None when it is not registered: on the
    driver's cursor, for the endpoint schedulers and dashboards poll (the entity would also
    parse the filter state)."""

    def build():
        v = Valve.__table__.c
        return select(v.prognosis, v.ne107, v.received_at, v.ne107_stale_at).where(v.valve_id == bindparam("valve_id"))

    rows = driver_statement(session, "valves.latest_prognosis", build).fetch_all(session, {"valve_id": valve_id})
    return rows[0] if rows else None


def lives_with_estimate(session: Session, model_id: str) -> list[tuple[str, int]]:
    """(valve_id, life) of the model's valves whose current life has an estimate, in id order."""
    return [(r.valve_id, r.life) for r in session.execute(
        select(Valve.valve_id, Valve.life).where(Valve.model_id == model_id, Valve.samples > 0)
        .order_by(Valve.valve_id))]


def ids_after(session: Session, after: str | None, *, limit: int) -> list[str]:
    """The next ``limit`` valve ids after ``after`` (all from the start when None), in id order."""
    stmt = select(Valve.valve_id).order_by(Valve.valve_id).limit(limit)
    if after is not None:
        stmt = stmt.where(Valve.valve_id > after)
    return list(session.scalars(stmt))


def lock(session: Session, valve_ids: Iterable[str]) -> dict[str, Valve]:
    """Load and row-lock valves (in id order, so concurrent requests cannot deadlock)."""
    ids = sorted(set(valve_ids))
    rows = session.scalars(
        select(Valve).where(Valve.valve_id.in_(ids)).order_by(Valve.valve_id).with_for_update()
    )
    return {row.valve_id: row for row in rows}


def lock_states(session: Session, valve_ids: Iterable[str]) -> dict[str, Any]:
    """Row-lock valves (in id order) and read what ingestion needs, as plain rows (no ORM
    entities, on the driver's cursor: this runs for every telemetry request)."""
    ids = sorted(set(valve_ids))
    if not ids:
        return {}

    def build():
        v = Valve.__table__.c
        return (select(v.valve_id, v.model_id, v.site, v.last_t, v.estimate, v.prognosis, v.batches, v.life,
                       v.usage_rate, v.travel, v.alarm_conditions)
                .where(v.valve_id.in_([bindparam(f"id_{i}") for i in range(len(ids))]))
                .order_by(v.valve_id).with_for_update())

    stmt = driver_statement(session, ("valves.lock_states", len(ids)), build)
    rows = stmt.fetch_all(session, {f"id_{i}": vid for i, vid in enumerate(ids)})
    return {row.valve_id: row for row in rows}


def save_states(session: Session, rows: list[dict[str, Any]]) -> None:
    """Write each valve's new filter state and prognosis summary: one executemany UPDATE
    (rows hold ``valve_id`` and the columns to set, the same columns in every row)."""
    if not rows:
        return
    columns = tuple(c for c in rows[0] if c != "valve_id")

    def build():
        table = Valve.__table__
        return (update(table).where(table.c.valve_id == bindparam("key_valve_id"))
                .values({c: bindparam(c) for c in columns}))

    stmt = driver_statement(session, ("valves.save_states", columns), build)
    stmt.execute_many(session, [{**r, "key_valve_id": r["valve_id"]} for r in rows])


def add(session: Session, *, valve_id: str, model_id: str, label: str | None, site: str | None) -> Valve:
    now = utcnow()
    row = Valve(valve_id=valve_id, model_id=model_id, label=label, site=site, samples=0,
                batches=0, usage_time_s=0.0, life=1, created_at=now, updated_at=now)
    session.add(row)
    session.flush()
    return row


# what listings show: every column but the filter state and the full prognosis (two JSON
# documents per row that a page of 100 would parse for nothing)
LISTING_COLUMNS = tuple(c for c in Valve.__table__.c if c.name not in ("estimate", "prognosis", "usage_rate"))


STATE_COLUMNS = ("estimate", "last_t", "prognosis", "model_version", "rul_mean_s", "rul_p05_s",
                 "rul_p10_s", "rul_p50_s", "rul_p95_s", "status", "converged", "ne107", "ne107_rank",
                 "received_at", "ne107_stale_at", "travel", "alarm_conditions")


def clear_state(valve: Valve) -> None:
    """Back to a newly registered valve: no filter estimate, no samples, no prognosis."""
    for column in STATE_COLUMNS:
        setattr(valve, column, None)
    valve.samples, valve.batches, valve.usage_time_s = 0, 0, 0.0
    valve.updated_at = utcnow()


def ne107_rank_expression(now: datetime, stale_rank: int) -> Any:
    """A valve's NE 107 rank at ``now`` in SQL: the stored one, raised to ``stale_rank``
    (check_function) once its telemetry is stale; no status stored (no data) is ``stale_rank``."""
    stored = func.coalesce(Valve.ne107_rank, stale_rank)
    return case((and_(Valve.ne107_stale_at.is_not(None), Valve.ne107_stale_at <= now,
                      stored > stale_rank), stale_rank), else_=stored)


def list_page(session: Session, *, site: str | None, sort: str, limit: int, offset: int,
              with_prognosis: bool = False, ne107_ranks: Sequence[int] | None = None,
              now: datetime | None = None, stale_rank: int = 1) -> tuple[list[Row], int]:
    """A page of listing rows (``LISTING_COLUMNS``, plus the full ``prognosis`` if asked) in
    ``sort`` order, and the total count; ``ne107_ranks`` keeps valves whose NE 107 rank at
    ``now`` (``ne107_rank_expression``) is one of them, and ``ne107`` sorts by it, most severe
    first."""
    columns = (*LISTING_COLUMNS, Valve.__table__.c.prognosis) if with_prognosis else LISTING_COLUMNS
    descending = sort.startswith("-")
    if sort.lstrip("-") != "ne107" and ne107_ranks is None:  # the time plays no part: compiled once
        return _plain_page(session, columns, site=site, key=sort.lstrip("-"), descending=descending,
                           limit=limit, offset=offset)
    now = now or utcnow()
    column = ne107_rank_expression(now, stale_rank) if sort.lstrip("-") == "ne107" else SORT_COLUMNS[sort.lstrip("-")]
    where: list[ColumnElement[bool]] = []
    if site is not None:
        where.append(Valve.site == site)
    if ne107_ranks is not None:
        where.append(ne107_rank_expression(now, stale_rank).in_(sorted(set(ne107_ranks))))
    # ties broken by id in the same direction, so that one index serves both directions
    if descending:
        order = (column.desc().nulls_last(), Valve.valve_id.desc())
    else:
        order = (column.asc().nulls_last(), Valve.valve_id.asc())
    rows = session.execute(select(*columns).where(*where).order_by(*order).limit(limit).offset(offset)).all()
    total = session.scalar(select(func.count()).select_from(Valve).where(*where))
    return list(rows), int(total or 0)


def _plain_page(session: Session, columns: tuple, *, site: str | None, key: str, descending: bool,
                limit: int, offset: int) -> tuple[list[Any], int]:
    """``list_page`` sorted by a stored column, with no NE 107 filter: the page and the count on
    the driver's cursor (the fleet page's most frequent form), the same statements as there."""

    def page():
        column = SORT_COLUMNS[key]
        order = ((column.desc().nulls_last(), Valve.valve_id.desc()) if descending
                 else (column.asc().nulls_last(), Valve.valve_id.asc()))
        where = [Valve.site == bindparam("site")] if site is not None else []
        return (select(*columns).where(*where).order_by(*order)
                .limit(bindparam("limit")).offset(bindparam("offset")))  # untyped: no int4 cast on PostgreSQL

    def count():
        where = [Valve.site == bindparam("site")] if site is not None else []
        return select(func.count().label("total")).select_from(Valve).where(*where)

    values = {"site": site, "limit": limit, "offset": offset} if site is not None else {"limit": limit, "offset": offset}
    shape = (key, descending, site is not None, len(columns))
    rows = driver_statement(session, ("valves.page", *shape), page).fetch_all(session, values)
    (total,), = driver_statement(session, ("valves.count", site is not None), count).fetch_all(
        session, {"site": site} if site is not None else {})
    return rows, int(total or 0)


def rul_quantile_expression(quantile: float) -> Any:
    """The RUL ``quantile`` as a SQL expression over the summary columns: the stored p10 for
    0.1 (exact, from the draws), else interpolated between the neighbouring stored quantiles."""
    if quantile == 0.1:
        return Valve.rul_p10_s
    columns = {"p05": Valve.rul_p05_s, "p50": Valve.rul_p50_s, "p95": Valve.rul_p95_s}
    lo_key, hi_key, w = interpolation_weight(quantile)
    lo, hi = columns[lo_key], columns[hi_key]
    if w == 0.0:
        return lo
    if w == 1.0:
        return hi
    return lo + (hi - lo) * w


def due(session: Session, *, horizon_s: float | None, quantile: float, site: str | None,
        limit: int, horizon_calendar_s: float | None = None) -> list[tuple[Row, float]]:
    """Listing rows of the valves whose RUL ``quantile`` (interpolated from the summary
    columns) is <= horizon_s of usage and/or, at the valve's high usage rate, within
    ``horizon_calendar_s`` of calendar time, with that quantile."""
    expression = rul_quantile_expression(quantile)
    where: list[ColumnElement[bool]] = []
    if horizon_s is not None:
        # every quantile >= 0.05 is >= p05: a cheap, index-friendly necessary condition
        where += [expression <= horizon_s, Valve.rul_p05_s <= horizon_s]
    if horizon_calendar_s is not None:
        where += [Valve.usage_rate_high.is_not(None), expression <= horizon_calendar_s * Valve.usage_rate_high]
    if site is not None:
        where.append(Valve.site == site)
    rows = session.execute(
        select(*LISTING_COLUMNS, expression.label("q")).where(*where).order_by(expression, Valve.valve_id)
        .limit(limit)
    )
    return [(row, float(row.q)) for row in rows]
