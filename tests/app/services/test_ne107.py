"""The NE 107 classification (pure): every category with its rule, their priority, and the
travel deviation tracked across batches."""

from __future__ import annotations

import math
from datetime import UTC, datetime, timedelta

import numpy as np
import pytest

from app.services.ne107 import (
    Observation, StatusRules, TravelCheck, TravelState, check_travel, classify, with_staleness,
)
from prognostics.valve import command_to_setpoint_rad, setpoint_to_command_ma

RULES = StatusRules()


def check_travel_reference(state: TravelState, t_s: np.ndarray, command_ma: np.ndarray,
                           position_deg: np.ndarray, deadband_rad: float, rules: StatusRules) -> TravelCheck:
    """Deviation runs of one batch (arrays of shape (n,), t increasing, loop-fault samples
    already removed): a sample deviates when the position is more than
    ``max(travel_deviation_deg, deadband)`` from the commanded set-point (eq. 12). A run lasts
    from its first deviating sample to the first sample back within the limit (or the batch's
    last sample); a run that moved less than ``no_movement_deg`` for ``no_movement_s`` is no
    movement when commanded. Vectorized over the runs: the oracle of ``check_travel``'s
    compiled pass."""
    carried = state.since_t is not None
    if t_s.size == 0:
        return TravelCheck(0.0, False, state)
    limit_deg = max(rules.travel_deviation_deg, math.degrees(deadband_rad))
    deviates = np.abs(np.degrees(command_to_setpoint_rad(command_ma)) - position_deg) > limit_deg
    if not carried and not deviates.any():
        return TravelCheck(0.0, False, TravelState())
    edges = np.diff(deviates.astype(np.int8), prepend=np.int8(1 if carried else 0))
    starts = np.flatnonzero(edges == 1)
    if carried:  # the run under way continues from sample 0 (empty if sample 0 is back in limits)
        starts = np.concatenate(([0], starts))
    ends = np.flatnonzero(edges == -1)  # per run but the last open one: its first sample back in limits
    open_run = bool(deviates[-1])
    t_end = np.concatenate((t_s[ends], [t_s[-1]])) if open_run else t_s[ends]
    t_start = t_s[starts]
    if carried:
        t_start[0] = state.since_t
    durations = t_end - t_start
    # each run's position range: the deviating samples from its start to the next run's start
    masked = np.where(deviates, position_deg, np.nan)
    lo, hi = np.fmin.reduceat(masked, starts), np.fmax.reduceat(masked, starts)
    if carried:
        lo[0], hi[0] = np.fmin(lo[0], state.position_min_deg), np.fmax(hi[0], state.position_max_deg)
    no_movement = bool(np.any((durations >= rules.no_movement_s) & (hi - lo < rules.no_movement_deg)))
    after = TravelState(float(t_start[-1]), float(lo[-1]), float(hi[-1])) if open_run else TravelState()
    return TravelCheck(float(durations.max()), no_movement, after)


def doc(status="tracking", stroke=4.0, limit=8.0, p10=1e7, p05=5e6, p50=2e7, p95=4e7):
    return {"status": status, "stroke_time_s": stroke, "max_stroke_time_s": limit,
            "rul_s": {"mean": p50, "p05": p05, "p10": p10, "p50": p50, "p95": p95}}


def codes(status):
    return [r.code for r in status.reasons]


def test_a_healthy_converged_valve_is_good():
    status = classify(Observation(doc()), RULES)
    assert (status.category, status.reasons, status.rank) == ("good", (), 4)


def test_friction_worn_valve_past_end_of_life_is_failure_even_while_tracking():
    # the estimate is still "tracking" but the stroke takes longer than its limit
    status = classify(Observation(doc(status="tracking", stroke=8.5, limit=8.0, p10=0.0, p05=0.0)), RULES)
    # the lesser conditions still hold, most severe first
    assert status.category == "failure"
    assert codes(status) == ["end_of_life", "stroke_time_warning", "eol_within_horizon"]
    assert status.reasons[0].message == "past end of life: the 90 deg stroke takes 8.5 s, limit 8.0 s"
    assert classify(Observation(doc(status="end_of_life", stroke=7.0)), RULES).category == "failure"
    assert classify(Observation(doc(stroke=None)), RULES).category == "failure"  # never completes a stroke


