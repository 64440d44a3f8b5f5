"""``valve-health prune``: replace raw telemetry past its retention period by per-minute rollups."""

from __future__ import annotations

import argparse
import json
import sys

from app.cli.startup_checks import check_database, load_settings


def cmd_prune(args: argparse.Namespace) -> int:
    from app.db.engine import Database
    from app.services.retention import RetentionPolicy, prune

    settings = load_settings()
    days = args.days if args.days is not None else settings.raw_retention_days
    if days is None:
        print("valve-health prune: no retention period: set VALVE_HEALTH_RAW_RETENTION_DAYS or pass --days",
              file=sys.stderr)
        return 2
    policy = RetentionPolicy(days=days, max_batches=args.max_batches or settings.prune_max_batches,
                             interval_s=settings.prune_interval_s)
    check_database(settings.database_url)
    db = Database.from_url(settings.database_url, sqlite_busy_timeout_ms=settings.sqlite_busy_timeout_ms)
    try:
        report = prune(db, policy=policy)
    finally:
        db.dispose()
    print(json.dumps(report.as_dict()))
    return 0


def _positive(kind):
    def parse(text: str):
        value = kind(text)
        if not value > 0:
            raise argparse.ArgumentTypeError(f"must be positive, was {text}")
        return value
    return parse


def register(subparsers) -> None:
    parser = subparsers.add_parser(
        "prune", help="replace raw telemetry older than the retention period by per-minute rollups")
    parser.add_argument("--days", type=_positive(float), default=None,
                        help="keep raw batches received within this many days (default VALVE_HEALTH_RAW_RETENTION_DAYS)")
    parser.add_argument("--max-batches", type=_positive(int), default=None,
                        help="raw batches deleted per transaction (default VALVE_HEALTH_PRUNE_MAX_BATCHES)")
    parser.set_defaults(func=cmd_prune)
