"""Valve models and their surrogates."""

from __future__ import annotations

from collections.abc import Iterable
from typing import Any

from sqlalchemy import func, select, update
from sqlalchemy.orm import Session

from app.models import Surrogate, ValveModel
from app.models.types import utcnow


def get(session: Session, model_id: str, *, for_update: bool = False) -> ValveModel | None:
    stmt = select(ValveModel).where(ValveModel.model_id == model_id)
    if for_update:
        stmt = stmt.with_for_update()
    return session.scalars(stmt).one_or_none()


def get_many(session: Session, model_ids: Iterable[str]) -> dict[str, ValveModel]:
    ids = sorted(set(model_ids))
    if not ids:
        return {}
    rows = session.scalars(select(ValveModel).where(ValveModel.model_id.in_(ids)))
    return {row.model_id: row for row in rows}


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
    """Per model, the ready surrogate of the highest version (what prognoses use now)."""
    ids = sorted(set(model_ids))
    if not ids:
        return {}
    latest = (
        select(Surrogate.model_id, func.max(Surrogate.model_version).label("v"))
        .where(Surrogate.model_id.in_(ids), Surrogate.status == "ready")
        .group_by(Surrogate.model_id)
        .subquery()
    )
    rows = session.scalars(
        select(Surrogate).join(
            latest, (Surrogate.model_id == latest.c.model_id) & (Surrogate.model_version == latest.c.v)
        )
    )
    return {row.model_id: row for row in rows}


def serving_surrogate_keys(session: Session, model_ids: Iterable[str]) -> dict[str, tuple[int, int]]:
    """Per model, (surrogate id, model version) of the ready surrogate of the highest version;
    the light form of ``serving_surrogates`` for the ingestion path (fits are cached by id)."""
    ids = sorted(set(model_ids))
    if not ids:
        return {}
    rows = session.execute(
        select(Surrogate.model_id, Surrogate.id, Surrogate.model_version)
        .where(Surrogate.model_id.in_(ids), Surrogate.status == "ready")
    )
    best: dict[str, tuple[int, int]] = {}
    for model_id, sid, version in rows:
        if model_id not in best or version > best[model_id][1]:
            best[model_id] = (sid, version)
    return best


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
