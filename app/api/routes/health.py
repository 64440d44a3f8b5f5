"""``GET /healthz``: open liveness and database check."""

from __future__ import annotations

from fastapi import APIRouter
from fastapi.concurrency import run_in_threadpool
from sqlalchemy import text

from app.api.deps import DbDep

router = APIRouter()


@router.get("/healthz", tags=["health"])
async def healthz(db: DbDep) -> dict[str, str]:
    def ping() -> None:
        with db.read() as session:
            session.execute(text("SELECT 1"))

    await run_in_threadpool(ping)
    return {"status": "ok", "database": db.dialect}
