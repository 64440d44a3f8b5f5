"""``valve-health migrate``: upgrade (or downgrade) the database schema with Alembic."""

from __future__ import annotations

import argparse

from app.cli.startup_checks import check_database, load_settings


def cmd_migrate(args: argparse.Namespace) -> int:
    from app.db.migrate import downgrade, upgrade

    settings = load_settings()
    check_database(settings.database_url)
    if args.downgrade:
        downgrade(settings.database_url, args.downgrade)
    else:
        upgrade(settings.database_url, args.revision)
    return 0


def register(subparsers) -> None:
    migrate = subparsers.add_parser("migrate", help="upgrade the database schema (Alembic)")
    migrate.add_argument("--revision", default="head")
    migrate.add_argument("--downgrade", metavar="REVISION", default=None, help="downgrade to REVISION instead")
    migrate.set_defaults(func=cmd_migrate)
