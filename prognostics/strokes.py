"""Friction from full-voltage strokes: a slow-time-scale check on the filter's friction.

While the positioner drives the motor at full voltage (the valve is outside its deadband and
the set-point has not changed for several mechanical time constants), the valve runs at its
steady speed, and eq. 18 gives the lumped friction from that speed alone:
omega_ss = K Vu / (K^2 + b_l R0), so b_l = (K Vu / omega_ss - K^2) / R0, exactly, whatever share
of the damage is friction or resistance (b_l = b R / R0 keeps the steady speed).

The filter's friction also answers to the accelerations and coasts at the ends of each
stroke, where the lumped model is not exact once the resistance has grown (its time
constant is J R0 / (K^2 + b R) against the valve's J R / (K^2 + b R)), and near end of life a
bias of a fraction of a percent in b is a large share of the remaining life. Each run's
plateau speed, the least-squares slope of its position samples, gives ln b_plateau with a
variance that follows from the sensor's noise; a weighted line of ln b_plateau against usage
time, recent runs weighted most, gives the lumped friction where the valve is now, and the
prediction starts from it instead of the filter's (whose error wanders over a few percent of
the life, faster than a long average of the runs against it could follow). What a run needs
is the valve's own: two samples at full speed after its start-up transient (a fast valve's
stroke may hold no more), and its end samples whose own noise could have kept them outside
the margin left off, by how far the valve travels per sample against that noise.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from prognostics.valve import DEG_PER_RAD, ValveParams

# a run counts once the set-point has held this many mechanical time constants (e^-6 of the
# start-up transient is left) ...
SETTLE_TIME_CONSTANTS = 6.0
# ... while every sample in it lies this many sensor standard deviations outside the deadband
MARGIN_NOISE_STD = 3.0
# fewest samples a plateau's slope is taken over
MIN_PLATEAU_SAMPLES = 2
# A plateau's last samples outside the margin may be there by their own noise: as many of
# them are left off its end as leave an expected bias on the end position below END_BIAS of
# one sample's travel s (sigma^2 / s with none left off, about sigma phi(m s / sigma) with m
# left off), at most RECENT.
END_BIAS = 1e-4
RECENT = 4
# A run at usage u weighs its precision times (u / U)^p at usage U, for each power p here: a
# line's memory is about a 1/(p + 1) share of the record. The correction comes from the
# shortest memory precise enough: 1/37 of the record (a few percent of the life, the time
# scale the filter's error wanders on; its curvature bias stays below its noise), or, where
# that holds too few runs, 1/9.
LINE_POWERS = (36.0, 8.0)
_LINE_SUMS = 10
USAGE_UNIT_S = 3600.0  # usage in the sums, in this unit
# the correction is used once its standard error (in ln b) is this small, over this many runs
MAX_STANDARD_ERROR = 0.005
MIN_RUNS = 3


@dataclass(frozen=True, slots=True)
class StrokeState:
    """The open run and the weighted sums of the line of ln b_plateau against usage.

    The open plateau is held as least-squares sums of its samples (time and position from its
    first sample) but for its latest ``RECENT``, kept as they are (``recent``: time, position
    and usage time of each, oldest first) until it is known how many its end leaves off. Each
    closed run at usage v (in ``USAGE_UNIT_S``) weighs w = r / var(ln b_plateau) in each line,
    r = v^p its recency; the sums hold w times 1, v, v^2, y, v y, y^2 (y = ln b_plateau), w r
    times 1, v, v^2 (the line's variance from the sensor's noise), and r."""

    run_setpoint_rad: float = math.nan  # the set-point of the run under way
    run_start_t: float = math.nan  # when it took effect
    open: bool = False  # a plateau is being measured
    t0: float = 0.0  # its first sample: time, position (deg)
    y0_deg: float = 0.0
    fit_n: int = 0  # its samples in the sums below
    fit_t: float = 0.0  # sums of t - t0, y - y0, (t - t0)^2, (t - t0)(y - y0)
    fit_y: float = 0.0
    fit_tt: float = 0.0
    fit_ty: float = 0.0
    fit_u: float = 0.0  # usage time at the last sample in the sums
    recent: tuple[float, ...] = (0.0,) * (3 * RECENT)  # the plateau's latest samples, oldest first
    samples: int = 0  # in the open plateau
    runs: int = 0
    # per memory (``LINE_POWERS``), the sums of w, w v, w v^2, w y, w v y, w y^2, w r, w r v,
    # w r v^2 and r
    lines: tuple[float, ...] = (0.0,) * (_LINE_SUMS * len(LINE_POWERS))
    # the usage v (in USAGE_UNIT_S) the runs' recency (v / recency_ref)^p is relative to: it moves
    # up to v when a run's v passes twice it, the sums rescaled with it (exactly: the line and its
    # variance are homogeneous in the recency), so the weights stay within 2^p of 1 however long
    # the life
    recency_ref: float = 1.0

    def to_dict(self) -> dict:
        """JSON-ready: a NaN (no run under way) is None (``v != v`` holds for NaN alone)."""
        out = {name: (None if v != v else v) for name in _SCALARS for v in (getattr(self, name),)}
        out["recent"] = list(self.recent)
        out["lines"] = list(self.lines)
        return out

    @classmethod
    def from_dict(cls, d: dict) -> "StrokeState":
        """The stored form back; one stored before the plateaus were fitted (no ``recent`` and
        ``lines`` of these lengths) starts over, as for a valve that has sent nothing yet."""
        if len(d.get("recent", ())) != 3 * RECENT or len(d.get("lines", ())) != _LINE_SUMS * len(LINE_POWERS):
            return cls()
        if d.keys() == _FIELDS:  # every field, as to_dict writes them: no per-key dispatch
            return cls(*[_stored_float(d[name]) if kind is None else kind(d[name]) for name, kind in _KINDS])
        out = {k: _stored_float(v) for k, v in d.items() if k not in _TUPLES}
        for name, kind in _NOT_FLOAT:
            out[name] = kind(d[name])
        return cls(**out, **{name: _float_tuple(d[name]) for name in _TUPLES})


_NOT_FLOAT = (("open", bool), ("runs", int), ("samples", int), ("fit_n", int))
_TUPLES = ("recent", "lines")
_SCALARS = tuple(name for name in StrokeState.__slots__ if name not in _TUPLES)
_FIELDS = frozenset(StrokeState.__slots__)


def _stored_float(v) -> float:
    return math.nan if v is None else float(v)


def _float_tuple(values) -> tuple[float, ...]:
    return tuple(map(float, values))


# per field in order, how its stored value is read back (None: a float, None for NaN)
_KINDS = tuple((name, dict(_NOT_FLOAT).get(name, _float_tuple if name in _TUPLES else None))
               for name in StrokeState.__slots__)


@dataclass(frozen=True, slots=True)
class FrictionCorrection:
    """ln(b_plateau / b_filter) where the valve is now, and its variance."""

    log_ratio: float
    log_ratio_var: float
    runs: int


@njit(cache=True)
def _left_off(noise_to_travel):
    """Samples left off a plateau's end, from the sensor's noise over one sample's travel."""
    q = noise_to_travel
    if q * q <= END_BIAS:
        return 0
    m = 1
    while m < RECENT and q * math.exp(-0.5 * (m / q) ** 2) / math.sqrt(2.0 * math.pi) > END_BIAS:
        m += 1
    return m


