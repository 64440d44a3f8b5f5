"""Bytes per valve-day in the database: ``python -m bench.storage [--database postgresql://...]``.

Streams a few simulated valves for an hour of 10 Hz telemetry in 60 s batches (600 samples, as
a logger sends them) through the service in-process, measures what the database grew by (raw
batches, prognosis snapshots, the valve rows, their indexes), then prunes everything into
per-minute rollups and measures again; prints both per valve-day as JSON. SQLite: the file's
used pages after a checkpoint; PostgreSQL: ``pg_total_relation_size`` of the schema's tables
(indexes and TOAST included), in a private schema dropped afterwards.
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
from datetime import timedelta

import numpy as np
from sqlalchemy import text

from bench.service import MODEL, simulated_streams
from bench.service import fresh_database

API = "/api/v1"
BATCH = 600  # samples: 60 s at 10 Hz


def database_bytes(engine) -> dict[str, int]:
    """Bytes each table takes (with its indexes) and the total, compacted first (VACUUM; on
    PostgreSQL VACUUM FULL of the schema's tables) so only live rows count."""
    if engine.dialect.name == "sqlite":
        raw = engine.raw_connection()  # the driver's own connection: no transaction around VACUUM
        try:
            raw.driver_connection.execute("VACUUM")
            raw.driver_connection.execute("PRAGMA wal_checkpoint(TRUNCATE)")
        finally:
            raw.close()
    with engine.connect().execution_options(isolation_level="AUTOCOMMIT") as conn:
        if engine.dialect.name == "sqlite":
            page = conn.exec_driver_sql("PRAGMA page_size").scalar()
            rows = conn.execute(text("SELECT name, sum(pgsize) FROM dbstat GROUP BY name")).all()
            free = conn.exec_driver_sql("PRAGMA freelist_count").scalar() * page
            tables = dict(rows)
            return {"tables": tables, "total": sum(tables.values()), "free": free}
        names = conn.execute(text("SELECT tablename FROM pg_tables WHERE schemaname = current_schema()")).scalars()
        conn.exec_driver_sql("VACUUM FULL " + ", ".join(f'"{n}"' for n in names))
        rows = conn.execute(text(
            "SELECT c.relname, pg_total_relation_size(c.oid) FROM pg_class c "
            "JOIN pg_namespace n ON n.oid = c.relnamespace WHERE n.nspname = current_schema() AND c.relkind = 'r'"
        )).all()
        tables = dict(rows)
        return {"tables": tables, "total": sum(tables.values()), "free": 0}


def measure(database_url: str, *, valves: int = 4, hours: float = 1.0) -> dict:
    from fastapi.testclient import TestClient

    from app.db.engine import Database
    from app.db.migrate import upgrade
    from app.main import create_app
    from app.models.types import utcnow
    from app.services.retention import RetentionPolicy, prune
    from app.settings import Settings
    from app.worker import run_once

    upgrade(database_url)
    db = Database.from_url(database_url)
    streams = simulated_streams(2, 600.0)  # ten minutes each, repeated later in time
    per_stream = (streams[0]["t"].size // BATCH) * BATCH
    seconds = hours * 3600.0
    with TestClient(create_app(Settings(database_url=database_url))) as c:
        c.put(f"{API}/models/bench", json=MODEL).raise_for_status()
        run_once(db)
        ids = [f"s{i}" for i in range(valves)]
        for vid in ids:
            c.put(f"{API}/valves/{vid}", json={"model_id": "bench"}).raise_for_status()
        empty = database_bytes(db.engine)
        batches = 0
        for i, vid in enumerate(ids):
            stream = streams[i % len(streams)]
            offset, start = 1_700_000_040.0, 0  # on a minute: batches end where minutes end
            while start * 0.1 < seconds:  # sample index * 0.1 s
                k = start % per_stream
                if k == 0 and start:
                    offset += 600.0  # the next ten minutes, same shape
                sl = slice(k, k + BATCH)
                body = {"batch_id": f"{vid}-{start}", "t": (stream["t"][sl] + offset).tolist(),
                        "command_ma": stream["command_ma"][sl].tolist(),
                        "position_deg": stream["position_deg"][sl].tolist()}
                c.post(f"{API}/valves/{vid}/telemetry", json=body).raise_for_status()
                batches += 1
                start += BATCH
    raw = database_bytes(db.engine)
    prune(db, policy=RetentionPolicy(days=1.0, interval_s=3600.0, max_batches=100_000),
          now=utcnow() + timedelta(days=2))
    pruned = database_bytes(db.engine)
    db.dispose()
    valve_days = valves * hours / 24.0
    samples = batches * BATCH

    def per_day(after: dict) -> int:
        return int(round((after["total"] - empty["total"]) / valve_days))

    return {"backend": database_url.split(":", 1)[0], "valves": valves, "hours": hours, "batches": batches,
            "samples": samples, "raw_bytes_per_valve_day": per_day(raw),
            "raw_bytes_per_sample": round((raw["total"] - empty["total"]) / samples, 1),
            "rolled_up_bytes_per_valve_day": per_day(pruned),
            "per_valve_day_raw": _per_table(raw, empty, valve_days),
            "per_valve_day_rolled_up": _per_table(pruned, empty, valve_days)}


def _per_table(after: dict, empty: dict, valve_days: float) -> dict[str, int]:
    """Bytes per valve-day by table (with its indexes, on SQLite listed apart)."""
    grown = {k: v - empty["tables"].get(k, 0) for k, v in sorted(after["tables"].items())}
    return {k: int(round(v / valve_days)) for k, v in grown.items() if v}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m bench.storage", description=__doc__.split("\n\n")[0])
    parser.add_argument("--database", default=None, help="postgresql://... (default: a fresh SQLite file)")
    parser.add_argument("--valves", type=int, default=4)
    parser.add_argument("--hours", type=float, default=1.0)
    args = parser.parse_args(argv)
    with tempfile.TemporaryDirectory() as tmp, fresh_database(args.database, tmp) as url:
        json.dump(measure(url, valves=args.valves, hours=args.hours), sys.stdout, indent=2)
        print()
    return 0


if __name__ == "__main__":
    np.seterr(all="ignore")
    raise SystemExit(main())
