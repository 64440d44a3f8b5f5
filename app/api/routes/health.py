"""``GET /healthz`` (open liveness and database check) and ``GET /readyz`` (readiness: database,
schema, surrogates in use, refit worker; 503 with the failing check's reason)."""

from __future__ import annotations

from fastapi import APIRouter, Request
from fastapi.concurrency import run_in_threadpool
from fastapi.responses import JSONResponse

from app.api.deps import DbDep
from app.db.migrate import head_revision
from app.repositories import health as health_repo
from app.services import readiness

router = APIRouter()


@router.get("/healthz", tags=["health"])
async def healthz(db: DbDep) -> dict[str, str]:
    def ping() -> None:
        with db.read() as session:
            health_repo.ping(session)

    await run_in_threadpool(ping)
    return {"status": "ok", "database": db.dialect}


@router.get("/readyz", tags=["health"], responses={503: {"description": "not ready: `reason` names the failing check"}})
async def readyz(request: Request, db: DbDep) -> JSONResponse:
    settings = request.app.state.settings
    result = await run_in_threadpool(readiness.check, db, head_revision=head_revision(),
                                     worker_max_age_s=settings.worker_max_age_s)
    return JSONResponse(result.document(), status_code=200 if result.ready else 503)
