"""Friction from full-voltage runs (prognostics.strokes) against the simulator's truth."""

import math
from dataclasses import replace

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from prognostics import ValveParams
from prognostics.simulate import Scenario, simulate
from prognostics.strokes import MIN_RUNS, StrokeState, friction_correction, update_strokes
from prognostics.valve import FULL_STROKE_RAD, command_to_setpoint_rad

P = ValveParams(position_noise=0.05)


def _inputs(params: ValveParams, seconds: float = 1200.0, seed: int = 4, period_s: float = 0.1):
    """A valve that does not wear, streamed as the estimate streams it to the detector."""
    sim = simulate(Scenario("plateaus", 0.0, 0.0, 0.8, duration_s=seconds, sample_period_s=period_s), params,
                   rng=np.random.default_rng(seed))
    tel = sim.telemetry
    setpoint = np.clip(command_to_setpoint_rad(tel.command_ma), 0.0, FULL_STROKE_RAD)
    dt = np.diff(tel.t_s, prepend=tel.t_s[0])
    dt[0] = 0.0
    return tel.t_s, setpoint, tel.position_deg, np.cumsum(dt), dt


def _scan(detector: ValveParams, inputs, cuts=()) -> StrokeState:
    t, sp, y, usage, dt = inputs
    ones = np.ones_like(t)  # against a filter friction of 1: the log ratio is ln b_plateau
    state = StrokeState()
    bounds = [0, *sorted(set(cuts)), t.size]
    for a, b in zip(bounds[:-1], bounds[1:]):
        if a == b:
            continue
        before = sp[a] if a == 0 else sp[a - 1]
        state = update_strokes(state, detector, before, t[a:b], sp[a:b], y[a:b], ones[a:b], usage[a:b], dt[a:b])
    return state


@pytest.mark.parametrize("params", [P, ValveParams(friction=2.0, min_steady_speed=0.1, position_noise=0.4)],
                         ids=["quiet-sensor", "slow-valve-noisy-sensor"])
def test_plateau_speed_gives_the_valve_friction(params):
    """Unbiased also where the sensor noise is a third of a sample's travel: a plateau's last
    samples outside the margin are there partly by their noise, and are not its end."""
    state = _scan(params, _inputs(params))
    c = friction_correction(state)
    assert state.runs >= MIN_RUNS
    assert c.log_ratio == pytest.approx(math.log(params.friction), abs=1e-3)
    assert 0.0 < c.log_ratio_var < 1e-5  # within 0.3%


def test_plateau_speed_gives_the_lumped_friction_when_the_resistance_has_grown():
    """A motor whose resistance is 30% above the model's: eq. 18's lumped friction b R / R0."""
    grown = replace(P, resistance=1.3 * P.resistance)
    c = friction_correction(_scan(P, _inputs(grown)))
    assert c.log_ratio == pytest.approx(math.log(P.friction * 1.3), abs=3e-3)


def test_nothing_is_measured_before_enough_runs():
    state = _scan(P, _inputs(P, seconds=30.0))
    assert state.runs < MIN_RUNS and friction_correction(state) is None
    assert friction_correction(StrokeState()) is None


@settings(max_examples=10, deadline=None)
@given(cuts=st.lists(st.integers(1, 5999), max_size=8))
def test_any_split_into_batches_gives_the_same_state(cuts):
    inputs = _inputs(P, seconds=600.0)
    whole = _scan(P, inputs)
    pieces = _scan(P, inputs, cuts)
    for name in StrokeState.__slots__:
        a, b = getattr(whole, name), getattr(pieces, name)
        if isinstance(a, float) and math.isnan(a):
            assert math.isnan(b), name
        else:
            assert b == pytest.approx(a, rel=1e-9, abs=1e-12), name


def test_a_gap_ends_the_plateau_under_way():
    t, sp, y, usage, dt = _inputs(P, seconds=300.0)
    # a sample well inside a plateau: the open one has lasted more than its 1 s minimum by then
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
    state = _scan(P, _inputs(P, seconds=300.0), cuts=[1234])
    again = StrokeState.from_dict(state.to_dict())
    for name in StrokeState.__slots__:
        a, b = getattr(state, name), getattr(again, name)
        assert (math.isnan(a) and math.isnan(b)) if isinstance(a, float) and math.isnan(a) else a == b, name
    assert StrokeState.from_dict(StrokeState().to_dict()).open is False