def test_maintenance_required_from_the_rul_quantile_at_the_confidence():
    # confidence 0.9: P(EOL within 7 days of usage) >= 0.9 <=> RUL p10 <= 604800 s
    assert classify(Observation(doc(p10=604800.0)), RULES).category == "maintenance_required"
    assert classify(Observation(doc(p10=604801.0)), RULES).category == "good"
    # a model's own horizon and confidence (0.5: the p50)
    rules = StatusRules.from_overrides({"planning_horizon_s": 3600.0, "confidence": 0.5})
    assert codes(classify(Observation(doc(p50=3600.0, p10=10.0)), rules)) == ["eol_within_horizon"]
    assert classify(Observation(doc(p50=3601.0, p10=10.0)), rules).category == "good"
    # an unbounded quantile (null) is never within the horizon
    assert classify(Observation(doc(p10=None)), RULES).category == "good"


def test_stroke_time_warning_is_out_of_specification():
    assert codes(classify(Observation(doc(stroke=6.5, limit=8.0)), RULES)) == ["stroke_time_warning"]
    assert classify(Observation(doc(stroke=6.4, limit=8.0)), RULES).category == "good"  # 0.8 x 8 = 6.4
    rules = StatusRules.from_overrides({"stroke_time_warning_fraction": 0.5})
    assert classify(Observation(doc(stroke=4.1, limit=8.0)), rules).category == "out_of_specification"


def test_learning_stale_and_loop_fault_are_check_function_and_the_most_severe_wins():
    learning = classify(Observation(doc(status="learning", p10=10.0)), RULES)
    assert (learning.category, codes(learning)) == ("check_function", ["learning"])  # no maintenance call yet
    stale = classify(Observation(doc(), received_age_s=901.0), RULES)
    assert (stale.category, codes(stale)) == ("check_function", ["stale_telemetry"])
    assert classify(Observation(doc(), received_age_s=900.0), RULES).category == "good"
    fault = classify(Observation(doc(stroke=6.5), loop_fault_samples=3), RULES)
    assert (fault.category, codes(fault)) == ("check_function", ["loop_fault", "stroke_time_warning"])
    worst = classify(Observation(doc(stroke=9.0), loop_fault_samples=1, received_age_s=1e4), RULES)
    assert worst.category == "failure"
    assert codes(worst) == ["end_of_life", "stale_telemetry", "loop_fault", "stroke_time_warning"]
    assert classify(Observation(None), RULES).category == "check_function"  # no data yet


def _batch(t0, seconds, setpoint_deg, position_deg):
    t = t0 + np.arange(0, seconds, 0.1)
    command = np.full(t.size, float(setpoint_to_command_ma(np.radians(setpoint_deg))))
    return t, command, np.broadcast_to(np.asarray(position_deg, dtype=float), t.shape).copy()


def test_travel_deviation_longer_than_its_limit_is_out_of_specification_across_batches():
    rules = StatusRules.from_overrides({"travel_deviation_s": 30.0, "no_movement_s": 1e4})
    # commanded to 90 deg, creeping from 0 towards 60: deviating all along
    t, u, _ = _batch(0.0, 20.0, 90.0, 0.0)
    first = check_travel(TravelState(), t, u, np.linspace(0, 30, t.size), 0.02, rules)
    assert first.state.since_t == 0.0 and first.deviation_s == pytest.approx(19.9)
    assert classify(Observation(doc(), first), rules).category == "good"
    t, u, _ = _batch(20.0, 20.0, 90.0, 0.0)
    second = check_travel(first.state, t, u, np.linspace(30, 60, t.size), 0.02, rules)
    assert second.deviation_s == pytest.approx(39.9)
    assert codes(classify(Observation(doc(), second), rules)) == ["travel_deviation"]
    # it reaches the set-point: the run ends at the first sample back within the limit
    t, u, _ = _batch(40.0, 10.0, 90.0, 89.0)
    third = check_travel(second.state, t, u, np.full(t.size, 89.0), 0.02, rules)
    assert third.state == TravelState() and third.deviation_s == pytest.approx(40.0)
    t, u, y = _batch(50.0, 10.0, 90.0, 89.5)
    assert check_travel(third.state, t, u, y, 0.02, rules).deviation_s == 0.0


