"""``GET /scorecard``: how good the predictions were, from the lives that really ended."""

from __future__ import annotations

from fastapi import APIRouter

from app.api.deps import DbDep, ReadAccess
from app.schemas.scorecard import Scorecard
from app.services import scorecard as service

router = APIRouter(tags=["maintenance"])


@router.get("/scorecard", response_model=Scorecard)
def get_scorecard(_: ReadAccess, db: DbDep) -> dict:
    return service.scorecard(db)