@njit(cache=True)
def _with_held(w, first, last):
    """The open plateau's least-squares sums (n, S_t, S_y, S_tt, S_ty) with its held samples
    ``first``..``last - 1`` added, and the usage time at the last one added."""
    n, st, sy, stt, sty = w[2], w[3], w[4], w[5], w[6]
    u_end = w[7]
    for j in range(first, last):
        tj = w[8 + 3 * j] - w[0]
        yj = w[9 + 3 * j] - w[1]
        n += 1.0
        st += tj
        sy += yj
        stt += tj * tj
        sty += tj * yj
        u_end = w[10 + 3 * j]
    return n, st, sy, stt, sty, u_end


@njit(cache=True)
def _close(w, count, noise_deg, k, vu, r, acc):
    """Record a finished plateau into acc (runs, ``StrokeState.lines``, the recency reference).

    ``w`` holds the plateau as ``_scan`` keeps it; ``count`` is its number of samples."""
    held = min(count, RECENT)  # its latest samples, not yet in the sums
    first = RECENT - held
    # the slope over all of them gives the travel per sample
    n, st, sy, stt, sty, _ = _with_held(w, first, RECENT)
    span = w[8 + 3 * (RECENT - 1)] - w[0]
    den = n * stt - st * st
    if n < 2.0 or not span > 0.0 or not den > 0.0:
        return
    travel = abs((n * sty - st * sy) / den) * span / (n - 1.0)  # deg per sample
    m = _left_off(noise_deg / travel) if travel > 0.0 else RECENT
    if m > held:
        return
    n, st, sy, stt, sty, u_end = _with_held(w, first, RECENT - m)
    den = n * stt - st * st
    if n < MIN_PLATEAU_SAMPLES or not den > 0.0:
        return
    slope = (n * sty - st * sy) / den  # deg/s
    omega = abs(slope) / DEG_PER_RAD
    if not omega > 0.0:
        return
    b_plateau = (k * vu / omega - k * k) / r
    if not b_plateau > 0.0:
        return
    y = math.log(b_plateau)
    # var(ln omega) = sigma^2 / (S_tt slope^2) for the least-squares slope (S_tt = den / n), and
    # d ln b / d ln omega = -1 / (1 - K omega / Vu) (eq. 18)
    gain = 1.0 / (1.0 - k * omega / vu)
    _record_run(acc, u_end, y, gain * gain * noise_deg * noise_deg * n / (den * slope * slope))


