"""Whether this API process can serve its users now (``GET /readyz``): the database answers,
its schema is at the migrations' head, the surrogate of every model version in use is ready
or being fitted, and a refit worker wrote its heartbeat recently. Each check says why it failed."""

from __future__ import annotations

from dataclasses import dataclass, field
from datetime import datetime
from typing import Any

from app.db import unavailable
from app.db.engine import Database
from app.models.types import utcnow
from app.repositories import health as health_repo
from app.repositories import worker_heartbeats as heartbeats_repo

# a surrogate in these states serves, or will serve once the worker has fitted it
FITTING_OR_READY = ("pending", "fitting", "ready")
CHECKS = ("database", "schema", "surrogates", "worker")


@dataclass
class Readiness:
    checks: dict[str, dict[str, Any]] = field(default_factory=dict)

    @property
    def failing(self) -> list[str]:
        return [name for name in CHECKS if not self.checks.get(name, {}).get("ok", False)]

    @property
    def ready(self) -> bool:
        return not self.failing

    def document(self) -> dict[str, Any]:
        doc: dict[str, Any] = {"status": "ready" if self.ready else "not ready", "checks": self.checks}
        if not self.ready:
            first = self.failing[0]
            doc["failing"] = self.failing
            doc["reason"] = f"{first}: {self.checks.get(first, {}).get('reason', 'not checked')}"
        return doc


def check(db: Database, *, head_revision: str | None, worker_max_age_s: float,
          now: datetime | None = None) -> Readiness:
    """Run every check (the later ones only when the database answered)."""
    now = now or utcnow()
    result = Readiness()
    try:
        with db.read() as session:
            health_repo.ping(session)
            result.checks["database"] = {"ok": True, "dialect": db.dialect}
            revision = health_repo.schema_revision(session)
            schema: dict[str, Any] = {"ok": revision == head_revision, "revision": revision, "head": head_revision}
            if not schema["ok"]:
                schema["reason"] = (f"the database is at revision {revision}, this version needs {head_revision}; "
                                    "run `valve-health migrate`" if revision else
                                    "the database was never migrated; run `valve-health migrate`")
            result.checks["schema"] = schema
            if not schema["ok"]:
                return result  # the tables below may not exist yet
            result.checks["surrogates"] = _surrogates(health_repo.surrogates_in_use(session))
            result.checks["worker"] = _worker(heartbeats_repo.last_seen(session), now, worker_max_age_s)
    except Exception as exc:
        if not unavailable.is_unavailable(exc):
            raise
        result.checks["database"] = {"ok": False, "dialect": db.dialect, "reason": unavailable.describe(exc)}
    return result


def _surrogates(rows: list[tuple[str, int, str | None]]) -> dict[str, Any]:
    bad = [{"model_id": m, "version": v, "status": s or "missing"} for m, v, s in rows if s not in FITTING_OR_READY]
    out: dict[str, Any] = {"ok": not bad, "models_in_use": len(rows)}
    if bad:
        out["not_ready"] = bad
        out["reason"] = "; ".join(f"model {b['model_id']!r} version {b['version']} has a {b['status']} surrogate"
                                  for b in bad[:5]) + ("" if len(bad) <= 5 else f" and {len(bad) - 5} more")
    return out


def _worker(seen: datetime | None, now: datetime, max_age_s: float) -> dict[str, Any]:
    age_s = None if seen is None else max(0.0, (now - seen).total_seconds())
    out: dict[str, Any] = {"ok": age_s is not None and age_s <= max_age_s, "last_seen_s_ago": age_s,
                           "max_age_s": max_age_s}
    if not out["ok"]:
        out["reason"] = ("no refit worker has ever written a heartbeat" if age_s is None else
                         f"no refit worker seen for {age_s:.0f} s (more than {max_age_s:g} s)")
    return out
