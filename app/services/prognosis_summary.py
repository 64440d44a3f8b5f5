"""From a prognosis document (JSON-ready, see ``app.schemas.prognosis.prognosis_document``) to the summary
columns used for sorting and filtering the fleet."""

from __future__ import annotations

from typing import Any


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
    """The list/maintenance view of a valve's latest prognosis, from its summary columns (a
    ``Valve`` or a listing row). ``model_version`` is written with every prognosis and only
    then, so it tells whether there is one without reading the document."""
    if valve.model_version is None:
        return None
    return {
        "model_version": valve.model_version,
        "status": valve.status,
        "converged": valve.converged,
        "rul_s": {"mean": valve.rul_mean_s, "p05": valve.rul_p05_s, "p10": valve.rul_p10_s,
                  "p50": valve.rul_p50_s, "p95": valve.rul_p95_s},
    }
