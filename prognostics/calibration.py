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


def _kept(columns: tuple[tuple[float, ...], ...], point: tuple[float, ...],
          spacing_s: float) -> tuple[tuple[tuple[float, ...], ...], float]:
    """A record's kept history (columns of equal length, usage time first) with ``point`` (a value
    per column) appended when it comes at least ``spacing_s`` after the last kept one, and the
    spacing: when that makes more than ``MAX_RECORDS``, every other point is dropped and the
    spacing doubles, so the history stays evenly spaced in usage time."""
    if columns[0] and point[0] - columns[0][-1] < spacing_s:
        return columns, spacing_s
    grown = tuple(column + (value,) for column, value in zip(columns, point))
    if len(grown[0]) > MAX_RECORDS:
        return tuple(column[::2] for column in grown), 2.0 * spacing_s
    return grown, spacing_s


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

    def relative_spread(self) -> float | None:
        """The latest forecast's spread (as modelled, before the factor) over its remaining life."""
        if self.latest is None or not self.latest[1] > self.latest[0]:
            return None
        return self.latest[2] / (self.latest[1] - self.latest[0])

    def add(self, usage_s: float, eol_s: float, spread_s: float) -> "ForecastRecord":
        """The record with a forecast made at ``usage_s`` (EOL median ``eol_s``, standard
        deviation ``spread_s`` before the factor) as the latest one; it joins the history when
        it comes at least the spacing after the last kept one, and starts a new record when its
        spread is below ``REGIME_CHANGE`` of the latest one's."""
        latest = (float(usage_s), float(eol_s), float(spread_s))
        if self.latest is not None and spread_s < REGIME_CHANGE * self.latest[2]:
            return ForecastRecord((latest[0],), (latest[1],), (latest[2],), latest, FIRST_SPACING_S)
        (us, es, ss), spacing = _kept((self.usage_s, self.eol_s, self.spread_s), latest, self.spacing_s)
        return ForecastRecord(us, es, ss, latest, spacing)

    def to_dict(self) -> dict:
        return {"usage_s": list(self.usage_s), "eol_s": list(self.eol_s), "spread_s": list(self.spread_s),
                "latest": None if self.latest is None else list(self.latest), "spacing_s": self.spacing_s}

    @classmethod
    def from_dict(cls, d: dict) -> "ForecastRecord":
        latest = d["latest"]
        # map(float, ...) as GrowthRecord reads its tuples: the same floats, no generator frame
        return cls(usage_s=tuple(map(float, d["usage_s"])), eol_s=tuple(map(float, d["eol_s"])),
                   spread_s=tuple(map(float, d["spread_s"])),
                   latest=None if latest is None else (float(latest[0]), float(latest[1]), float(latest[2])),
                   spacing_s=float(d["spacing_s"]))


def forecast_spread_s(p05_s: float, p95_s: float) -> float:
    """A forecast's standard deviation from its 90% interval (as a normal's)."""
    return (p95_s - p05_s) / (2.0 * Z90)


# the growth check compares the friction's growth since this share of the latest usage time
CHECK_FROM = 0.5
# fewest points (kept ones in that stretch and the latest) it takes a line through
MIN_CHECK_POINTS = 5


@dataclass(frozen=True, slots=True)
class GrowthCheck:
    """ln(observed / predicted) growth of the friction over the recent record, and its variance."""

    log_ratio: float
    log_ratio_var: float