@njit(cache=True)
def _record_run(acc, usage_s, log_b, var):
    """Add one run, ln b_plateau = ``log_b`` with variance ``var`` measured at usage ``usage_s``,
    to acc (runs, then ``StrokeState.lines``, then the recency reference)."""
    v = usage_s / USAGE_UNIT_S
    y = log_b
    acc[0] += 1.0
    ref = acc[-1]
    if v > 2.0 * ref:  # the reference moves up to v: every sum scales with the recency it holds
        for k in range(len(LINE_POWERS)):
            f = (ref / v) ** LINE_POWERS[k]
            a = 1 + _LINE_SUMS * k
            for j in range(6):
                acc[a + j] *= f
            for j in range(6, 9):  # w r: the recency squared
                acc[a + j] *= f * f
            acc[a + 9] *= f
        ref = v
        acc[-1] = ref
    for k in range(len(LINE_POWERS)):
        rec = (v / ref) ** LINE_POWERS[k]
        wt = rec / var
        a = 1 + _LINE_SUMS * k
        acc[a] += wt
        acc[a + 1] += wt * v
        acc[a + 2] += wt * v * v
        acc[a + 3] += wt * y
        acc[a + 4] += wt * v * y
        acc[a + 5] += wt * y * y
        acc[a + 6] += wt * rec
        acc[a + 7] += wt * rec * v
        acc[a + 8] += wt * rec * v * v
        acc[a + 9] += rec


@njit(cache=True)
def _scan(sp_prev, run_sp, run_t, is_open, w, count, t, theta_d, y_deg, usage, dt, settle_s, margin_deg, noise_deg,
          k, vu, r, acc):
    """The run detector over one batch. ``w`` holds the open plateau, updated in place: its
    first sample's time and position, its least-squares sums (n, t, y, tt, ty) and the usage
    time of the last sample in them (8 values), then (t, y, usage) of its latest ``RECENT``
    samples, oldest first. Returns the run's state at the batch's end.

    A plateau ends at the first sample back inside the margin (or when the set-point changes
    or the log has a gap); ``_close`` decides how many of its last samples it leaves off."""
    last = 8 + 3 * (RECENT - 1)
    for i in range(t.shape[0]):
        if dt[i] == 0.0:  # the first sample ever, or after a gap: no run spans it
            if is_open:
                _close(w, count, noise_deg, k, vu, r, acc)
            is_open = False
            run_sp = math.nan
            sp_prev = theta_d[i]
            continue
        sp = sp_prev  # the set-point in effect over (t[i-1], t[i]]
        if not sp == run_sp:
            if is_open:
                _close(w, count, noise_deg, k, vu, r, acc)
            is_open = False
            run_sp = sp
            run_t = t[i] - dt[i]  # it took effect at the previous sample
        far = abs(sp * DEG_PER_RAD - y_deg[i]) > margin_deg
        if far and t[i] - run_t >= settle_s:
            if not is_open:
                is_open = True
                w[0] = t[i]
                w[1] = y_deg[i]
                for j in range(2, 8):
                    w[j] = 0.0
                count = 0
            if count >= RECENT:  # the oldest of the latest samples joins the sums
                tj = w[8] - w[0]
                yj = w[9] - w[1]
                w[2] += 1.0
                w[3] += tj
                w[4] += yj
                w[5] += tj * tj
                w[6] += tj * yj
                w[7] = w[10]
            for j in range(8, last):  # the latest samples move down one place
                w[j] = w[j + 3]
            w[last] = t[i]
            w[last + 1] = y_deg[i]
            w[last + 2] = usage[i]
            count += 1
        elif is_open:
            _close(w, count, noise_deg, k, vu, r, acc)
            is_open = False
        sp_prev = theta_d[i]
    return run_sp, run_t, is_open, count


