"""Friction from full-voltage runs (prognostics.strokes) against the simulator's truth."""

import math
from dataclasses import replace

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from prognostics import ValveParams
from prognostics.simulate import Scenario, simulate
from prognostics.strokes import (
    LINE_POWERS,
    MAX_STANDARD_ERROR,
    MIN_RUNS,
    RECENT,
    StrokeState,
    _left_off,
    friction_correction,
    plateau_friction,
    update_strokes,
)
from prognostics.valve import FULL_STROKE_RAD, command_to_setpoint_rad

P = ValveParams(position_noise=0.05)
# a fast valve (a 90-degree stroke in 1.3 s, mechanical time constant 0.05 s) as a 0.5 s logger
# sees it: a stroke holds at most two or three samples at full speed
FAST = ValveParams(inertia=0.0272, motor_constant=0.1227, resistance=9.87, friction=0.504, supply_voltage=48.0,
                   deadband=0.0195, min_steady_speed=0.47, position_noise=0.13)


def _inputs(params: ValveParams, seconds: float = 1200.0, seed: int = 4, period_s: float = 0.1,
            wear: tuple[float, float] = (0.0, 0.0)):
    """A valve (by default one that does not wear), streamed as the estimate streams it to the
    detector; with the simulation's truth."""
    sim = simulate(Scenario("plateaus", *wear, 0.8, duration_s=seconds, sample_period_s=period_s,
                            max_substep_s=min(0.01, period_s)), params, rng=np.random.default_rng(seed))
    tel = sim.telemetry
    setpoint = np.clip(command_to_setpoint_rad(tel.command_ma), 0.0, FULL_STROKE_RAD)
    dt = np.diff(tel.t_s, prepend=tel.t_s[0])
    dt[0] = 0.0
    return (tel.t_s, setpoint, tel.position_deg, np.cumsum(dt), dt), sim.truth


def _scan(detector: ValveParams, inputs, cuts=()) -> StrokeState:
    t, sp, y, usage, dt = inputs
    state = StrokeState()
    bounds = [0, *sorted(set(cuts)), t.size]
    for a, b in zip(bounds[:-1], bounds[1:]):
        if a == b:
            continue
        before = sp[a] if a == 0 else sp[a - 1]
        state = update_strokes(state, detector, before, t[a:b], sp[a:b], y[a:b], usage[a:b], dt[a:b])
    return state


def _error_over_seeds(detector: ValveParams, true: ValveParams, seeds, **kw) -> tuple[float, float]:
    """Mean error of ln b_l at the record's end against the truth over independent records, and
    the standard error of that mean from the variances the detector reports."""
    errors, variances = [], []
    for seed in seeds:
        inputs, _ = _inputs(true, seed=seed, **kw)
        c = friction_correction(_scan(detector, inputs), 1.0, float(inputs[3][-1]))
        errors.append(c.log_ratio - math.log(true.friction * true.resistance / detector.resistance))
        variances.append(c.log_ratio_var)
    return float(np.mean(errors)), math.sqrt(sum(variances)) / len(seeds)


@pytest.mark.parametrize("params, period_s, seconds", [
    (P, 0.1, 1200.0), (ValveParams(friction=2.0, min_steady_speed=0.1, position_noise=0.4), 0.1, 1200.0),
    (FAST, 0.5, 4000.0)], ids=["quiet-sensor", "slow-valve-noisy-sensor", "fast-valve-slow-logger"])
def test_plateau_speed_gives_the_valve_friction(params, period_s, seconds):
    """Unbiased also where the sensor noise is a third of a sample's travel (the samples its
    noise could have kept outside the margin are left off a plateau's end) and where a stroke
    holds only two samples at full speed."""
    inputs, _ = _inputs(params, period_s=period_s, seconds=seconds)
    state = _scan(params, inputs)
    c = friction_correction(state, params.friction, float(inputs[3][-1]))
    assert state.runs >= MIN_RUNS
    assert abs(c.log_ratio) < 4.0 * math.sqrt(c.log_ratio_var) and c.log_ratio_var < MAX_STANDARD_ERROR**2
    mean, se = _error_over_seeds(params, params, range(10, 16), period_s=period_s, seconds=seconds)
    assert abs(mean) < max(3.0 * se, 5e-4)


