"""Misconfiguration, as a user meets it: ``valve-health`` in a subprocess prints one line naming
the setting and the problem, exits with status 2, shows no traceback and changes nothing."""

from __future__ import annotations

import fcntl
import os
import socket
import subprocess
import sys
from pathlib import Path

import pytest

from app.cli.startup_checks import unknown_variables

ROOT = Path(__file__).resolve().parents[3]


def _run(args: list[str], env: dict[str, str], cwd: Path, timeout: float = 60) -> subprocess.CompletedProcess:
    clean = {k: v for k, v in os.environ.items() if not k.startswith("VALVE_HEALTH_")}
    return subprocess.run([sys.executable, "-m", "app.cli", *args], env={**clean, "PYTHONPATH": str(ROOT), **env},
                          cwd=cwd, capture_output=True, text=True, timeout=timeout)


def _one_line(result: subprocess.CompletedProcess) -> str:
    assert result.returncode == 2, (result.returncode, result.stderr)
    assert "Traceback" not in result.stderr
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1, result.stderr
    return lines[0]


@pytest.fixture
def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.mark.parametrize(("args", "env", "line"), [
    (["serve"], {"VALVE_HEALTH_PORT": "74251"},
     "valve-health serve: VALVE_HEALTH_PORT was '74251': Input should be less than or equal to 65535"),
    (["serve"], {"VALVE_HEALTH_PORT": "eighty"},
     "valve-health serve: VALVE_HEALTH_PORT was 'eighty': Input should be a valid integer, unable to parse "
     "string as an integer"),
    (["serve", "--port", "74251"], {}, "valve-health serve: argument --port: must be 1-65535, was 74251"),
    (["serve", "--port", "0"], {}, "valve-health serve: argument --port: must be 1-65535, was 0"),
    (["demo", "--port", "70000"], {}, "valve-health demo: argument --port: must be 1-65535, was 70000"),
    (["serve"], {"VALVE_HEALTH_API_KEYS": "secret"},
     "valve-health serve: VALVE_HEALTH_API_KEYS: API key entry 0 must look like 'key:role' or 'key:role:name' (it has no role)"),
    (["serve"], {"VALVE_HEALTH_INGEST_THREADS": "0"},
     "valve-health serve: VALVE_HEALTH_INGEST_THREADS was '0': Input should be greater than or equal to 1"),
    (["serve", "--host", "0.0.0.0"], {},
     "valve-health serve: refusing to serve on non-loopback host '0.0.0.0' without API keys: set "
     "VALVE_HEALTH_API_KEYS='key:admin,key2:read,...' or bind to 127.0.0.1"),
    (["migrate"], {"VALVE_HEALTH_DATABASE_URL": "not a url"},
     "valve-health migrate: VALVE_HEALTH_DATABASE_URL was 'not a url': not a database URL (e.g. "
     "sqlite:///./valve_health.db or postgresql://user@host/db)"),
    (["migrate"], {"VALVE_HEALTH_DATABASE_URL": "mysql://root:pw@localhost/vh"},
     "valve-health migrate: VALVE_HEALTH_DATABASE_URL was 'mysql://root:***@localhost/vh': backend 'mysql' "
     "is not supported (sqlite or postgresql)"),
    (["worker"], {"VALVE_HEALTH_DATABASE_URL": "sqlite:////no/such/folder/vh.db"},
     "valve-health worker: VALVE_HEALTH_DATABASE_URL was 'sqlite:////no/such/folder/vh.db': folder "
     "/no/such/folder does not exist"),
])
def test_misconfiguration_is_one_line_and_status_2(tmp_path, args, env, line):
    assert _one_line(_run(args, env, tmp_path)) == line
    assert list(tmp_path.iterdir()) == []  # no database file was created


def test_invalid_log_level_names_the_choices(tmp_path):
    line = _one_line(_run(["serve", "--log-level", "loud"], {}, tmp_path))
    assert line.startswith("valve-health serve: argument --log-level: invalid choice: 'loud' (choose from ")
    assert "debug" in line and "warning" in line


def test_unreachable_database_is_one_line(tmp_path, free_port):
    url = f"postgresql://vh:secret-pw@127.0.0.1:{free_port}/vh"
    line = _one_line(_run(["migrate"], {"VALVE_HEALTH_DATABASE_URL": url}, tmp_path))
    assert line.startswith(f"valve-health migrate: cannot reach the database at "
                           f"postgresql+psycopg://vh:***@127.0.0.1:{free_port}/vh: ")
    assert "secret-pw" not in line


def test_busy_port_is_refused_before_migrations(tmp_path, free_port):
    database = tmp_path / "vh.db"
    with socket.socket() as busy:
        busy.bind(("127.0.0.1", free_port))
        busy.listen(1)
        result = _run(["serve", "--port", str(free_port)], {"VALVE_HEALTH_DATABASE_URL": f"sqlite:///{database}"},
                      tmp_path)
    assert _one_line(result) == f"valve-health serve: cannot listen on 127.0.0.1:{free_port}: the port is in use"
    assert not database.exists()


def test_unknown_setting_is_reported_at_start(tmp_path):
    database = tmp_path / "vh.db"
    result = _run(["migrate"], {"VALVE_HEALTH_DATABASE_URL": f"sqlite:///{database}", "VALVE_HEALTH_PROT": "8001",
                                "VALVE_HEALTH_API_KEY": "k:admin"}, tmp_path)
    assert result.returncode == 0, result.stderr
    assert result.stderr.splitlines()[0] == ("valve-health migrate: ignoring unknown settings VALVE_HEALTH_API_KEY, "
                                             "VALVE_HEALTH_PROT (see docs/api.md, Settings)")
    assert database.exists()


def test_known_settings_are_not_reported():
    env = {"VALVE_HEALTH_PORT": "1", "VALVE_HEALTH_DATABASE_URL": "x", "valve_health_api_keys": "",
           "VALVE_HEALTH_TEST_POSTGRES_URL": "x", "OTHER": "1"}
    assert unknown_variables(env) == []
    assert unknown_variables({"VALVE_HEALTH_NOPE": "1"}) == ["VALVE_HEALTH_NOPE"]


def test_second_demo_on_the_same_database_deletes_nothing(tmp_path, free_port):
    database = tmp_path / "demo.db"
    database.write_bytes(b"the running demo's data")
    with open(f"{database}.lock", "a+") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX | fcntl.LOCK_NB)  # as a running demo holds it
        result = _run(["demo", "--database", str(database), "--port", str(free_port)], {}, tmp_path)
    assert _one_line(result) == (f"valve-health demo: another demo is running on {database}; stop it or pass "
                                 "--database")
    assert database.read_bytes() == b"the running demo's data"


def test_demo_on_a_busy_port_deletes_nothing(tmp_path, free_port):
    database = tmp_path / "demo.db"
    database.write_bytes(b"kept")
    with socket.socket() as busy:
        busy.bind(("127.0.0.1", free_port))
        busy.listen(1)
        result = _run(["demo", "--database", str(database)], {"VALVE_HEALTH_PORT": str(free_port)}, tmp_path)
    assert _one_line(result) == f"valve-health demo: cannot listen on 127.0.0.1:{free_port}: the port is in use"
    assert database.read_bytes() == b"kept"