def update_strokes(state: StrokeState, params: ValveParams, setpoint_before_rad: float,
                   t_s: np.ndarray, setpoint_rad: np.ndarray, position_deg: np.ndarray,
                   usage_s: np.ndarray, usage_dt_s: np.ndarray) -> StrokeState:
    """Add a batch: times (n,), the set-point logged at each sample (rad), measured positions
    (deg), cumulative usage time and the usage time ending at each sample (0 at the first
    sample and after a gap). ``setpoint_before_rad`` is the set-point in effect before the
    batch's first sample. Any split into batches gives the same state."""
    tau = params.inertia / (params.friction + params.motor_constant**2 / params.resistance)
    margin_deg = math.degrees(params.deadband) + MARGIN_NOISE_STD * params.position_noise
    acc = np.array([state.runs, *state.lines, state.recency_ref], dtype=np.float64)
    w = np.array([state.t0, state.y0_deg, state.fit_n, state.fit_t, state.fit_y, state.fit_tt, state.fit_ty,
                  state.fit_u, *state.recent], dtype=np.float64)
    run_sp, run_t, is_open, count = _scan(
        float(setpoint_before_rad), state.run_setpoint_rad, state.run_start_t, state.open, w, state.samples, t_s,
        setpoint_rad, position_deg, usage_s, usage_dt_s, SETTLE_TIME_CONSTANTS * tau, margin_deg,
        params.position_noise, params.motor_constant, params.supply_voltage, params.resistance, acc)
    # one tolist() per array: the Python floats float() of each element would give, without
    # a numpy scalar per field
    wl, al = w.tolist(), acc.tolist()
    return StrokeState(run_setpoint_rad=float(run_sp), run_start_t=float(run_t), open=bool(is_open),
                       t0=wl[0], y0_deg=wl[1], fit_n=int(wl[2]), fit_t=wl[3], fit_y=wl[4], fit_tt=wl[5],
                       fit_ty=wl[6], fit_u=wl[7], recent=tuple(wl[8:]), samples=int(count), runs=int(al[0]),
                       lines=tuple(al[1:-1]), recency_ref=al[-1])


def plateau_friction(state: StrokeState, usage_s: float, memory: int = 0) -> tuple[float, float] | None:
    """ln b_l at usage ``usage_s`` from the runs' weighted line of memory ``LINE_POWERS[memory]``,
    and its variance (None while the runs do not fix a line). The variance is the sensor
    noise's, scaled up by the runs' scatter about the line where that is larger."""
    sw, swv, swvv, swy, swvy, swyy, swr, swrv, swrvv, sr = state.lines[_LINE_SUMS * memory:_LINE_SUMS * (memory + 1)]
    if state.runs < 2 or not sw > 0.0:
        return None
    at = usage_s / USAGE_UNIT_S
    # moments about the evaluation point, per unit weight
    m1 = swv / sw - at
    m2 = swvv / sw - 2.0 * at * swv / sw + at * at
    spread = m2 - m1 * m1
    if not spread > 0.0:
        return None
    y0 = swy / sw
    y1 = swvy / sw - at * y0
    value = (m2 * y0 - m1 * y1) / spread
    slope = (y1 - m1 * y0) / spread
    # each run's weight in the value is w (m2 - z m1) / (sw spread), z = v - at; its variance w r
    t0 = swr / sw / sw
    t1 = (swrv / sw - at * swr / sw) / sw
    t2 = (swrvv / sw - 2.0 * at * swrv / sw + at * at * swr / sw) / sw
    var = (m2 * m2 * t0 - 2.0 * m2 * m1 * t1 + m1 * m1 * t2) / (spread * spread)
    # the runs' scatter about the line against the sensor's noise (1 where the noise is all of it)
    scatter = (swyy / sw - value * y0 - slope * y1) * sw / sr if sr > 0.0 else 1.0
    return value, max(var, 0.0) * max(scatter, 1.0)


def friction_correction(state: StrokeState, friction: float, usage_s: float) -> FrictionCorrection | None:
    """ln(b_l / ``friction``) at usage ``usage_s`` from the shortest memory whose line gives it
    to a standard error of ``MAX_STANDARD_ERROR``, once there are ``MIN_RUNS`` runs (None before)."""
    if state.runs < MIN_RUNS or not friction > 0.0:
        return None
    for memory in range(len(LINE_POWERS)):
        line = plateau_friction(state, usage_s, memory)
        if line is not None and 0.0 < line[1] <= MAX_STANDARD_ERROR**2:
            return FrictionCorrection(log_ratio=line[0] - math.log(friction), log_ratio_var=line[1],
                                      runs=state.runs)
    return None
