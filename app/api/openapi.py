"""The OpenAPI document's error responses: every status an operation can answer is declared
there with the one error body the service sends (``{"detail", "type", "errors"?}``), so clients and contract
tests know all of them."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from fastapi import FastAPI
from fastapi.openapi.utils import get_openapi
from pydantic import BaseModel, ConfigDict, Field
from starlette.routing import BaseRoute


class ErrorItem(BaseModel):
    model_config = ConfigDict(extra="allow")

    loc: list[str | int] = Field(description="where: body/path/query, field, index")
    msg: str = Field(description="the problem, with the bad value (cut to 64 characters)")
    type: str


class ErrorOut(BaseModel):
    """Every error, whatever its status."""

    detail: str = Field(description="the problem in one line (for a person)")
    type: str = Field(description="what kind of problem, for programs: e.g. unauthorized, not_found, "
                                  "missing (a 422 on one field names its problem), validation_error (several), event_out_of_order, database_unavailable")
    errors: list[ErrorItem] | None = Field(None, description="one item per bad field, when the problem lies in "
                                                             "named fields (always for a 422 on input)")


GENERIC = {
    401: "missing or unknown API key (send Authorization: Bearer KEY)",
    403: "the key's role may not call this endpoint",
    404: "not found",
    409: "conflicts with the current state",
    413: "request body larger than this endpoint's limit",
    415: "request body is not JSON (content-type: application/json)",
    422: "invalid input: detail names the field and the problem",
    429: "too many unknown keys from this address (or a full queue); wait Retry-After seconds",
}
_REF = {"$ref": "#/components/schemas/ErrorOut"}


def error_responses(*codes: int, what: dict[int, str] | None = None) -> dict[int | str, dict[str, Any]]:
    """``responses=`` for a route: each code with its description and the error body."""
    what = what or {}
    return {code: {"model": ErrorOut, "description": what.get(code, GENERIC[code])} for code in codes}


def _declare(operation: dict[str, Any], codes: tuple[int, ...]) -> None:
    responses = operation.setdefault("responses", {})
    for code in codes:
        entry = responses.setdefault(str(code), {"description": GENERIC[code]})
        entry["content"] = {"application/json": {"schema": _REF}}


def install(app: FastAPI, *, routes: Sequence[BaseRoute] | None = None) -> None:
    """Replace ``app.openapi`` with one that declares the statuses the request guard and the
    error handlers answer for every operation: 401/403/429 where a key is needed, 429 on the
    open /session (failed keys), 413/415 where there is a body, 422 wherever there is input.
    ``routes`` are documented in their order (default: the app's routes)."""

    def openapi() -> dict[str, Any]:
        if app.openapi_schema is not None:
            return app.openapi_schema
        schema = get_openapi(title=app.title, version=app.version, summary=app.summary,
                             description=app.description,
                             routes=app.routes if routes is None else list(routes))
        schema.setdefault("components", {}).setdefault("schemas", {})["ErrorOut"] = \
            ErrorOut.model_json_schema(ref_template="#/components/schemas/{model}")
        defs = schema["components"]["schemas"]["ErrorOut"].pop("$defs", {})
        schema["components"]["schemas"].update(defs)
        for path, item in schema.get("paths", {}).items():
            for method, operation in item.items():
                if not path.startswith("/api/v1/"):
                    continue
                codes: list[int] = [429]
                if operation.get("security") and path != "/api/v1/session":
                    codes += [401, 403]
                if "requestBody" in operation:
                    codes += [413, 415, 422]
                if operation.get("parameters"):
                    codes.append(422)
                _declare(operation, tuple(codes))
        session = schema["paths"].get("/api/v1/session", {}).get("get")
        if session is not None:  # the key is optional there: {} is "no key"
            session["security"] = [{}, *session.get("security", [])]
        app.openapi_schema = schema
        return schema

    app.openapi = openapi  # type: ignore[method-assign]
