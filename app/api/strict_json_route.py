"""The route class of the routes with a pydantic body: the raw body is checked for repeated keys
(422) before FastAPI parses it (its parser would keep the last value silently)."""

from __future__ import annotations

from collections.abc import Awaitable, Callable

from fastapi import Request, Response
from fastapi.routing import APIRoute

from app.schemas.json_body import reject_duplicate_keys


class StrictJSONRoute(APIRoute):
    def get_route_handler(self) -> Callable[[Request], Awaitable[Response]]:
        handler = super().get_route_handler()

        async def strict_handler(request: Request) -> Response:
            body = await request.body()  # cached on the request: FastAPI parses the same bytes
            if body:
                reject_duplicate_keys(body)
            return await handler(request)

        return strict_handler
