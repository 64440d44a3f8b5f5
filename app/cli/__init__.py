"""The ``valve-health`` command line: one module per subcommand (serve, worker, migrate, prune, demo,
evaluate), each with a ``register(subparsers)``."""

from __future__ import annotations

import argparse
import logging

from app.cli import demo, evaluate, migrate, prune, serve, worker


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="valve-health", description="Prognostics service for rotary valve actuators.")
    sub = parser.add_subparsers(dest="command", required=True)
    for command in (serve, worker, migrate, prune, demo, evaluate):
        command.register(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(levelname)s %(name)s: %(message)s")
    logging.getLogger("alembic").setLevel(logging.WARNING)  # its per-plugin start-up lines bury the URL
    logging.getLogger("httpx").setLevel(logging.WARNING)  # the demo client logs every request
    args = build_parser().parse_args(argv)
    return int(args.func(args) or 0)
