"""The ``valve-health`` command line: one module per subcommand (serve, worker, migrate, prune, replay,
demo, evaluate, warmup, probe), each with a ``register(subparsers)``. A misconfiguration is one line on stderr and
exit status 2, never a traceback."""

from __future__ import annotations

import argparse
import logging
import os
import sys

from pydantic import ValidationError

from app.cli import demo, evaluate, migrate, probe, prune, replay, serve, warmup, worker
from app.cli.startup_checks import ConfigurationError, unknown_variables_line


class OneLineParser(argparse.ArgumentParser):
    """Usage errors as one line (``valve-health serve: --port: must be 1-65535, was 74251``)."""

    def error(self, message: str):
        self.exit(2, f"{self.prog}: {message}\n")


def build_parser() -> argparse.ArgumentParser:
    parser = OneLineParser(prog="valve-health", description="Prognostics service for rotary valve actuators.")
    sub = parser.add_subparsers(dest="command", required=True)
    for command in (serve, worker, migrate, prune, replay, demo, evaluate, warmup, probe):
        command.register(sub)
    return parser


def configure_logging() -> None:
    """The commands' text log lines (``VALVE_HEALTH_LOG_FORMAT=json`` replaces the handler)."""
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(levelname)s %(name)s: %(message)s")
    logging.getLogger("alembic").setLevel(logging.WARNING)  # its per-plugin start-up lines bury the URL
    logging.getLogger("httpx").setLevel(logging.WARNING)  # the demo client logs every request


def main(argv: list[str] | None = None) -> int:
    configure_logging()
    args = build_parser().parse_args(argv)
    unknown = unknown_variables_line(os.environ)
    if unknown:
        print(f"valve-health {args.command}: {unknown}", file=sys.stderr)
    try:
        return int(args.func(args) or 0)
    except ConfigurationError as exc:
        print(f"valve-health {args.command}: {exc}", file=sys.stderr)
        return 2
    except ValidationError as exc:  # a bad VALVE_HEALTH_* variable: one line, never its value
        error = exc.errors()[0]
        name = "VALVE_HEALTH_" + "_".join(str(part) for part in error["loc"]).upper()
        message = error["msg"].removeprefix("Value error, ")
        print(f"valve-health {args.command}: {name}: {message}", file=sys.stderr)
        return 2
