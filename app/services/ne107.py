"""NAMUR NE 107 status of a valve: the pure classification of its prognosis and recent telemetry
into failure / check_function / out_of_specification / maintenance_required / good with the
reasons, the per-model rules it applies, and the travel tracking carried from batch to batch."""

from __future__ import annotations

import math
import time
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass, fields, replace
from datetime import datetime
from functools import lru_cache
from typing import Any, Literal

import numpy as np
from prognostics.quantile_interpolation import interpolation_weight
from numba import njit
from prognostics.valve import COMMAND_MIN_MA, COMMAND_SPAN_MA, FULL_STROKE_RAD

Category = Literal["failure", "check_function", "out_of_specification", "maintenance_required", "good"]
# most severe first (NE 107's order of priority); the index is the category's rank
CATEGORIES: tuple[Category, ...] = ("failure", "check_function", "out_of_specification",
                                    "maintenance_required", "good")
RANK: dict[str, int] = {c: i for i, c in enumerate(CATEGORIES)}
CHECK_FUNCTION_RANK = RANK["check_function"]

# condition code -> its category; an alarm is raised per (valve, condition)
CONDITIONS: dict[str, Category] = {
    "end_of_life": "failure",
    "no_movement": "failure",
    "loop_fault": "check_function",
    "stale_telemetry": "check_function",
    "learning": "check_function",
    "no_data": "check_function",
    "travel_deviation": "out_of_specification",
    "stroke_time_warning": "out_of_specification",
    "eol_within_horizon": "maintenance_required",
}


@dataclass(frozen=True, slots=True)
class StatusRules:
    """The thresholds of the classification; a model may override any of them (docs/api.md)."""

    planning_horizon_s: float = 7 * 86400.0  # usage time ahead that maintenance is planned for
    confidence: float = 0.9  # P(EOL within the horizon) at or above which maintenance is required
    stroke_time_warning_fraction: float = 0.8  # stroke time above this share of its limit
    travel_deviation_deg: float = 5.0  # |set-point - position| beyond this is a deviation
    travel_deviation_s: float = 120.0  # ... for longer than this (telemetry clock) is out of spec
    no_movement_s: float = 60.0  # deviating this long while moving less than no_movement_deg
    no_movement_deg: float = 1.0
    stale_after_s: float = 900.0  # no batch received (server clock) for this long

    @classmethod
    def from_overrides(cls, overrides: Mapping[str, Any] | None) -> "StatusRules":
        """The defaults with a model's overrides (cached: every batch asks)."""
        return _rules(tuple(sorted((overrides or {}).items())))

    def as_dict(self) -> dict[str, float]:
        return asdict(self)


RULE_FIELDS: tuple[str, ...] = tuple(f.name for f in fields(StatusRules))


@lru_cache(maxsize=1024)
def _rules(overrides: tuple[tuple[str, Any], ...]) -> StatusRules:
    return replace(StatusRules(), **dict(overrides))


@dataclass(frozen=True, slots=True)
class Reason:
    code: str
    category: Category
    message: str

    def as_dict(self) -> dict[str, str]:
        return {"code": self.code, "category": self.category, "message": self.message}


@dataclass(frozen=True, slots=True)
class Ne107Status:
    category: Category
    reasons: tuple[Reason, ...]

    @property
    def rank(self) -> int:
        return RANK[self.category]

    def as_dict(self) -> dict[str, Any]:
        return {"category": self.category, "reasons": [r.as_dict() for r in self.reasons]}


@dataclass(frozen=True, slots=True)
class TravelState:
    """The travel deviation under way at the end of the last batch: since when (telemetry clock,
    s) the position has been more than the limit away from the set-point, and the range of
    positions it has taken since (deg). ``since_t`` None: no deviation under way."""

    since_t: float | None = None
    position_min_deg: float = math.inf
    position_max_deg: float = -math.inf

    @classmethod
    def from_dict(cls, data: Mapping[str, Any] | None) -> "TravelState":
        if not data or data.get("since_t") is None:
            return cls()
        return cls(float(data["since_t"]), float(data["position_min_deg"]), float(data["position_max_deg"]))

    def as_dict(self) -> dict[str, float] | None:
        if self.since_t is None:
            return None
        return {"since_t": self.since_t, "position_min_deg": self.position_min_deg,
                "position_max_deg": self.position_max_deg}


@dataclass(frozen=True, slots=True)
class TravelCheck:
    """What a batch showed of the travel: its longest deviation (including one carried in from
    earlier batches), s, whether a deviation that long barely moved the valve, and the state
    carried to the next batch."""

    deviation_s: float
    no_movement: bool
    state: TravelState


