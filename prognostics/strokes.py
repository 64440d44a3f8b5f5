"""Friction from full-voltage strokes: a slow-time-scale check on the filter's friction.

While the positioner drives the motor at full voltage (the valve is outside its deadband and
the set-point has not changed for several mechanical time constants), the valve runs at its
steady speed, and eq. 18 gives the lumped friction from that speed alone:
omega_ss = K Vu / (K^2 + b_l R0), so b_l = (K Vu / omega_ss - K^2) / R0, exactly, whatever share
of the damage is friction or resistance (b_l = b R / R0 keeps the steady speed).

The filter's friction also answers to the accelerations and coasts at the ends of each
stroke, where the lumped model is not exact once the resistance has grown (its time
constant is J R0 / (K^2 + b R) against the valve's J R / (K^2 + b R)), and near end of life a
bias of a fraction of a percent in b is a large share of the remaining life. The plateau
speed of each run, measured from the position samples at its ends, gives one look at
ln(b_plateau / b_filter); their recency-weighted mean is the correction the prediction
applies to the filter's friction, and its standard error joins the friction's spread.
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
# shortest plateau measured, s, and its fewest samples
MIN_PLATEAU_S = 1.0
MIN_PLATEAU_SAMPLES = 4
# runs needed before the correction is used
MIN_RUNS = 20


@dataclass(frozen=True, slots=True)
class StrokeState:
    """The open run and the sums of ln(b_plateau / b_filter) over closed ones.

    Each closed run weighs (its plateau's duration)^2 (the speed's precision) times the usage
    time at which it ended squared, so recent runs count most, with a memory that is a fixed
    share of the record (as the growth share's)."""

    run_setpoint_rad: float = math.nan  # the set-point of the run under way
    run_start_t: float = math.nan  # when it took effect
    open: bool = False  # a plateau is being measured
    t0: float = 0.0  # its first sample: time, position (deg)
    y0_deg: float = 0.0
    t1: float = 0.0  # then its last three samples (time, position, filter friction, usage time):
    # the one two before the latest is the plateau's end if it closes now
    y1_deg: float = 0.0
    b1: float = 0.0
    u1: float = 0.0  # usage time there
    t2: float = 0.0  # the sample before the latest
    y2_deg: float = 0.0
    b2: float = 0.0
    u2: float = 0.0
    t3: float = 0.0  # the latest
    y3_deg: float = 0.0
    b3: float = 0.0
    u3: float = 0.0
    samples: int = 0  # in the open plateau
    runs: int = 0
    sum_w: float = 0.0
    sum_w2: float = 0.0
    sum_wx: float = 0.0
    sum_wxx: float = 0.0

    def to_dict(self) -> dict:
        """JSON-ready: a NaN (no run under way) is None (``v != v`` holds for NaN alone)."""
        values = (getattr(self, name) for name in self.__slots__)
        return {name: (None if v != v else v) for name, v in zip(self.__slots__, values)}

    @classmethod
    def from_dict(cls, d: dict) -> "StrokeState":
        out = {k: (math.nan if v is None else float(v)) for k, v in d.items()}
        for name, kind in _NOT_FLOAT:
            if name in d:
                out[name] = kind(d[name])
        return cls(**out)


_NOT_FLOAT = (("open", bool), ("runs", int), ("samples", int))


@dataclass(frozen=True, slots=True)
class FrictionCorrection:
    """ln(b_plateau / b_filter): recency-weighted mean and the variance of that mean."""

    log_ratio: float
    log_ratio_var: float
    runs: int


@njit(cache=True)
def _close(t0, y0, t1, y1, b1, u1, count, k, vu, r, acc):
    """Record a finished plateau into acc = [runs, sum_w, sum_w2, sum_wx, sum_wxx]."""
    duration = t1 - t0
    if duration < MIN_PLATEAU_S or count < MIN_PLATEAU_SAMPLES:
        return
    omega = abs(y1 - y0) / duration / DEG_PER_RAD
    if not omega > 0.0 or not b1 > 0.0:
        return
    b_plateau = (k * vu / omega - k * k) / r
    if not b_plateau > 0.0:
        return
    x = math.log(b_plateau / b1)
    w = duration * duration * max(u1, 1e-9) ** 2
    acc[0] += 1.0
    acc[1] += w
    acc[2] += w * w
    acc[3] += w * x
    acc[4] += w * x * x


@njit(cache=True)
def _scan(sp_prev, run_sp, run_t, is_open, w, count, t, theta_d, y_deg, b, usage, dt, settle_s, margin_deg, k, vu,
          r, acc):
    """The run detector over one batch. ``w`` holds the open plateau: its first sample's
    time and position, then (t, y, b, usage) of its last three samples, oldest first (14 values); it is
    updated in place. Returns the run's state at the batch's end.

    A plateau ends at the first sample back inside the margin; its measured end is the sample
    two before the last one outside it: the last ones are outside partly because their noise
    put them there, and ending on them would shorten the stroke measured."""
    for i in range(t.shape[0]):
        if dt[i] == 0.0:  # the first sample ever, or after a gap: no run spans it
            if is_open:
                _close(w[0], w[1], w[2], w[3], w[4], w[5], count - 2, k, vu, r, acc)
            is_open = False
            run_sp = math.nan
            sp_prev = theta_d[i]
            continue
        sp = sp_prev  # the set-point in effect over (t[i-1], t[i]]
        if not sp == run_sp:
            if is_open:
                _close(w[0], w[1], w[2], w[3], w[4], w[5], count - 2, k, vu, r, acc)
            is_open = False
            run_sp = sp
            run_t = t[i] - dt[i]  # it took effect at the previous sample
        far = abs(sp * DEG_PER_RAD - y_deg[i]) > margin_deg
        if far and t[i] - run_t >= settle_s:
            if not is_open:
                is_open = True
                w[0] = t[i]
                w[1] = y_deg[i]
                count = 0
            for j in range(2, 10):  # the last three samples move down one place
                w[j] = w[j + 4]
            w[10] = t[i]
            w[11] = y_deg[i]
            w[12] = b[i]
            w[13] = usage[i]
            count += 1
        elif is_open:
            _close(w[0], w[1], w[2], w[3], w[4], w[5], count - 2, k, vu, r, acc)
            is_open = False
        sp_prev = theta_d[i]
    return run_sp, run_t, is_open, count


def update_strokes(state: StrokeState, params: ValveParams, setpoint_before_rad: float,
                   t_s: np.ndarray, setpoint_rad: np.ndarray, position_deg: np.ndarray, friction: np.ndarray,
                   usage_s: np.ndarray, usage_dt_s: np.ndarray) -> StrokeState:
    """Add a batch: times (n,), the set-point logged at each sample (rad), measured positions
    (deg), the filter's friction after each sample, cumulative usage time and the usage time
    ending at each sample (0 at the first sample and after a gap). ``setpoint_before_rad`` is
    the set-point in effect before the batch's first sample. Any split into batches gives the
    same state."""
    tau = params.inertia / (params.friction + params.motor_constant**2 / params.resistance)
    margin_deg = math.degrees(params.deadband) + MARGIN_NOISE_STD * params.position_noise
    acc = np.array([state.runs, state.sum_w, state.sum_w2, state.sum_wx, state.sum_wxx], dtype=np.float64)
    w = np.array([state.t0, state.y0_deg, state.t1, state.y1_deg, state.b1, state.u1, state.t2, state.y2_deg,
                  state.b2, state.u2, state.t3, state.y3_deg, state.b3, state.u3], dtype=np.float64)
    run_sp, run_t, is_open, count = _scan(
        float(setpoint_before_rad), state.run_setpoint_rad, state.run_start_t, state.open, w, state.samples, t_s,
        setpoint_rad, position_deg, friction, usage_s, usage_dt_s, SETTLE_TIME_CONSTANTS * tau, margin_deg,
        params.motor_constant, params.supply_voltage, params.resistance, acc)
    return StrokeState(run_setpoint_rad=float(run_sp), run_start_t=float(run_t), open=bool(is_open),
                       t0=float(w[0]), y0_deg=float(w[1]), t1=float(w[2]), y1_deg=float(w[3]), b1=float(w[4]),
                       u1=float(w[5]), t2=float(w[6]), y2_deg=float(w[7]), b2=float(w[8]), u2=float(w[9]),
                       t3=float(w[10]), y3_deg=float(w[11]), b3=float(w[12]), u3=float(w[13]), samples=int(count),
                       runs=int(acc[0]), sum_w=float(acc[1]), sum_w2=float(acc[2]), sum_wx=float(acc[3]),
                       sum_wxx=float(acc[4]))


def friction_correction(state: StrokeState) -> FrictionCorrection | None:
    """The correction once ``MIN_RUNS`` plateaus have been measured (None before)."""
    if state.runs < MIN_RUNS or not state.sum_w > 0.0:
        return None
    mean = state.sum_wx / state.sum_w
    var = max(state.sum_wxx / state.sum_w - mean * mean, 0.0)
    effective = state.sum_w * state.sum_w / state.sum_w2  # runs the weights amount to
    return FrictionCorrection(log_ratio=mean, log_ratio_var=var / max(effective - 1.0, 1.0), runs=state.runs)
