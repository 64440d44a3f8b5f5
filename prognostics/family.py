"""Random valve types inside the supported envelope (docs/envelope.md): actuator physics, end-of-life
threshold, sensor, logger sample period, wear mode and usage, for the family evaluation.

A valve type is drawn so that its whole simulated life ends after 1-4 usage hours; the
draw is a pure function of the generator, so a seed names a family.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from prognostics.rul import wear_rate_for_life
from prognostics.simulate import Scenario, wear_rates
from prognostics.valve import ValveParams, steady_speed_at

# The supported envelope (docs/envelope.md); every range is inclusive.
INERTIA_RANGE = (0.005, 0.1)  # kg m^2, log-uniform
MOTOR_CONSTANT_RANGE = (0.05, 0.3)  # N m/A
RESISTANCE_RANGE = (3.0, 20.0)  # ohm
FRICTION_RANGE = (0.5, 3.0)  # N m s/rad
SUPPLY_VOLTAGES = (12.0, 24.0, 48.0)  # V
NOMINAL_SPEED_RANGE = (0.1, 1.2)  # rad/s at full voltage when new (eq. 18)
EOL_SPEED_SHARE_RANGE = (0.25, 0.75)  # end-of-life speed over the nominal one
DEADBAND_DEG_RANGE = (0.2, 2.0)
POSITION_NOISE_DEG_RANGE = (0.05, 0.4)
MOVING_FRACTION_RANGE = (0.4, 1.0)
LIFE_USAGE_S_RANGE = (3600.0, 4 * 3600.0)
# telemetry every 0.1 s, a share of the loggers at 0.05 s and 0.5 s
SAMPLE_PERIODS_S = (0.1, 0.05, 0.5)
SAMPLE_PERIOD_WEIGHTS = (0.7, 0.15, 0.15)
WEAR_MODES = ("friction", "resistance", "combined")


@dataclass(frozen=True, slots=True)
class ValveType:
    """One drawn valve type: its model, its life scenario and what the draw chose."""

    name: str
    params: ValveParams
    scenario: Scenario
    wear_mode: str  # friction | resistance | combined
    friction_share: float  # share of the lumped wear rate due to friction wear at the start
    target_life_usage_s: float

    def describe(self) -> dict:
        p = self.params
        return {"name": self.name, "wear_mode": self.wear_mode, "friction_share": self.friction_share,
                "moving_fraction": self.scenario.moving_fraction,
                "sample_period_s": self.scenario.sample_period_s,
                "target_life_usage_s": self.target_life_usage_s,
                "nominal_speed_rad_s": p.nominal_steady_speed,
                "eol_speed_share": p.min_steady_speed / p.nominal_steady_speed,
                "time_constant_s": p.time_constant_s, **p.as_dict()}


def _draw_physics(rng: np.random.Generator) -> tuple[float, float, float, float, float]:
    """(J, K, R, b, Vu) with the nominal full-voltage speed inside its range (rejection)."""
    for _ in range(10_000):
        inertia = math.exp(rng.uniform(math.log(INERTIA_RANGE[0]), math.log(INERTIA_RANGE[1])))
        k = rng.uniform(*MOTOR_CONSTANT_RANGE)
        r = rng.uniform(*RESISTANCE_RANGE)
        b = rng.uniform(*FRICTION_RANGE)
        vu = float(rng.choice(SUPPLY_VOLTAGES))
        speed = steady_speed_at(b, k, r, vu)
        if NOMINAL_SPEED_RANGE[0] <= speed <= NOMINAL_SPEED_RANGE[1]:
            return inertia, k, r, b, vu
    raise RuntimeError("no valve type inside the envelope after 10,000 draws")  # pragma: no cover


def draw_valve_type(rng: np.random.Generator, name: str) -> ValveType:
    """Draw one valve type and its life; wear rates are set so that EOL comes after 1-4 usage hours."""
    inertia, k, r, b, vu = _draw_physics(rng)
    nominal = steady_speed_at(b, k, r, vu)
    eol_share = rng.uniform(*EOL_SPEED_SHARE_RANGE)
    params = ValveParams(
        inertia=inertia, motor_constant=k, resistance=r, friction=b, supply_voltage=vu,
        deadband=math.radians(rng.uniform(*DEADBAND_DEG_RANGE)), min_steady_speed=eol_share * nominal,
        position_noise=rng.uniform(*POSITION_NOISE_DEG_RANGE))
    fraction = rng.uniform(*MOVING_FRACTION_RANGE)
    life_usage_s = rng.uniform(*LIFE_USAGE_S_RANGE)
    mode = str(rng.choice(WEAR_MODES))
    share = {"friction": 1.0, "resistance": 0.0}.get(mode, float(rng.uniform(0.2, 0.8)))
    sample_period = float(rng.choice(SAMPLE_PERIODS_S, p=SAMPLE_PERIOD_WEIGHTS))
    # the lumped rate for that much motion at steady speed
    w_b, w_r = wear_rates(params, wear_rate_for_life(params, fraction * life_usage_s), share)
    scenario = Scenario(name, friction_wear_rate=w_b, resistance_wear_rate=w_r, moving_fraction=fraction, sample_period_s=sample_period,
                        max_substep_s=min(0.01, sample_period), max_duration_s=8 * LIFE_USAGE_S_RANGE[1])
    return ValveType(name=name, params=params, scenario=scenario, wear_mode=mode, friction_share=share,
                     target_life_usage_s=life_usage_s)


def draw_family(n: int, seed: int) -> list[ValveType]:
    """``n`` valve types of the family named by ``seed``."""
    rng = np.random.default_rng([seed, 0x5A1E])
    return [draw_valve_type(rng, f"type{seed}-{i + 1:02d}") for i in range(n)]