@dataclass(frozen=True, slots=True)
class GrowthRecord:
    """The lumped friction the full-voltage runs measured at past tracking prognoses against
    the growth those prognoses predicted for it.

    Revisions of the EOL (``ForecastRecord``) cannot see an error every forecast shares, and
    the largest of those is the wear rate ahead: a valve whose resistance wears leads the
    filter's w_b 2-5% high, and the growth share measured against the filter's own friction
    does not take it back. The friction's growth can: each tracking prognosis predicts how
    fast ln b grows now (the growth share times the rate times omega_ss^2), and the runs
    measure how far it did grow. Each point holds the usage time, ln b from the runs and its
    variance, and the predicted growth integrated over usage up to it (trapezoids between
    consecutive prognoses); the line of ln b against that integral over the latest half of
    the record has slope 1 where the predictions were right. The rates are stored as they
    were predicted, before this check acted on them, so it does not feed on itself.
    Thinned as ``ForecastRecord``: at most ``MAX_RECORDS`` kept points, evenly spaced in usage
    time."""

    usage_s: tuple[float, ...] = ()
    log_friction: tuple[float, ...] = ()
    log_friction_var: tuple[float, ...] = ()
    predicted: tuple[float, ...] = ()  # cumulative predicted growth of ln b
    # usage, ln b, its variance, cumulative predicted growth, predicted growth rate (1/s)
    latest: tuple[float, float, float, float, float] | None = None
    spacing_s: float = FIRST_SPACING_S

    def add(self, usage_s: float, log_friction: float, log_friction_var: float, rate_per_s: float) -> "GrowthRecord":
        """The record with a prognosis at ``usage_s`` as the latest point: the runs' ln b and its
        variance there, and the growth rate of ln b the prognosis predicted (per usage second)."""
        if self.latest is None:
            grown = 0.0
        else:
            u0, _, _, p0, r0 = self.latest
            grown = p0 + 0.5 * (r0 + rate_per_s) * max(usage_s - u0, 0.0)
        latest = (float(usage_s), float(log_friction), float(log_friction_var), float(grown), float(rate_per_s))
        (us, ls, vs, ps), spacing = _kept((self.usage_s, self.log_friction, self.log_friction_var, self.predicted),
                                          latest[:4], self.spacing_s)
        return GrowthRecord(us, ls, vs, ps, latest, spacing)

    def check(self) -> GrowthCheck | None:
        """How the friction grew against the predictions over the latest ``CHECK_FROM`` of the
        record: ln of the least-squares slope of ln b on the predicted growth, and its variance
        from the points' scatter about the line, no smaller than the runs' own error at the two
        ends allows (None with fewer than ``MIN_CHECK_POINTS`` points, or where ln b did not
        rise along the predicted growth)."""
        if self.latest is None:
            return None
        u, lnb, lnb_var, grown, _ = self.latest
        first = next((i for i, uk in enumerate(self.usage_s) if uk >= CHECK_FROM * u), len(self.usage_s))
        last = len(self.usage_s) - (1 if self.usage_s and self.usage_s[-1] >= u else 0)  # the latest, once
        xs = self.predicted[first:last] + (grown,)
        ys = self.log_friction[first:last] + (lnb,)
        n = len(xs)
        if n < MIN_CHECK_POINTS or not xs[-1] > xs[0]:
            return None
        mx, my = sum(xs) / n, sum(ys) / n
        # sums over lists, not generators: the same additions in the same order, without a
        # generator frame per term
        dxs = [x - mx for x in xs]
        dys = [y - my for y in ys]
        sxx = sum([dx ** 2 for dx in dxs])
        slope = sum([dx * dy for dx, dy in zip(dxs, dys)]) / sxx
        if not slope > 0.0:
            return None
        scatter = sum([(dy - slope * dx) ** 2 for dx, dy in zip(dxs, dys)]) / (n - 2)
        ends = (self.log_friction_var[first] if first < last else lnb_var) + lnb_var
        var = max(scatter / sxx, ends / (xs[-1] - xs[0]) ** 2)
        return GrowthCheck(log_ratio=math.log(slope), log_ratio_var=var / (slope * slope))

    def to_dict(self) -> dict:
        return {"usage_s": list(self.usage_s), "log_friction": list(self.log_friction),
                "log_friction_var": list(self.log_friction_var), "predicted": list(self.predicted),
                "latest": None if self.latest is None else list(self.latest), "spacing_s": self.spacing_s}

    @classmethod
    def from_dict(cls, d: dict) -> "GrowthRecord":
        latest = d["latest"]
        return cls(usage_s=tuple(map(float, d["usage_s"])), log_friction=tuple(map(float, d["log_friction"])),
                   log_friction_var=tuple(map(float, d["log_friction_var"])),
                   predicted=tuple(map(float, d["predicted"])),
                   latest=None if latest is None else tuple(float(v) for v in latest),
                   spacing_s=float(d["spacing_s"]))


def checked_factor(factor: float, check: GrowthCheck | None, relative_spread: float | None,
                   interval_scale: float) -> float:
    """The calibration ``factor`` widened so that the 90% interval also holds the offset the
    growth check found: the check's |ln ratio| beyond its own noise is a relative error of the
    wear rate ahead, so of the RUL, that every forecast shares; it joins the modelled spread
    (``relative_spread`` of the remaining life, before the factor, times ``interval_scale``) in
    quadrature as a 90% half-width. Bounded by ``MAX_FACTOR``."""
    if check is None or relative_spread is None or not relative_spread > 0.0:
        return factor
    offset = math.sqrt(max(check.log_ratio**2 - check.log_ratio_var, 0.0))
    return min(math.hypot(factor, offset / (Z90 * interval_scale * relative_spread)), MAX_FACTOR)
