"""Valve models and their surrogates."""

from __future__ import annotations

from collections.abc import Iterable
from typing import Any

from sqlalchemy import bindparam, select, update
from sqlalchemy.orm import Session

from app.db.driver_statement import driver_statement
from app.models import Surrogate, ValveModel
from app.models.types import utcnow


def get(session: Session, model_id: str, *, for_update: bool = False) -> ValveModel | None:
    stmt = select(ValveModel).where(ValveModel.model_id == model_id)
    if for_update:
        stmt = stmt.with_for_update()
    return session.scalars(stmt).one_or_none()


def add(session: Session, *, model_id: str, params: dict[str, Any], tuning: dict[str, Any]) -> ValveModel:
    now = utcnow()
    row = ValveModel(model_id=model_id, version=1, params=params, tuning=tuning,
                     created_at=now, updated_at=now)
    session.add(row)
    session.flush()
    return row


def add_surrogate(session: Session, *, model_id: str, model_version: int, status: str = "pending",
                  **fields: Any) -> Surrogate:
    now = utcnow()
    row = Surrogate(model_id=model_id, model_version=model_version, status=status,
                    created_at=now, updated_at=now, **fields)
    session.add(row)
    session.flush()
    return row


def get_surrogate(session: Session, model_id: str, model_version: int) -> Surrogate | None:
    return session.scalars(
        select(Surrogate).where(Surrogate.model_id == model_id,
                                Surrogate.model_version == model_version)
    ).one_or_none()


def serving_surrogates(session: Session, model_ids: Iterable[str]) -> dict[str, Surrogate]:
    """Per model, the ready surrogate of the highest version (what prognoses use now); the
    rule lives in ``physics_with_serving``."""
    _, serving = physics_with_serving(session, model_ids)
    return {mid: session.get(Surrogate, sid) for mid, (sid, _) in serving.items()}


def physics_with_serving(session: Session, model_ids: Iterable[str]) -> tuple[dict[str, Any], dict[str, tuple[int, int]]]:
    """Models (rows with model_id, version, params, tuning) and, per model, (id, version) of its
    serving surrogate (the ready one of the highest version): one query for ingestion."""
    ids = sorted(set(model_ids))
    if not ids:
        return {}, {}

    def build():
        m, s = ValveModel.__table__.c, Surrogate.__table__.c
        return (select(m.model_id, m.version, m.params, m.tuning, m.status_rules, s.id.label("surrogate_id"),
                       s.model_version.label("surrogate_version"))
                .select_from(ValveModel.__table__.outerjoin(
                    Surrogate.__table__, (s.model_id == m.model_id) & (s.status == bindparam("ready"))))
                .where(m.model_id.in_([bindparam(f"id_{i}") for i in range(len(ids))])))

    stmt = driver_statement(session, ("valve_models.physics_with_serving", len(ids)), build)
    rows = stmt.fetch_all(session, {"ready": "ready", **{f"id_{i}": mid for i, mid in enumerate(ids)}})
    models: dict[str, Any] = {}
    serving: dict[str, tuple[int, int]] = {}
    for row in rows:
        models[row.model_id] = row
        if row.surrogate_id is not None and (
                row.model_id not in serving or row.surrogate_version > serving[row.model_id][1]):
            serving[row.model_id] = (row.surrogate_id, row.surrogate_version)
    return models, serving


def surrogate_fit(session: Session, surrogate_id: int) -> dict[str, Any] | None:
    return session.scalar(select(Surrogate.fit).where(Surrogate.id == surrogate_id))


def set_surrogate_status(session: Session, surrogate_id: int, status: str, **fields: Any) -> None:
    session.execute(
        update(Surrogate).where(Surrogate.id == surrogate_id)
        .values(status=status, updated_at=utcnow(), **fields)
    )


def fail_unfinished_surrogates(session: Session, model_id: str, *, below_version: int, message: str) -> None:
    """Older versions still pending when a newer one is queued will never be fitted."""
    session.execute(
        update(Surrogate)
        .where(Surrogate.model_id == model_id, Surrogate.model_version < below_version,
               Surrogate.status == "pending")
        .values(status="failed", message=message, updated_at=utcnow())
    )
