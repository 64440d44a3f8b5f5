"""``/models/{model_id}``: valve model parameters, version and surrogate state."""

from __future__ import annotations

from typing import Annotated

from fastapi import APIRouter, Path, Response, status

from app.api.deps import AdminAccess, DbDep, ReadAccess
from app.api.openapi import error_responses
from app.api.strict_json_route import StrictJSONRoute
from app.schemas.identifiers import ID_PATTERN
from app.schemas.valve_model import ValveModelIn, ValveModelOut
from app.services import valve_models as service

router = APIRouter(prefix="/models", tags=["models"], route_class=StrictJSONRoute)
ModelId = Annotated[str, Path(pattern=ID_PATTERN)]


@router.put("/{model_id}", response_model=ValveModelOut,
            responses={201: {"model": ValveModelOut, "description": "created"},
                       **error_responses(409, what={409: "created concurrently by another request; retry"}),
                       **error_responses(422, what={422: "a value outside its bounds, or a minimum "
                                                         "speed not below the nominal one: detail "
                                                         "names the field"})})
def put_model(model_id: ModelId, body: ValveModelIn, _: AdminAccess, db: DbDep,
              response: Response) -> dict:
    view, created = service.put_model(db, model_id=model_id, physics=body.physics(), tuning=body.tuning_overrides(),
                                      status_rules=body.status_rule_overrides())
    response.status_code = status.HTTP_201_CREATED if created else status.HTTP_200_OK
    return view


@router.get("/{model_id}", response_model=ValveModelOut, responses=error_responses(404))
def get_model(model_id: ModelId, _: ReadAccess, db: DbDep) -> dict:
    return service.get_model(db, model_id=model_id)