def test_no_movement_when_commanded_is_failure():
    t, u, y = _batch(0.0, 70.0, 90.0, 10.0)  # stuck at 10 deg for 70 s while asked for 90
    check = check_travel(TravelState(), t, u, y, 0.02, RULES)
    assert check == TravelCheck(pytest.approx(69.9), True, TravelState(0.0, 10.0, 10.0))
    status = classify(Observation(doc(), check), RULES)
    assert status.category == "failure" and codes(status) == ["no_movement"]
    # moving more than 1 deg meanwhile is not "no movement", only a deviation (shorter than 120 s)
    moving = check_travel(TravelState(), t, u, np.linspace(10, 12, t.size), 0.02, RULES)
    assert not moving.no_movement and classify(Observation(doc(), moving), RULES).category == "good"


def test_stale_telemetry_is_judged_at_read_time_by_the_server_clock():
    received = datetime(2026, 1, 1, tzinfo=UTC)
    stored = classify(Observation(doc()), RULES).as_dict()
    stale_at = received + timedelta(seconds=900)
    fresh = with_staleness(stored, received_at=received, stale_at=stale_at, now=stale_at - timedelta(seconds=1))
    assert fresh == {"category": "good", "reasons": []}
    stale = with_staleness(stored, received_at=received, stale_at=stale_at, now=received + timedelta(seconds=1000))
    assert stale == {"category": "check_function", "reasons": [
        {"code": "stale_telemetry", "category": "check_function",
         "message": "no telemetry received for 1000 s (limit 900 s)"}]}
    assert with_staleness(None, received_at=None, stale_at=None, now=received)["category"] == "check_function"


def _reference_travel(state, t, command, position, rules, limit_deg=5.0):
    """check_travel sample by sample: the definition the vectorized form must meet."""
    deviates = np.abs(np.degrees(np.radians(90.0) * (command - 4.0) / 16.0) - position) > limit_deg
    current = None if state.since_t is None else (state.since_t, state.position_min_deg, state.position_max_deg)
    runs = []
    for i in range(t.size):
        if deviates[i]:
            current = ((t[i], position[i], position[i]) if current is None
                       else (current[0], min(current[1], position[i]), max(current[2], position[i])))
        elif current is not None:
            runs.append((t[i] - current[0], current[2] - current[1]))
            current = None
    if current is not None:
        runs.append((t[-1] - current[0], current[2] - current[1]))
    return (max((d for d, _ in runs), default=0.0),
            any(d >= rules.no_movement_s and r < rules.no_movement_deg for d, r in runs),
            TravelState() if current is None else TravelState(*map(float, current)))


