"""A valve's own interval calibration, from how its past EOL forecasts were revised.

How wide a tracking prognosis's 90% interval must be differs from valve to valve: the spread
``predict`` models counts each error at its plausible size, and on some valves the realized
errors are a third of that, on others about all of it (family evaluation, docs/envelope.md).
The valve's own record tells them apart without the truth. A forecast that is calibrated and
unbiased is revised, on average, by as much as its spread narrows: between an earlier forecast
k (EOL e_k, standard deviation s_k) and the latest one (e, s), E[(e - e_k)^2] = c^2 (s_k^2 - s^2)
when the realized errors are c times the modelled spreads. The record keeps a thinned history
of past tracking forecasts; the factor c is the root mean ratio of squared revision to
narrowing over the forecasts made by ``LAG`` of the latest one's usage time, shrunk to 1 (trust
the model) by ``PRIOR_WEIGHT`` against the number of lag-spaced stretches the record spans.

A forecast whose spread is less than half the one before it starts a new record: a batch's
information narrows a spread a little, so a halving is the model changing (the growth share
measured, the trend's slope taken up), and forecasts made before it, wider by the model's own
choice, would say nothing of the spreads after it but make them look too wide.

What revisions cannot see: an offset that every forecast shares (a friction estimate biased
by the same amount throughout moves every EOL alike and revises nothing). The factor only
scales the modelled spread, which holds that offset's plausible size.

The spreads are stored as they were before the factor applied to them, so the factor does not
feed on itself; a prognosis's spread scales with the factor to first order, which is how the
factor is divided back out.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

# forecasts compared with the latest are those made at most this share of its usage time
# (revisions over shorter horizons are mostly the estimate's jitter)
LAG = 0.8
# weight of the model's own spread (factor 1) against each lag-spaced stretch of the record
PRIOR_WEIGHT = 2.0
# the factor stays within these bounds (a guard: the tuning family's valves measured 0.6-1.1;
# a valve whose forecasts swung by a third, type707-04, reached the upper one)
MIN_FACTOR, MAX_FACTOR = 0.25, 4.0
# most forecasts kept: when full, every other one is dropped and the spacing doubles
MAX_RECORDS = 32
# usage time between kept forecasts at first, s
FIRST_SPACING_S = 60.0
# a forecast whose spread is below this share of the latest one's starts a new record
REGIME_CHANGE = 0.5
# a 90% interval's half-width in standard deviations of a normal
Z90 = 1.6448536269514722


@dataclass(frozen=True, slots=True)
class ForecastRecord:
    """The latest tracking EOL forecast and a thinned history of earlier ones: usage time at
    the forecast, EOL median and standard deviation (usage time, s; the spread as modelled,
    before the factor), oldest first."""

    usage_s: tuple[float, ...] = ()
    eol_s: tuple[float, ...] = ()
    spread_s: tuple[float, ...] = ()
    latest: tuple[float, float, float] | None = None
    spacing_s: float = FIRST_SPACING_S

    def factor(self) -> float:
        """The calibration factor for the next prognosis's spreads (1 before there is a record)."""
        if self.latest is None or not self.usage_s:
            return 1.0
        u, e, s = self.latest
        ratios = [(e - ek) ** 2 / (sk * sk - s * s)
                  for uk, ek, sk in zip(self.usage_s, self.eol_s, self.spread_s) if uk <= LAG * u and sk > s]
        if not ratios or not self.usage_s[0] > 0.0:
            return 1.0
        stretches = max(math.log(u / self.usage_s[0]) / math.log(1.0 / LAG), 0.0)
        c2 = (PRIOR_WEIGHT + stretches * sum(ratios) / len(ratios)) / (PRIOR_WEIGHT + stretches)
        return min(max(math.sqrt(c2), MIN_FACTOR), MAX_FACTOR)

    def add(self, usage_s: float, eol_s: float, spread_s: float) -> "ForecastRecord":
        """The record with a forecast made at ``usage_s`` (EOL median ``eol_s``, standard
        deviation ``spread_s`` before the factor) as the latest one; it joins the history when
        it comes at least the spacing after the last kept one, and starts a new record when its
        spread is below ``REGIME_CHANGE`` of the latest one's."""
        latest = (float(usage_s), float(eol_s), float(spread_s))
        if self.latest is not None and spread_s < REGIME_CHANGE * self.latest[2]:
            return ForecastRecord((latest[0],), (latest[1],), (latest[2],), latest, FIRST_SPACING_S)
        if self.usage_s and usage_s - self.usage_s[-1] < self.spacing_s:
            return ForecastRecord(self.usage_s, self.eol_s, self.spread_s, latest, self.spacing_s)
        us, es, ss = self.usage_s + (latest[0],), self.eol_s + (latest[1],), self.spread_s + (latest[2],)
        spacing = self.spacing_s
        if len(us) > MAX_RECORDS:
            us, es, ss, spacing = us[::2], es[::2], ss[::2], 2.0 * spacing
        return ForecastRecord(us, es, ss, latest, spacing)

    def to_dict(self) -> dict:
        return {"usage_s": list(self.usage_s), "eol_s": list(self.eol_s), "spread_s": list(self.spread_s),
                "latest": None if self.latest is None else list(self.latest), "spacing_s": self.spacing_s}

    @classmethod
    def from_dict(cls, d: dict) -> "ForecastRecord":
        latest = d["latest"]
        return cls(usage_s=tuple(float(v) for v in d["usage_s"]), eol_s=tuple(float(v) for v in d["eol_s"]),
                   spread_s=tuple(float(v) for v in d["spread_s"]),
                   latest=None if latest is None else (float(latest[0]), float(latest[1]), float(latest[2])),
                   spacing_s=float(d["spacing_s"]))


def forecast_spread_s(p05_s: float, p95_s: float) -> float:
    """A forecast's standard deviation from its 90% interval (as a normal's)."""
    return (p95_s - p05_s) / (2.0 * Z90)
