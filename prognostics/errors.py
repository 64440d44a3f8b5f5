"""The error hierarchy of the prognostics library; the service translates these at its boundary."""

from __future__ import annotations


class PrognosticsError(Exception):
    """Base class of every error raised by :mod:`prognostics`."""


class ValveModelError(PrognosticsError, ValueError):
    """A model parameter or tuning value is physically invalid; the message names it and its value."""


class TelemetryError(PrognosticsError, ValueError):
    """Telemetry handed to the filter is malformed (lengths, ordering, non-finite values)."""
