"""From a library prognosis to what the service stores and returns: JSON-safe numbers and the
summary columns used for sorting and filtering the fleet."""

from __future__ import annotations

import math
from typing import Any



def json_safe(value: Any) -> Any:
    """Non-finite floats -> None (JSON has no inf/nan; PostgreSQL JSONB rejects them)."""
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, dict):
        return {k: json_safe(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [json_safe(v) for v in value]
    if hasattr(value, "item") and callable(value.item):  # numpy scalar
        return json_safe(value.item())
    return value


def summary_columns(prognosis: dict[str, Any]) -> dict[str, Any]:
    """Valve columns denormalized from a (JSON-safe) prognosis."""
    rul = prognosis.get("rul_s") or {}
    return {
        "rul_mean_s": rul.get("mean"),
        "rul_p05_s": rul.get("p05"),
        "rul_p10_s": rul.get("p10"),  # exact, from the draws
        "rul_p50_s": rul.get("p50"),
        "rul_p95_s": rul.get("p95"),
        "status": prognosis.get("status"),
        "converged": prognosis.get("converged"),
    }


def summary_from_row(valve) -> dict[str, Any] | None:
    """The list/maintenance view of a valve's latest prognosis."""
    if valve.prognosis is None:
        return None
    return {
        "model_version": valve.model_version,
        "status": valve.status,
        "converged": valve.converged,
        "rul_s": {"mean": valve.rul_mean_s, "p05": valve.rul_p05_s, "p10": valve.rul_p10_s,
                  "p50": valve.rul_p50_s, "p95": valve.rul_p95_s},
    }