def test_plateau_speed_gives_the_lumped_friction_when_the_resistance_has_grown():
    """A motor whose resistance is 30% above the model's: eq. 18's lumped friction b R / R0."""
    mean, se = _error_over_seeds(P, replace(P, resistance=1.3 * P.resistance), range(20, 26))
    assert abs(mean) < max(3.0 * se, 1e-3)


def test_the_line_follows_the_friction_where_the_valve_is_now():
    """Resistance wear grows the lumped friction by a third over the record: the line of the
    runs against usage gives it at the record's end."""
    inputs, truth = _inputs(P, seconds=2400.0, wear=(0.0, 3e-5))
    state = _scan(P, inputs)
    now = float(np.log(truth.lumped_friction[-1]))
    assert now - math.log(P.friction) > 0.25
    value, var = plateau_friction(state, float(inputs[3][-1]))
    assert abs(value - now) < 4.0 * math.sqrt(var) and var < MAX_STANDARD_ERROR**2


def test_a_fast_valve_on_a_slow_logger_measures_runs_from_its_first_minutes():
    """Strokes of two or three samples at full speed count (a 1 s, 4-sample plateau seldom comes)."""
    inputs, _ = _inputs(FAST, seconds=300.0, period_s=0.5)
    assert _scan(FAST, inputs).runs >= 15


def test_the_end_samples_left_off_follow_the_noise_against_the_travel_per_sample():
    assert _left_off(0.005) == 0  # 0.5 s logger, fast valve: the last sample's noise is negligible
    assert _left_off(0.1) == 1
    assert _left_off(0.7) == 3
    assert _left_off(10.0) == RECENT


def test_nothing_is_measured_before_enough_runs():
    inputs, _ = _inputs(P, seconds=6.0)
    state = _scan(P, inputs)
    assert state.runs < MIN_RUNS and friction_correction(state, 1.0, 6.0) is None
    assert friction_correction(StrokeState(), 1.0, 100.0) is None


def test_an_imprecise_line_is_not_used():
    """The correction waits for its standard error, not for a count of runs: the short memory's
    line where it is precise enough, else the long one's, else none."""
    inputs, _ = _inputs(ValveParams(friction=2.0, min_steady_speed=0.1, position_noise=0.4), seconds=1200.0)
    t = inputs[0]
    noisy = ValveParams(friction=2.0, min_steady_speed=0.1, position_noise=0.4)
    for k in range(200, t.size, 200):
        state = _scan(noisy, tuple(a[:k] for a in inputs))
        u = float(inputs[3][k - 1])
        lines = [plateau_friction(state, u, m) for m in range(len(LINE_POWERS))]
        usable = [line for line in lines if line is not None and line[1] <= MAX_STANDARD_ERROR**2]
        c = friction_correction(state, 2.0, u)
        if state.runs >= MIN_RUNS:
            assert (c is None) == (not usable)
            if c is not None:
                assert c.log_ratio == pytest.approx(usable[0][0] - math.log(2.0))


@settings(max_examples=10, deadline=None)
@given(cuts=st.lists(st.integers(1, 5999), max_size=8))
def test_any_split_into_batches_gives_the_same_state(cuts):
    inputs, _ = _inputs(P, seconds=600.0)
    whole = _scan(P, inputs)
    pieces = _scan(P, inputs, cuts)
    for name in StrokeState.__slots__:
        a, b = getattr(whole, name), getattr(pieces, name)
        if name in ("recent", "lines"):
            assert b == pytest.approx(a, rel=1e-9, abs=1e-12), name
        elif isinstance(a, float) and math.isnan(a):
            assert math.isnan(b), name
        else:
            assert b == pytest.approx(a, rel=1e-9, abs=1e-12), name


