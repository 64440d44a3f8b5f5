"""Library objects built from stored rows (ValveParams, FilterTuning, SurrogateFit), cached by
model version / surrogate id: rows of one version never change, so the caches never go stale."""

from __future__ import annotations

from collections import OrderedDict
from functools import lru_cache
from typing import Any

import orjson
from prognostics import FilterTuning, SurrogateFit, ValveEstimate, ValveParams, initial_estimate


@lru_cache(maxsize=4096)
def _params(model_id: str, version: int, params_json: bytes, tuning_json: bytes) -> tuple[ValveParams, FilterTuning]:
    params = ValveParams(**orjson.loads(params_json))
    # settings the model leaves to the library are derived once here, not on every batch
    return params, FilterTuning(**orjson.loads(tuning_json)).resolve(params)


def physics(model_id: str, version: int, params: dict[str, Any],
            tuning: dict[str, Any]) -> tuple[ValveParams, FilterTuning]:
    # the JSON is part of the key so a row edited outside the service cannot serve stale objects
    return _params(model_id, version, orjson.dumps(params, option=orjson.OPT_SORT_KEYS),
                   orjson.dumps(tuning, option=orjson.OPT_SORT_KEYS))


@lru_cache(maxsize=4096)
def first_estimate(params: ValveParams, tuning: FilterTuning) -> ValveEstimate:
    """``initial_estimate(params, tuning)``, built once per model version instead of for every
    valve's first batch (~20 us each, 200 of them in a fleet request of new valves). Estimates
    are values: nothing changes one in place (the filter works on copies of its arrays), so
    the valves of a model can start from the same one."""
    return initial_estimate(params, tuning)


FIT_CACHE_SIZE = 1024  # surrogate fits kept, least recently used dropped first
_FITS: OrderedDict[int, SurrogateFit] = OrderedDict()


def surrogate_by_id(surrogate_id: int, load) -> SurrogateFit:
    """The fit of a ready surrogate row; ``load(id)`` reads its JSON on first use only (a
    ready row's fit never changes). Holds the ``FIT_CACHE_SIZE`` most recently used fits."""
    fit = _FITS.get(surrogate_id)
    if fit is None:
        fit = _FITS[surrogate_id] = SurrogateFit.from_dict(load(surrogate_id))
        if len(_FITS) > FIT_CACHE_SIZE:
            _FITS.popitem(last=False)
    else:
        _FITS.move_to_end(surrogate_id)
    return fit