def check_travel(state: TravelState, t_s: np.ndarray, command_ma: np.ndarray, position_deg: np.ndarray,
                 deadband_rad: float, rules: StatusRules) -> TravelCheck:
    """Deviation runs of one batch (arrays of shape (n,), t increasing, loop-fault samples
    already removed): a sample deviates when the position is more than
    ``max(travel_deviation_deg, deadband)`` from the commanded set-point (eq. 12). A run lasts
    from its first deviating sample to the first sample back within the limit (or the batch's
    last sample); a run that moved less than ``no_movement_deg`` for ``no_movement_s`` is no
    movement when commanded. One compiled pass over the samples (this runs for every batch);
    the tests hold the same check in array operations as its oracle."""
    carried = state.since_t is not None
    if t_s.size == 0:
        return TravelCheck(0.0, False, state)
    limit_deg = max(rules.travel_deviation_deg, math.degrees(deadband_rad))
    deviated, deviation_s, no_movement, open_run, since_t, lo, hi = _travel_runs(
        np.ascontiguousarray(t_s, dtype=np.float64), np.ascontiguousarray(command_ma, dtype=np.float64),
        np.ascontiguousarray(position_deg, dtype=np.float64), limit_deg, carried,  # one signature: C arrays
        state.since_t if carried else 0.0, state.position_min_deg, state.position_max_deg,
        rules.no_movement_s, rules.no_movement_deg)
    if not carried and not deviated:
        return TravelCheck(0.0, False, TravelState())
    return TravelCheck(deviation_s, no_movement, TravelState(since_t, lo, hi) if open_run else TravelState())


def compile_travel_check() -> float:
    """Load (or compile) the travel check's kernel before requests arrive; returns seconds."""
    started = time.perf_counter()
    check_travel(TravelState(), np.array([0.0, 1.0]), np.array([4.0, 20.0]), np.zeros(2), 0.02, StatusRules())
    return time.perf_counter() - started


_SETPOINT_DEG_PER_MA = (COMMAND_MIN_MA, COMMAND_SPAN_MA, FULL_STROKE_RAD, 180.0 / math.pi)


@njit(cache=True)
def _travel_runs(t, u, y, limit_deg, carried, since_t, carried_min, carried_max, no_movement_s, no_movement_deg):
    """The deviation runs of ``check_travel`` in one pass over t, u, y (shape (n,), n >= 1) ->
    (any sample deviated, longest run s, no movement, last run open, its start t, its position
    min and max). Each operation as the array form does it (eq. 12, then degrees), so every
    result is bit-for-bit that of the tests' array oracle."""
    u_min, u_span, full, deg = _SETPOINT_DEG_PER_MA
    in_run = carried
    start, lo, hi = since_t, carried_min, carried_max
    deviated = False
    longest = -np.inf
    no_movement = False
    for i in range(t.size):
        setpoint_deg = (u[i] - u_min) / u_span * full * deg
        dev = abs(setpoint_deg - y[i]) > limit_deg
        if dev:
            deviated = True
            if in_run:
                if not y[i] >= lo:  # fmin / fmax: a NaN bound takes the sample
                    lo = y[i]
                if not y[i] <= hi:
                    hi = y[i]
            else:
                in_run, start, lo, hi = True, t[i], y[i], y[i]
        elif in_run:  # back within the limit: the run ends at this sample
            in_run = False
            duration = t[i] - start
            longest = max(longest, duration)
            no_movement = no_movement or (duration >= no_movement_s and hi - lo < no_movement_deg)
    if in_run:  # still deviating at the last sample
        duration = t[t.size - 1] - start
        longest = max(longest, duration)
        no_movement = no_movement or (duration >= no_movement_s and hi - lo < no_movement_deg)
    return deviated, longest, no_movement, in_run, start, lo, hi


@dataclass(frozen=True, slots=True)
class Observation:
    """What the classification looks at: the prognosis document (``prognosis_document``; None
    before any telemetry), the latest batch's travel check and loop-fault samples, and how long
    ago (server clock, s) the last batch was received."""

    prognosis: Mapping[str, Any] | None
    travel: TravelCheck | None = None
    loop_fault_samples: int = 0
    received_age_s: float = 0.0


def _rul_quantile(rul_s: Mapping[str, Any], quantile: float) -> float | None:
    """The RUL quantile from the reported p05/p10/p50/p95 (p10 exact; others interpolated in
    normal-score space, as the due list does); None when it rests on unbounded draws."""
    if abs(quantile - 0.1) < 1e-12:
        return rul_s.get("p10")
    quantile = min(max(quantile, 0.05), 0.95)
    lo_key, hi_key, w = interpolation_weight(quantile)
    lo, hi = rul_s.get(lo_key), rul_s.get(hi_key)
    if lo is None or (w > 0 and hi is None):
        return None
    return float(lo) if w == 0 else float(lo + (hi - lo) * w)