@settings(max_examples=10, deadline=None)
@given(cuts=st.lists(st.integers(1, 599), max_size=8))
def test_any_split_into_batches_gives_the_same_state_on_a_slow_logger(cuts):
    inputs, _ = _inputs(FAST, seconds=300.0, period_s=0.5)
    whole = _scan(FAST, inputs)
    pieces = _scan(FAST, inputs, cuts)
    assert whole.runs == pieces.runs and whole.runs > 0
    assert pieces.lines == pytest.approx(whole.lines, rel=1e-9, abs=1e-300)
    for name in ("t0", "fit_tt", "samples", "open"):
        assert getattr(pieces, name) == pytest.approx(getattr(whole, name), rel=1e-9, abs=1e-12), name


def test_a_gap_ends_the_plateau_under_way():
    (t, sp, y, usage, dt), _ = _inputs(P, seconds=300.0)
    # a sample well inside a plateau: the open one has lasted more than a second by then
    k = next(i for i in range(100, t.size)
             if (s := _scan(P, (t[:i], sp[:i], y[:i], usage[:i], dt[:i]))).open and t[i - 1] - s.t0 > 1.5)
    before = _scan(P, (t[:k], sp[:k], y[:k], usage[:k], dt[:k]))
    gap = dt.copy()
    gap[k] = 0.0  # the logger was away before sample k
    after = _scan(P, (t[:k + 1], sp[:k + 1], y[:k + 1], usage[:k + 1], gap[:k + 1]))
    assert not after.open and after.runs == before.runs + 1
    assert math.isnan(after.run_setpoint_rad)
    # without the gap the same plateau is still being measured
    assert _scan(P, (t[:k + 1], sp[:k + 1], y[:k + 1], usage[:k + 1], dt[:k + 1])).open


def test_state_round_trips_through_a_dict():
    import json

    inputs, _ = _inputs(P, seconds=300.0)
    state = _scan(P, inputs, cuts=[1234])
    again = StrokeState.from_dict(json.loads(json.dumps(state.to_dict())))
    for name in StrokeState.__slots__:
        a, b = getattr(state, name), getattr(again, name)
        assert (math.isnan(a) and math.isnan(b)) if isinstance(a, float) and math.isnan(a) else a == b, name
    assert StrokeState.from_dict(StrokeState().to_dict()).open is False


def _recorded(usage_s, log_b, var) -> StrokeState:
    """The state after runs ln b_plateau = ``log_b`` (variance ``var``) at ``usage_s``."""
    from prognostics.strokes import _record_run

    acc = np.zeros(2 + len(StrokeState().lines))
    acc[-1] = StrokeState().recency_ref
    for u, y in zip(usage_s, log_b):
        _record_run(acc, u, y, var)
    return StrokeState(runs=int(acc[0]), lines=tuple(acc[1:-1]), recency_ref=float(acc[-1]))


def test_a_life_of_twenty_thousand_usage_hours_keeps_its_line():
    """The recency weights are (v / reference)^36: a valve whose life runs to 20,000 usage hours
    (a few a day for decades) would overflow them without the moving reference. The same runs
    on a 2,000 times longer clock give the same line (it is affine in usage), read at the same
    share of the record."""
    rng = np.random.default_rng(5)
    u = np.sort(rng.uniform(0.2, 10.0, 300)) * 3600.0  # a 10 h record
    y = math.log(1.5) + 0.02 * u / u[-1] + rng.normal(0.0, 1e-3, u.size)
    short, long = _recorded(u, y, 1e-6), _recorded(2000.0 * u, y, 1e-6)
    assert all(math.isfinite(v) for v in long.lines) and long.recency_ref > 1e4
    for memory in (0, 1):
        a, b = plateau_friction(short, u[-1], memory), plateau_friction(long, 2000.0 * u[-1], memory)
        assert b[0] == pytest.approx(a[0], rel=1e-9) and b[1] == pytest.approx(a[1], rel=1e-6)
    assert StrokeState.from_dict(long.to_dict()) == long


