"""A valve's observed usage rate (usage seconds per calendar second on the telemetry clock,
shown as usage hours per day) and the calendar projection of its RUL.

The rate is counted per calendar day of the telemetry clock since the life began: each completed
day gives one rate (the usage time gained over it, idle days included as zero); its mean and
spread come from those days. Until two days are complete the rate is the life's overall one and
its spread is unknown. The projected end-of-life dates divide the RUL's p05 by the high rate
(mean + 2 std, so the date is earlier), the p50 by the mean and the p95 by the low rate."""

from __future__ import annotations

import math
from dataclasses import dataclass
from datetime import UTC, datetime
from typing import Any

DAY_S = 86400.0
SPREAD_Z = 2.0  # rate bounds at mean -+ 2 std of the daily rates


@dataclass(frozen=True, slots=True)
class UsageRate:
    """Running daily-rate statistics of one life (a value: ``advance`` returns a new one)."""

    start_t: float  # first sample of the life, telemetry clock s
    day_start_t: float  # start of the day being counted
    day_start_usage_s: float
    days: int = 0  # completed days
    mean: float = 0.0  # of the completed days' rates (Welford)
    m2: float = 0.0

    @classmethod
    def start(cls, t: float, usage_s: float) -> "UsageRate":
        return cls(start_t=t, day_start_t=t, day_start_usage_s=usage_s)

    @classmethod
    def from_dict(cls, d: dict[str, Any] | None) -> "UsageRate | None":
        return cls(**d) if d else None

    def to_dict(self) -> dict[str, Any]:
        # not dataclasses.asdict: its generic recursion (a deepcopy per field) costs ~15 us a batch
        return {name: getattr(self, name) for name in self.__slots__}

    def advance(self, t: float, usage_s: float) -> "UsageRate":
        """After a batch that ends at ``t`` with the life's usage at ``usage_s``: every day
        completed by then is counted (usage gained in days without telemetry is spread evenly
        over the days the gap spans)."""
        state = self
        full = int((t - state.day_start_t) // DAY_S)
        if full <= 0:
            return state
        gained = usage_s - state.day_start_usage_s
        span = t - state.day_start_t
        days, mean, m2 = state.days, state.mean, state.m2
        for _ in range(full):
            rate = gained / span  # the batch's usage, spread over the calendar time it covers
            days += 1
            delta = rate - mean
            mean += delta / days
            m2 += delta * (rate - mean)
        day_start_t = state.day_start_t + full * DAY_S
        return UsageRate(start_t=state.start_t, day_start_t=day_start_t,
                         day_start_usage_s=state.day_start_usage_s + gained * full * DAY_S / span,
                         days=days, mean=mean, m2=m2)

    def rate(self, t: float, usage_s: float) -> tuple[float | None, float | None]:
        """(mean, std) usage s per calendar s; std None until two days are complete."""
        if self.days >= 2:
            return self.mean, math.sqrt(max(self.m2 / (self.days - 1), 0.0))
        span = t - self.start_t
        return (usage_s / span if span > 0 else None), None


def calendar_date(t: float | None) -> str | None:
    """Telemetry-clock seconds (Unix time) as an ISO 8601 UTC date-time; None if out of range."""
    if t is None or not math.isfinite(t):
        return None
    try:
        return datetime.fromtimestamp(t, UTC).isoformat(timespec="seconds").replace("+00:00", "Z")
    except (OverflowError, OSError, ValueError):
        return None


def rate_bounds(mean: float | None, std: float | None) -> tuple[float | None, float | None]:
    """(low, high) usage rate: mean -+ 2 std, the low one floored at 1% of the mean."""
    if mean is None or not mean > 0:
        return None, None
    spread = SPREAD_Z * (std or 0.0)
    return max(mean - spread, 0.01 * mean), mean + spread


def calendar_projection(rate: UsageRate, *, last_t: float, usage_s: float,
                        rul_s: dict[str, float | None]) -> dict[str, Any]:
    """The ``usage_rate`` and ``eol_date`` entries of a prognosis document."""
    mean, std = rate.rate(last_t, usage_s)
    low, high = rate_bounds(mean, std)

    def at(rul: float | None, r: float | None) -> str | None:
        return None if rul is None or r is None else calendar_date(last_t + rul / r)

    return {
        "usage_rate": {"usage_h_per_day": None if mean is None else mean * 24.0,
                       "std_h_per_day": None if std is None else std * 24.0, "days": rate.days,
                       "high": high},
        "eol_date": {"p05": at(rul_s.get("p05"), high), "p50": at(rul_s.get("p50"), mean),
                     "p95": at(rul_s.get("p95"), low)},
    }
