"""Library objects built from stored rows (ValveParams, FilterTuning, SurrogateFit), cached by
model version / surrogate id: rows of one version never change, so the caches never go stale."""

from __future__ import annotations

from functools import lru_cache
from typing import Any

import orjson
from prognostics import FilterTuning, SurrogateFit, ValveParams


@lru_cache(maxsize=4096)
def _params(model_id: str, version: int, params_json: bytes, tuning_json: bytes) -> tuple[ValveParams, FilterTuning]:
    return ValveParams(**orjson.loads(params_json)), FilterTuning(**orjson.loads(tuning_json))


def physics(model_id: str, version: int, params: dict[str, Any],
            tuning: dict[str, Any]) -> tuple[ValveParams, FilterTuning]:
    # the JSON is part of the key so a row edited outside the service cannot serve stale objects
    return _params(model_id, version, orjson.dumps(params, option=orjson.OPT_SORT_KEYS),
                   orjson.dumps(tuning, option=orjson.OPT_SORT_KEYS))


@lru_cache(maxsize=4096)
def _surrogate(surrogate_id: int, fit_json: bytes) -> SurrogateFit:
    return SurrogateFit.from_dict(orjson.loads(fit_json))


def surrogate(surrogate_id: int, fit: dict[str, Any]) -> SurrogateFit:
    return _surrogate(surrogate_id, orjson.dumps(fit, option=orjson.OPT_SORT_KEYS))
