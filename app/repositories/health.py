"""What the liveness and readiness probes read: a ping, the schema revision, the surrogates of
the model versions in use."""

from __future__ import annotations

from sqlalchemy import inspect, select, text
from sqlalchemy.orm import Session

from app.models import Surrogate, Valve, ValveModel


def ping(session: Session) -> None:
    session.execute(text("SELECT 1"))


def schema_revision(session: Session) -> str | None:
    """The Alembic revision the database is at (None: never migrated)."""
    if not inspect(session.connection()).has_table("alembic_version"):
        return None
    return session.execute(text("SELECT version_num FROM alembic_version")).scalar()


def surrogates_in_use(session: Session) -> list[tuple[str, int, str | None]]:
    """(model_id, current version, its surrogate's status or None) of every model that at least
    one valve uses, by model_id."""
    in_use = select(Valve.model_id).distinct().scalar_subquery()
    stmt = (select(ValveModel.model_id, ValveModel.version, Surrogate.status)
            .outerjoin(Surrogate, (Surrogate.model_id == ValveModel.model_id)
                       & (Surrogate.model_version == ValveModel.version))
            .where(ValveModel.model_id.in_(in_use))
            .order_by(ValveModel.model_id))
    return [(m, v, s) for m, v, s in session.execute(stmt)]
