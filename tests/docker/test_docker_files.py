"""``docker/Dockerfile`` and ``docker/compose.yaml`` read as files (no container engine here):
every command and flag they run parses with the real ``valve-health`` parser, every
``VALVE_HEALTH_*`` variable they set is a setting, the image's build steps are the commands the
README documents, and the shape the operations guide promises holds (two stages on slim Python,
an unprivileged user, the kernels compiled in the image, PostgreSQL on a named volume, API
replicas health-checked on /healthz and /readyz, one worker, keys from an env file)."""

from __future__ import annotations

import re
import shlex
from pathlib import Path

import pytest
import yaml

from app.cli import build_parser
from app.settings import Settings

ROOT = Path(__file__).resolve().parents[2]
DOCKERFILE = ROOT / "docker" / "Dockerfile"
COMPOSE = ROOT / "docker" / "compose.yaml"
ENV_EXAMPLE = ROOT / "docker" / "valve-health.env.example"
SETTINGS = {f"VALVE_HEALTH_{name.upper()}" for name in Settings.model_fields}


def instructions() -> list[tuple[str, str]]:
    """(INSTRUCTION, arguments) of the Dockerfile, continuation lines joined, comments dropped."""
    text = re.sub(r"\\\n", " ", DOCKERFILE.read_text())
    out = []
    for line in text.splitlines():
        line = line.strip()
        if line and not line.startswith("#"):
            keyword, _, rest = line.partition(" ")
            out.append((keyword.upper(), rest.strip()))
    return out


def run_steps() -> list[str]:
    return [step.strip() for kw, rest in instructions() if kw == "RUN" for step in rest.split("&&")]


def compose() -> dict:
    return yaml.safe_load(COMPOSE.read_text())


def _parses(argv: list[str]) -> None:
    """``valve-health ARGV`` is a real command with real flags and valid values."""
    try:
        build_parser().parse_args(argv)
    except SystemExit as exc:
        pytest.fail(f"valve-health {' '.join(argv)} does not parse (exit {exc.code})")


def valve_health_commands() -> list[list[str]]:
    """Every valve-health invocation in both files (entry point + CMD, RUN steps, compose
    commands and health checks)."""
    found = []
    for kw, rest in instructions():
        if kw == "CMD":
            found.append(["valve-health", *yaml.safe_load(rest)])
    found += [shlex.split(step) for step in run_steps() if step.startswith("valve-health")]
    for service in compose()["services"].values():
        if service.get("image", "").startswith("valve-health"):
            found.append(["valve-health", *service["command"]])
        test = service.get("healthcheck", {}).get("test", [])
        if "valve-health" in test:
            found.append(test[test.index("valve-health"):])
    return found


def test_the_image_has_two_stages_on_slim_python_and_runs_unprivileged():
    steps = instructions()
    assert dict(steps)["ARG"].startswith("PYTHON_IMAGE=python:") and "slim" in dict(steps)["ARG"]
    stages = [rest for kw, rest in steps if kw == "FROM"]
    assert stages == ["${PYTHON_IMAGE} AS build", "${PYTHON_IMAGE} AS runtime"]
    assert any(kw == "COPY" and rest.startswith("--from=build /opt/venv") for kw, rest in steps)
    users = [rest for kw, rest in steps if kw == "USER"]
    assert users == ["valve-health"]
    assert "useradd --system --uid 10001" in " ".join(run_steps())
    assert [rest for kw, rest in steps if kw == "ENTRYPOINT"] == ['["valve-health"]']
    # the kernels are compiled in the runtime stage, before the user switch, so every start loads them
    runtime = steps[[i for i, (kw, _) in enumerate(steps) if kw == "FROM"][1]:]
    warm = next(i for i, (kw, rest) in enumerate(runtime) if kw == "RUN" and "valve-health warmup" in rest)
    assert warm < next(i for i, (kw, _) in enumerate(runtime) if kw == "USER")


def test_build_steps_are_the_commands_the_readme_documents():
    readme = (ROOT / "README.md").read_text()
    section = readme.split("## Deploying", 1)[1].split("\n## ", 1)[0]
    blocks = re.findall(r"```\n(.*?)```", section, re.S)
    documented = [line.strip() for line in blocks[1].splitlines() if line.strip()]
    assert run_steps() == documented
    compose_command = [line.split("#")[0].strip() for line in blocks[0].splitlines()]
    assert "docker compose -f docker/compose.yaml up -d --build" in compose_command
    assert "docs/operations.md" in section


def test_every_command_and_flag_exists_in_the_cli():
    commands = valve_health_commands()
    assert {c[1] for c in commands} >= {"serve", "worker", "migrate", "warmup", "probe"}
    for argv in commands:
        _parses(argv[1:])


def test_every_variable_is_a_setting():
    used = set(re.findall(r"VALVE_HEALTH_[A-Z0-9_]+", DOCKERFILE.read_text()))
    for service in compose()["services"].values():
        used |= {k for k in service.get("environment", {}) if k.startswith("VALVE_HEALTH_")}
    used |= {line.split("=", 1)[0] for line in ENV_EXAMPLE.read_text().splitlines() if line.startswith("VALVE_HEALTH_")}
    assert used >= {"VALVE_HEALTH_DATABASE_URL", "VALVE_HEALTH_API_KEYS", "VALVE_HEALTH_HOST", "VALVE_HEALTH_LOG_FORMAT"}
    assert used - SETTINGS == set()
    # the example's values are valid settings (keys long enough, known roles)
    example = dict(line.split("=", 1) for line in ENV_EXAMPLE.read_text().splitlines()
                   if line.startswith("VALVE_HEALTH_"))
    Settings(database_url=example["VALVE_HEALTH_DATABASE_URL"], api_keys=example["VALVE_HEALTH_API_KEYS"],
             host="0.0.0.0")


def test_compose_runs_postgres_on_a_volume_api_replicas_and_one_worker():
    doc = compose()
    services = doc["services"]
    db = services["db"]
    assert db["image"].startswith("postgres:") and "pgdata:/var/lib/postgresql/data" in db["volumes"]
    assert "pgdata" in doc["volumes"] and "pg_isready" in db["healthcheck"]["test"]
    api, worker, migrate = services["api"], services["worker"], services["migrate"]
    assert api["deploy"]["replicas"] > 1 and worker["deploy"]["replicas"] == 1
    assert api["command"][0] == "serve" and "--no-worker" in api["command"]
    assert worker["command"] == ["worker"] and migrate["command"] == ["migrate"]
    assert api["healthcheck"]["test"][-2:] == ["/healthz", "/readyz"]
    for name in ("api", "worker", "migrate"):  # keys and the database URL from the env file, never inline
        assert services[name]["env_file"] == "valve-health.env"
        assert not {"VALVE_HEALTH_API_KEYS", "VALVE_HEALTH_DATABASE_URL"} & set(services[name].get("environment", {}))
        assert services[name]["depends_on"] == (
            {"db": {"condition": "service_healthy"}} if name == "migrate"
            else {"migrate": {"condition": "service_completed_successfully"}})
    assert migrate["build"] == {"context": "..", "dockerfile": "docker/Dockerfile"}
    assert "docker/valve-health.env" in (ROOT / ".gitignore").read_text().splitlines()
