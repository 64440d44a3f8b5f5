"""The service's error hierarchy; ``app/api/errors.py`` maps each class to an HTTP status."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

Loc = Sequence[str | int]
ECHO_CHARS = 64  # longest bad value repeated in an error message


def echo(value: Any) -> str:
    """``repr(value)`` for an error message, cut to ``ECHO_CHARS`` characters plus an ellipsis."""
    text = repr(value)
    return text if len(text) <= ECHO_CHARS else text[:ECHO_CHARS] + "…"


class ServiceError(Exception):
    """Base class; ``message`` names the offending field or resource and its value."""

    def __init__(self, message: str, *, loc: Loc | None = None, type_: str | None = None) -> None:
        super().__init__(message)
        self.message = message
        self.loc = tuple(loc) if loc is not None else None
        self.type = type_ or self.default_type

    default_type = "service_error"

    def items(self) -> list[dict[str, Any]] | None:
        """The field it concerns as the error body's ``errors`` list; None when it names none."""
        if self.loc is None:
            return None
        return [{"loc": list(self.loc), "msg": self.message, "type": self.type}]


class NotFound(ServiceError):
    default_type = "not_found"


class InvalidInput(ServiceError):
    default_type = "value_error"


class PayloadTooLarge(ServiceError):
    default_type = "too_large"


class StaleBatch(ServiceError):
    """A batch starts at or before the valve's last accepted sample."""

    default_type = "stale_batch"


class Conflict(ServiceError):
    default_type = "conflict"
