"""``GET /healthz``: open liveness and database check."""

from __future__ import annotations

from fastapi import APIRouter
from fastapi.concurrency import run_in_threadpool

from app.api.deps import DbDep
from app.repositories import health as health_repo

router = APIRouter()


@router.get("/healthz", tags=["health"])
async def healthz(db: DbDep) -> dict[str, str]:
    def ping() -> None:
        with db.read() as session:
            health_repo.ping(session)

    await run_in_threadpool(ping)
    return {"status": "ok", "database": db.dialect}