def stale_reason(age_s: float, rules: StatusRules) -> Reason:
    return Reason("stale_telemetry", "check_function",
                  f"no telemetry received for {age_s:.0f} s (limit {rules.stale_after_s:g} s)")


def conditions(obs: Observation, rules: StatusRules) -> list[Reason]:
    """Every NE 107 condition that holds, most severe first."""
    found: list[Reason] = []
    p = obs.prognosis
    if obs.received_age_s > rules.stale_after_s:
        found.append(stale_reason(obs.received_age_s, rules))
    if obs.loop_fault_samples:
        found.append(Reason("loop_fault", "check_function",
                            f"{obs.loop_fault_samples} command samples outside 3.6..21 mA (NAMUR NE 43 "
                            "loop fault) in the latest batch; kept out of the filter"))
    travel = obs.travel
    if travel is not None and travel.no_movement:
        found.append(Reason("no_movement", "failure",
                            f"commanded away from its position for {travel.deviation_s:.0f} s but moved less "
                            f"than {rules.no_movement_deg:g} deg"))
    elif travel is not None and travel.deviation_s > rules.travel_deviation_s:
        found.append(Reason("travel_deviation", "out_of_specification",
                            f"position more than {rules.travel_deviation_deg:g} deg from the set-point for "
                            f"{travel.deviation_s:.0f} s (limit {rules.travel_deviation_s:g} s)"))
    if p is None:
        found.append(Reason("no_data", "check_function", "no telemetry accepted in this life yet"))
        return sorted(found, key=lambda r: RANK[r.category])
    stroke, limit = p.get("stroke_time_s"), p.get("max_stroke_time_s")
    rul = p.get("rul_s") or {}
    if p.get("status") == "end_of_life" or (limit is not None and (stroke is None or stroke >= limit)):
        found.append(Reason("end_of_life", "failure",
                            "past end of life: the 90 deg stroke takes "
                            + ("ever" if stroke is None else f"{stroke:.1f} s")
                            + (f", limit {limit:.1f} s" if limit is not None else "")))
    # the lesser conditions still hold past end of life (their alarms stay until maintenance)
    if limit is not None and (stroke is None or stroke > rules.stroke_time_warning_fraction * limit):
        found.append(Reason("stroke_time_warning", "out_of_specification",
                            ("the valve no longer completes a 90 deg stroke" if stroke is None else
                             f"90 deg stroke time {stroke:.1f} s is above "
                             f"{rules.stroke_time_warning_fraction:.0%} of its limit {limit:.1f} s")))
    if p.get("status") == "learning":
        found.append(Reason("learning", "check_function",
                            "the wear rate is still being learned: the RUL is not yet usable"))
    else:
        q = _rul_quantile(rul, 1.0 - rules.confidence)
        if q is not None and q <= rules.planning_horizon_s:
            found.append(Reason("eol_within_horizon", "maintenance_required",
                                f"end of life within {rules.planning_horizon_s:g} s of usage with "
                                f"{rules.confidence:.0%} confidence (RUL quantile {q:.0f} s)"))
    return sorted(found, key=lambda r: RANK[r.category])


def status_of(reasons: Sequence[Reason]) -> Ne107Status:
    """The category of the most severe reason (``good`` without any)."""
    ordered = tuple(sorted(reasons, key=lambda r: RANK[r.category]))
    return Ne107Status(ordered[0].category if ordered else "good", ordered)


def classify(obs: Observation, rules: StatusRules) -> Ne107Status:
    """The valve's NE 107 status: every condition of ``conditions`` that holds, the most
    severe deciding the category."""
    return status_of(conditions(obs, rules))


def reasons_from_dicts(items: Sequence[Mapping[str, Any]]) -> list[Reason]:
    return [Reason(str(r["code"]), r["category"], str(r["message"])) for r in items]


def with_staleness(stored: Mapping[str, Any] | None, *, received_at: datetime | None,
                   stale_at: datetime | None, now: datetime) -> dict[str, Any]:
    """A stored status (classified when its batch arrived) as it stands at ``now``: stale
    telemetry added from ``stale_at`` on (the receive time of the last batch plus the model's
    ``stale_after_s``, server clock); a valve without a stored status has no data."""
    if stored is None:
        return classify(Observation(prognosis=None), StatusRules()).as_dict()
    reasons = [r for r in reasons_from_dicts(stored.get("reasons", [])) if r.code != "stale_telemetry"]
    if received_at is not None and stale_at is not None and now >= stale_at:
        limit_s = (stale_at - received_at).total_seconds()
        reasons.append(stale_reason((now - received_at).total_seconds(),
                                    replace(StatusRules(), stale_after_s=limit_s)))
    return status_of(reasons).as_dict()