def test_the_long_memory_stands_in_where_the_short_one_holds_too_few_runs():
    """A few runs spread over the record: the 1/9 share's line is precise enough before the
    1/37 share's is (runs are recorded as measured, ln b_plateau and its variance)."""
    from prognostics.strokes import _record_run

    state = _recorded(np.linspace(100.0, 1000.0, 40), np.full(40, math.log(1.5)), 5e-5)
    short, long = plateau_friction(state, 1000.0, 0), plateau_friction(state, 1000.0, 1)
    assert long[1] <= MAX_STANDARD_ERROR**2 < short[1]
    c = friction_correction(state, 1.0, 1000.0)
    assert c.log_ratio == pytest.approx(math.log(1.5)) and c.log_ratio_var == long[1]


def test_a_state_stored_before_the_plateaus_were_fitted_starts_over():
    old = {"run_setpoint_rad": None, "run_start_t": None, "open": False, "t0": 0.0, "y0_deg": 0.0, "t1": 0.0,
           "y1_deg": 0.0, "b1": 0.0, "u1": 0.0, "samples": 0, "runs": 25, "sum_w": 1.0, "sum_w2": 1.0,
           "sum_wx": 0.01, "sum_wxx": 1e-4}
    assert StrokeState.from_dict(old) == StrokeState()


def _update_strokes_reference(state, params, setpoint_before_rad, t_s, setpoint_rad, position_deg, usage_s,
                              usage_dt_s) -> StrokeState:
    """``update_strokes`` as it was, each field read back from its array one by one."""
    from prognostics.strokes import MARGIN_NOISE_STD, SETTLE_TIME_CONSTANTS, _scan as scan
    tau = params.inertia / (params.friction + params.motor_constant**2 / params.resistance)
    margin_deg = math.degrees(params.deadband) + MARGIN_NOISE_STD * params.position_noise
    acc = np.array([state.runs, *state.lines, state.recency_ref], dtype=np.float64)
    w = np.array([state.t0, state.y0_deg, state.fit_n, state.fit_t, state.fit_y, state.fit_tt, state.fit_ty,
                  state.fit_u, *state.recent], dtype=np.float64)
    run_sp, run_t, is_open, count = scan(
        float(setpoint_before_rad), state.run_setpoint_rad, state.run_start_t, state.open, w, state.samples, t_s,
        setpoint_rad, position_deg, usage_s, usage_dt_s, SETTLE_TIME_CONSTANTS * tau, margin_deg,
        params.position_noise, params.motor_constant, params.supply_voltage, params.resistance, acc)
    return StrokeState(run_setpoint_rad=float(run_sp), run_start_t=float(run_t), open=bool(is_open),
                       t0=float(w[0]), y0_deg=float(w[1]), fit_n=int(w[2]), fit_t=float(w[3]), fit_y=float(w[4]),
                       fit_tt=float(w[5]), fit_ty=float(w[6]), fit_u=float(w[7]),
                       recent=tuple(w[8:].tolist()), samples=int(count), runs=int(acc[0]),
                       lines=tuple(acc[1:-1].tolist()), recency_ref=float(acc[-1]))


_ORACLE_INPUTS = {}


@settings(max_examples=40, deadline=None)
@given(cuts=st.lists(st.integers(1, 11_999), max_size=40), fast=st.booleans())
def test_update_strokes_equals_its_reference_bit_for_bit(cuts, fast):
    params, period = (FAST, 0.5) if fast else (P, 0.1)
    if fast not in _ORACLE_INPUTS:
        _ORACLE_INPUTS[fast] = _inputs(params, seconds=1200.0 if not fast else 6000.0, period_s=period)[0]
    t, sp, y, usage, dt = _ORACLE_INPUTS[fast]
    state = ref = StrokeState()
    bounds = [0, *sorted(c for c in set(cuts) if c < t.size), t.size]
    for a, b in zip(bounds[:-1], bounds[1:]):
        before = sp[a] if a == 0 else sp[a - 1]
        args = (t[a:b], sp[a:b], y[a:b], usage[a:b], dt[a:b])
        state = update_strokes(state, params, before, *args)
        ref = _update_strokes_reference(ref, params, before, *args)
        assert type(state) is type(ref) and repr(state) == repr(ref)
        assert all(type(getattr(state, f)) is type(getattr(ref, f)) for f in StrokeState.__slots__)
    assert state.runs > MIN_RUNS
