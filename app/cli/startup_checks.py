"""What the commands check before they touch anything: the settings, the database URL and
whether the database answers, the listening port; each problem is one ``ConfigurationError``
line that ``valve-health`` prints before exiting with status 2."""

from __future__ import annotations

import os
import socket
from collections.abc import Mapping
from pathlib import Path

from pydantic import ValidationError

from app.settings import Settings, UnsafeSettingsError

ENV_PREFIX = "VALVE_HEALTH_"
# read by the test suite, not by the service
NOT_SETTINGS = frozenset({"VALVE_HEALTH_TEST_POSTGRES_URL"})
BACKENDS = ("sqlite", "postgresql")


# settings whose values are secrets: never echoed in an error
SECRET_FIELDS = frozenset({"api_keys"})


class ConfigurationError(Exception):
    """A setting or the environment stops a command from starting; the message is one line."""


def _validation_line(exc: ValidationError, overrides: Mapping[str, object]) -> str:
    """The first error as ``VALVE_HEALTH_NAME (or --name) was 'value': problem``."""
    error = exc.errors()[0]
    field = str(error["loc"][0]) if error["loc"] else ""
    if field in overrides:
        name = f"--{field.replace('_', '-')}"
        value = overrides[field]
    else:
        name = f"{ENV_PREFIX}{field.upper()}" if field else "settings"
        value = os.environ.get(name, error.get("input"))
    message = error["msg"].removeprefix("Value error, ")
    if field in SECRET_FIELDS:  # the message names the entry; the keys themselves are never printed
        return f"{name}: {message}"
    return f"{name} was {value!r}: {message}"


def load_settings(**overrides: object) -> Settings:
    """The settings from the environment with the non-None ``overrides`` (command-line options)
    applied, validated; a bad value is a ConfigurationError naming the variable or option."""
    given = {k: v for k, v in overrides.items() if v is not None}
    try:
        return Settings(**given)
    except ValidationError as exc:
        raise ConfigurationError(_validation_line(exc, given)) from None
    except UnsafeSettingsError as exc:
        raise ConfigurationError(str(exc)) from None


def unknown_variables(environ: Mapping[str, str]) -> list[str]:
    """``VALVE_HEALTH_*`` names the settings do not know (a typo is otherwise silently ignored)."""
    known = {f"{ENV_PREFIX}{name.upper()}" for name in Settings.model_fields}
    return sorted(k for k in environ if k.upper().startswith(ENV_PREFIX) and k.upper() not in known
                  and k.upper() not in NOT_SETTINGS)


def unknown_variables_line(environ: Mapping[str, str]) -> str | None:
    names = unknown_variables(environ)
    if not names:
        return None
    return (f"ignoring unknown setting{'s' if len(names) > 1 else ''} {', '.join(names)} "
            "(see docs/api.md, Settings)")


def _safe_url(url) -> str:
    return url.render_as_string(hide_password=True)


def safe_url(database_url: str) -> str:
    """The database URL without its password, for a log line."""
    from sqlalchemy.engine import URL, make_url

    try:
        url = make_url(database_url)
        bare = URL.create(url.drivername, username=url.username, host=url.host, port=url.port,
                          database=url.database, query=url.query)
        return bare.render_as_string(hide_password=False)
    except Exception:  # not a URL: check_database says so; never echo it
        return "(unparseable URL)"


def check_database(database_url: str, *, connect: bool = True, connect_timeout_s: float = 5.0) -> None:
    """The URL parses, names a supported backend, a SQLite file's folder exists, and (with
    ``connect``) the database answers."""
    from sqlalchemy import text
    from sqlalchemy.engine import make_url
    from sqlalchemy.exc import ArgumentError, DBAPIError, NoSuchModuleError

    from app.db.engine import make_engine, normalize_url

    name = f"{ENV_PREFIX}DATABASE_URL"
    try:
        url = make_url(normalize_url(database_url))
    except (ArgumentError, ValueError):
        raise ConfigurationError(f"{name} was {database_url!r}: not a database URL (e.g. "
                                 "sqlite:///./valve_health.db or postgresql://user@host/db)") from None
    backend = url.get_backend_name()
    if backend not in BACKENDS:
        raise ConfigurationError(f"{name} was {_safe_url(url)!r}: backend {backend!r} is not supported "
                                 "(sqlite or postgresql)")
    if backend == "sqlite":
        if not url.database or url.database == ":memory:":
            raise ConfigurationError(f"{name} was {_safe_url(url)!r}: give a file (an in-memory database "
                                     "is not shared between the service's connections)")
        folder = Path(url.database).expanduser().resolve().parent
        if not folder.is_dir():
            raise ConfigurationError(f"{name} was {_safe_url(url)!r}: folder {folder} does not exist")
    if not connect:
        return
    try:
        engine = make_engine(database_url, connect_timeout_s=connect_timeout_s)
    except NoSuchModuleError as exc:
        raise ConfigurationError(f"{name} was {_safe_url(url)!r}: {exc}") from None
    try:
        with engine.connect() as conn:
            conn.execute(text("SELECT 1"))
    except DBAPIError as exc:
        reason = str(exc.orig).strip().splitlines()[0] if exc.orig is not None else str(exc)
        raise ConfigurationError(f"cannot reach the database at {_safe_url(url)}: {reason}") from None
    finally:
        engine.dispose()


def bind_port(host: str, port: int) -> socket.socket:
    """A socket bound to (host, port) now, so a busy port fails before any migration and nothing
    else takes it before the server starts; uvicorn listens and serves on it. It does not listen
    yet: until the server is ready, connections are refused rather than left hanging."""
    try:
        info = socket.getaddrinfo(host, port, type=socket.SOCK_STREAM, flags=socket.AI_PASSIVE)[0]
    except socket.gaierror as exc:
        raise ConfigurationError(f"cannot listen on {host}:{port}: {exc.strerror}") from None
    sock = socket.socket(info[0], socket.SOCK_STREAM)
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
    try:
        sock.bind(info[4])
    except OSError as exc:
        sock.close()
        reason = "the port is in use" if exc.errno in (98, 48) else exc.strerror
        raise ConfigurationError(f"cannot listen on {host}:{port}: {reason}") from None
    sock.set_inheritable(True)
    return sock


def bounded_integer(low: int, high: int | None = None):
    """An argparse type: an integer ``low``-``high``, or at least ``low`` without ``high`` (the
    message names the range and the value)."""
    import argparse

    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            kind = "a whole number" if high is None else f"an integer {low}-{high}"
            raise argparse.ArgumentTypeError(f"must be {kind}, was {text!r}") from None
        if high is None and value < low:
            raise argparse.ArgumentTypeError(f"must be at least {low}, was {value}")
        if high is not None and not low <= value <= high:
            raise argparse.ArgumentTypeError(f"must be {low}-{high}, was {value}")
        return value

    return parse


# argparse type of ``--port``: an integer 1-65535 (a larger one would wrap to another port)
port_number = bounded_integer(1, 65535)
