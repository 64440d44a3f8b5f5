"""The error hierarchy of the prognostics library; the service translates these at its boundary."""

from __future__ import annotations

from typing import Any


class PrognosticsError(Exception):
    """Base class of every error raised by :mod:`prognostics`."""


class _FieldError(PrognosticsError, ValueError):
    """An error about one named input: ``field`` and the bad ``value`` (None when not known)."""

    def __init__(self, message: str, *, field: str | None = None, value: Any = None) -> None:
        super().__init__(message)
        self.field = field
        self.value = value


class ValveModelError(_FieldError):
    """A model parameter or tuning value is physically invalid; the message names it and its value."""


class TelemetryError(_FieldError):
    """Telemetry handed to the filter is malformed (lengths, ordering, non-finite values)."""
