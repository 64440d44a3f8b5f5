"""Creating and changing valve models; a change bumps the version and queues a surrogate refit."""

from __future__ import annotations

import dataclasses
from typing import Any

from prognostics import FilterTuning, ValveModelError, ValveParams
from sqlalchemy.exc import IntegrityError
from sqlalchemy.orm import Session

from app.db.engine import Database
from app.errors import Conflict, InvalidInput, NotFound
from app.models import ValveModel
from app.models.types import utcnow
from app.repositories import jobs as jobs_repo
from app.repositories import valve_models as models_repo
from app.services import replay as replay_service
from app.services.ne107 import StatusRules

_PARAM_FIELDS = tuple(f.name for f in dataclasses.fields(ValveParams))
_TUNING_FIELDS = tuple(f.name for f in dataclasses.fields(FilterTuning))


def _error_field(exc: ValveModelError, fields: tuple[str, ...]) -> str | None:
    """The field the library's error is about: its ``field`` attribute, or (errors raised
    without one) the field its message starts with."""
    if exc.field is not None:
        return exc.field if exc.field in fields else None
    words = str(exc).split()
    if words and words[0] == "tuning":
        words = words[1:]
    return words[0] if words and words[0] in fields else None


def _model_error(exc: ValveModelError, *, prefix: tuple[str, ...], fields: tuple[str, ...]) -> InvalidInput:
    """Translate the library's error, pointing ``loc`` at the field it names."""
    field = _error_field(exc, fields)
    loc = ("body", *prefix, field) if field else ("body", *prefix)
    return InvalidInput(str(exc), loc=loc)


def validate_physics(physics: dict[str, Any], tuning: dict[str, Any] | None) -> tuple[dict, dict]:
    """-> (ValveParams.as_dict(), FilterTuning.as_dict()); InvalidInput naming the bad value."""
    try:
        params = ValveParams(**physics)
    except ValveModelError as exc:
        raise _model_error(exc, prefix=(), fields=_PARAM_FIELDS) from exc
    tuning = dict(tuning or {})
    unknown = sorted(set(tuning) - set(_TUNING_FIELDS))
    if unknown:
        raise InvalidInput(f"unknown tuning field {unknown[0]!r}; fields are {', '.join(_TUNING_FIELDS)}",
                           loc=("body", "tuning", unknown[0]), type_="extra_forbidden")
    try:
        filter_tuning = FilterTuning(**tuning)
    except ValveModelError as exc:
        raise _model_error(exc, prefix=("tuning",), fields=_TUNING_FIELDS) from exc
    return params.as_dict(), filter_tuning.as_dict()


def _view(session: Session, model: ValveModel) -> dict[str, Any]:
    current = models_repo.get_surrogate(session, model.model_id, model.version)
    serving = models_repo.serving_surrogates(session, [model.model_id]).get(model.model_id)
    surrogate = None
    if current is not None:
        surrogate = {"model_version": current.model_version, "status": current.status,
                     "coefficients": current.coefficients, "domain": current.domain,
                     "max_rel_error": current.max_rel_error, "rms_rel_error": current.rms_rel_error,
                     "message": current.message, "updated_at": current.updated_at}
    return {"model_id": model.model_id, "version": model.version, **model.params,
            "tuning": model.tuning, "ne107": StatusRules.from_overrides(model.status_rules).as_dict(),
            "surrogate": surrogate,
            "serving_surrogate_version": serving.model_version if serving else None,
            "created_at": model.created_at, "updated_at": model.updated_at}


def put_model(db: Database, *, model_id: str, physics: dict[str, Any],
              tuning: dict[str, Any] | None,
              status_rules: dict[str, float] | None = None) -> tuple[dict[str, Any], bool]:
    """Create or change a model -> (view, created). Unchanged content changes nothing; a change
    of the NE 107 ``status_rules`` alone keeps the version (they do not touch the filter)."""
    params, tuning_dict = validate_physics(physics, tuning)
    try:
        with db.write() as session:
            model = models_repo.get(session, model_id, for_update=True)
            if model is None:
                model = models_repo.add(session, model_id=model_id, params=params, tuning=tuning_dict)
                model.status_rules = status_rules
                models_repo.add_surrogate(session, model_id=model_id, model_version=1)
                jobs_repo.enqueue(session, model_id=model_id, model_version=1)
                return _view(session, model), True
            if model.status_rules != status_rules:
                model.status_rules = status_rules
                model.updated_at = utcnow()
                session.flush()
            if model.params == params and model.tuning == tuning_dict:
                return _view(session, model), False
            previous = models_repo.get_surrogate(session, model_id, model.version)
            params_changed = model.params != params
            model.version += 1
            model.params = params
            model.tuning = tuning_dict
            model.updated_at = utcnow()
            session.flush()
            if not params_changed and previous is not None and previous.status == "ready":
                # the surrogate depends on the physics only: a tuning change reuses the fit
                models_repo.add_surrogate(
                    session, model_id=model_id, model_version=model.version, status="ready",
                    fit=previous.fit, coefficients=previous.coefficients, domain=previous.domain,
                    max_rel_error=previous.max_rel_error, rms_rel_error=previous.rms_rel_error,
                    message=f"reused from version {previous.model_version} (tuning change only)")
                replay_service.enqueue_for_model(session, model_id=model_id, model_version=model.version)
            else:
                models_repo.add_surrogate(session, model_id=model_id, model_version=model.version)
                jobs_repo.supersede_queued(session, model_id, below_version=model.version)
                models_repo.fail_unfinished_surrogates(
                    session, model_id, below_version=model.version,
                    message=f"superseded by version {model.version} before it was fitted")
                jobs_repo.enqueue(session, model_id=model_id, model_version=model.version)
            return _view(session, model), False
    except IntegrityError as exc:  # two concurrent creations of the same model
        raise Conflict(f"model {model_id!r} was created concurrently; retry the request") from exc


def get_model(db: Database, *, model_id: str) -> dict[str, Any]:
    with db.read() as session:
        model = models_repo.get(session, model_id)
        if model is None:
            raise NotFound(f"model {model_id!r} does not exist", loc=("path", "model_id"))
        return _view(session, model)