@pytest.mark.parametrize("seed", range(6))
def test_travel_runs_match_the_sample_by_sample_definition_across_any_split(seed):
    rng = np.random.default_rng(seed)
    rules = StatusRules.from_overrides({"no_movement_s": 3.0, "no_movement_deg": 2.0})
    n = 2000
    t = np.cumsum(rng.uniform(0.05, 0.2, n))
    setpoint = np.repeat(rng.choice([0.0, 30.0, 45.0, 90.0], n // 50 + 1), 50)[:n]
    stuck = np.repeat(rng.random(n // 100 + 1) < 0.3, 100)[:n]
    position = np.empty(n)
    y = 0.0
    for i in range(n):  # a valve that follows slowly, and sometimes sticks for a while
        if not stuck[i] and rng.random() > 0.3:
            y += np.clip(setpoint[i] - y, -4.0, 4.0)
        position[i] = y + rng.normal(0, 0.3)
    seen = {"no_movement": 0, "carried": 0}
    command = 4.0 + 16.0 * setpoint / 90.0
    cuts = np.sort(rng.choice(np.arange(1, n), 12, replace=False))
    state = expected_state = TravelState()
    for sl in np.split(np.arange(n), cuts):
        got = check_travel(state, t[sl], command[sl], position[sl], 0.02, rules)
        longest, no_movement, expected_state = _reference_travel(expected_state, t[sl], command[sl], position[sl],
                                                                 rules)
        assert got.deviation_s == pytest.approx(longest, abs=1e-9)
        assert got.no_movement == no_movement
        assert got.state == expected_state
        seen["no_movement"] += got.no_movement
        seen["carried"] += state.since_t is not None
        state = got.state
    assert seen["no_movement"] > 0 and seen["carried"] > 0  # both paths exercised


def _same_check(a: TravelCheck, b: TravelCheck) -> bool:
    """Equal, bit for bit (NaN bounds equal to NaN)."""
    def bits(c):
        st = c.state
        return (np.float64(c.deviation_s).tobytes(), c.no_movement, st.since_t is None,
                np.float64(st.since_t or 0.0).tobytes(), np.float64(st.position_min_deg).tobytes(),
                np.float64(st.position_max_deg).tobytes())
    return bits(a) == bits(b)


@pytest.mark.parametrize("seed", range(40))
def test_the_compiled_travel_check_equals_the_array_form_bit_for_bit(seed):
    rng = np.random.default_rng(seed)
    rules = StatusRules.from_overrides({"travel_deviation_deg": float(rng.choice([0.5, 2.0, 5.0])),
                                        "no_movement_s": float(rng.choice([0.5, 3.0, 60.0])),
                                        "no_movement_deg": float(rng.choice([0.2, 1.0, 5.0]))})
    deadband = float(rng.choice([0.005, 0.02, 0.2]))
    state = TravelState()
    t0 = 0.0
    for _ in range(30):  # batches in a row, the state carried from each to the next
        n = int(rng.choice([1, 2, 5, 50, 600]))
        t = t0 + np.cumsum(rng.uniform(0.01, 0.5, n))
        t0 = float(t[-1])
        steps = rng.random(n) < 0.05
        command = np.where(steps, rng.uniform(3.0, 21.0, n), np.nan)
        command[0] = rng.uniform(4.0, 20.0)
        command = _hold(command)  # piecewise constant, steps at random samples
        setpoint = (command - 4.0) / 16.0 * 90.0
        lag = rng.choice([0.0, 1.0, 10.0, 40.0]) * rng.random(n)
        position = setpoint - lag * np.sign(rng.standard_normal(n)) + rng.normal(0.0, 0.3, n)
        if rng.random() < 0.3:  # stuck: the valve does not follow
            position = np.full(n, rng.uniform(0.0, 90.0)) + rng.normal(0.0, 0.05, n)
        fast = check_travel(state, t, command, position, deadband, rules)
        reference = check_travel_reference(state, t, command, position, deadband, rules)
        assert _same_check(fast, reference), (fast, reference)
        state = fast.state


def _hold(values: np.ndarray) -> np.ndarray:
    """NaN entries replaced by the last value before them."""
    idx = np.where(np.isnan(values), 0, np.arange(values.size))
    return values[np.maximum.accumulate(idx)]


def test_the_compiled_travel_check_on_the_edge_cases_of_the_array_form():
    rules = StatusRules()
    t = np.array([10.0, 10.1, 10.2])
    far, near = np.full(3, 4.0), np.full(3, 4.0)
    carried = TravelState(5.0, 12.0, 13.0)
    cases = [
        (TravelState(), t, far, np.full(3, 50.0)),  # deviating throughout, not carried
        (TravelState(), t, near, np.zeros(3)),  # never deviating
        (carried, t, near, np.zeros(3)),  # a carried run that ends at the first sample
        (carried, t, far, np.array([50.0, 0.0, 50.0])),  # carried, ends, a new run opens
        (carried, t[:1], far, np.array([50.0])),  # one sample
        (TravelState(), t[:1], far, np.array([50.0])),
        (carried, t[:0], far[:0], np.zeros(0)),  # no sample: the state passes through
    ]
    for state, tt, u, y in cases:
        assert _same_check(check_travel(state, tt, u, y, 0.02, rules),
                           check_travel_reference(state, tt, u, y, 0.02, rules)), (state, y)
