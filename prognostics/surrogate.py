"""Offline surrogate of the time to EOL: Algorithm 1 (simulate the always-moving submodel to
EOL) over a grid of (b, w_b), and the fit of eq. 26, RUL_100% = (p0 + p1 b + p2 b^2) / w_b.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numba import njit

from prognostics.errors import ValveModelError
from prognostics.valve import (
    M_INERTIA,
    M_MOTOR_CONSTANT,
    M_RESISTANCE,
    M_SUPPLY_VOLTAGE,
    ValveParams,
    _segment,
    eol_friction_at,
    steady_speed_at,
)

# Relative growth of b allowed per integration step of Algorithm 1.
MAX_DAMAGE_STEP = 2e-4


@njit(cache=True)
def simulate_to_eol(b0, w, model, omega_min, max_time_s):
    """Algorithm 1: time for the always-moving submodel (Vm = Vu; eqs. 6-11, 16, 18) to reach
    eq. 19's threshold from friction ``b0`` with wear rate ``w``, s.

    The motor is solved exactly for each step with b held; b then grows by exp(w int omega^2).
    Steps are sized so that b changes by at most MAX_DAMAGE_STEP, and the crossing is
    interpolated within the last step. Returns 0 if already past the threshold and
    ``max_time_s`` if the threshold is not reached by then (w <= 0 never reaches it).
    """
    k = model[M_MOTOR_CONSTANT]
    r = model[M_RESISTANCE]
    vu = model[M_SUPPLY_VOLTAGE]
    inertia = model[M_INERTIA]
    b_eol = eol_friction_at(k, r, vu, omega_min)
    if b0 >= b_eol:
        return 0.0
    if w <= 0.0:
        return max_time_s
    b = b0
    c = b + k * k / r
    omega = k * vu / (r * c)  # start at steady speed
    t = 0.0
    while t < max_time_s:
        c = b + k * k / r
        w_inf = steady_speed_at(b, k, r, vu)
        tau = inertia / c
        growth = w * w_inf * w_inf
        if not growth > 0.0:  # the rate underflowed (or b left the physical range): no end in sight
            return max_time_s
        if growth == math.inf:  # an overflowed rate wears out at once (a zero step would never end)
            return 0.0
        h = MAX_DAMAGE_STEP / growth
        _, omega_new, int_w2 = _segment(0.0, omega, w_inf, tau, h)
        b_new = b * math.exp(w * int_w2)
        if b_new >= b_eol:
            # log b grows almost linearly within a step
            frac = math.log(b_eol / b) / math.log(b_new / b)
            return min(t + frac * h, max_time_s)
        b = b_new
        omega = omega_new
        t += h
    return max_time_s


@dataclass(frozen=True, slots=True)
class SurrogateDomain:
    """Where the fit was made and may be used: b in [friction_min, friction_max], w_b in
    [wear_min, wear_max]."""

    friction_min: float
    friction_max: float
    wear_min: float
    wear_max: float

    def contains(self, b: np.ndarray, w: np.ndarray) -> np.ndarray:
        return (b >= self.friction_min) & (b <= self.friction_max) & (w >= self.wear_min) & (w <= self.wear_max)


@dataclass(frozen=True, slots=True)
class SurrogateFit:
    """Result of fitting eq. 26 (scipy OptimizeResult-like): check ``success`` before use."""

    success: bool
    message: str
    coefficients: tuple[float, float, float]  # p0, p1, p2 of eq. 26
    domain: SurrogateDomain
    max_rel_error: float  # against Algorithm 1 at grid points not used in the fit
    rms_rel_error: float
    points_fit: int
    points_checked: int
    fit_time_s: float

    def rul_full_motion_s(self, b: np.ndarray, w: np.ndarray) -> np.ndarray:
        """Eq. 26, valid inside ``domain``; callers handle the outside (see rul.py)."""
        p0, p1, p2 = self.coefficients
        b = np.asarray(b, dtype=np.float64)
        return (p0 + p1 * b + p2 * b * b) / np.asarray(w, dtype=np.float64)

    def to_dict(self) -> dict:
        d = self.domain
        return {"success": self.success, "message": self.message, "coefficients": list(self.coefficients),
                "domain": {"friction_min": d.friction_min, "friction_max": d.friction_max,
                           "wear_min": d.wear_min, "wear_max": d.wear_max},
                "max_rel_error": self.max_rel_error, "rms_rel_error": self.rms_rel_error,
                "points_fit": self.points_fit, "points_checked": self.points_checked,
                "fit_time_s": self.fit_time_s}

    @classmethod
    def from_dict(cls, d: dict) -> "SurrogateFit":
        return cls(success=bool(d["success"]), message=str(d["message"]),
                   coefficients=tuple(float(c) for c in d["coefficients"]),  # type: ignore[arg-type]
                   domain=SurrogateDomain(**{k: float(v) for k, v in d["domain"].items()}),
                   max_rel_error=float(d["max_rel_error"]), rms_rel_error=float(d["rms_rel_error"]),
                   points_fit=int(d["points_fit"]), points_checked=int(d["points_checked"]),
                   fit_time_s=float(d["fit_time_s"]))


# the domain's wear rates end a new valve's life after this much full-speed motion, longest and
# shortest, s: seven decades about the filter's prior (10^4 s, ukf.PRIOR_LIFE_MOTION_S), beyond
# three of its standard deviations either way. Rates in s/rad^2 mean different lives on
# different valves (a slow, heavy one, family type1515-01 at 0.10 rad/s, lasts 1.4 usage hours
# at 0.11-0.2), and a draw outside the domain costs a run of Algorithm 1 (~100x eq. 26)
DOMAIN_LIFE_MOTION_S = (1e8, 10.0)


def default_domain(params: ValveParams) -> SurrogateDomain:
    """Half the nominal friction up to the EOL friction; the wear rates that end a new valve's
    life after ``DOMAIN_LIFE_MOTION_S`` of full-speed motion (seven decades)."""
    from prognostics.rul import wear_rate_for_life  # rul imports this module

    longest, shortest = DOMAIN_LIFE_MOTION_S
    return SurrogateDomain(friction_min=0.5 * params.friction, friction_max=params.eol_friction,
                           wear_min=wear_rate_for_life(params, longest), wear_max=wear_rate_for_life(params, shortest))


def fit_surrogate(params: ValveParams, *, domain: SurrogateDomain | None = None, n_friction: int = 13,
                  n_wear: int = 7, progress: Callable[[int, int], None] | None = None,
                  max_time_s: float = 1e12) -> SurrogateFit:
    """Simulate Algorithm 1 on a (b, w_b) grid and fit eq. 26 by relative least squares.

    The fit uses a geometric grid in w_b and a uniform grid in b; it is checked at the
    midpoints between grid nodes (points not used in the fit).
    """
    domain = domain or default_domain(params)
    if not (domain.friction_min < domain.friction_max and 0 < domain.wear_min < domain.wear_max):
        raise ValveModelError(f"surrogate domain is empty or invalid: {domain!r}")
    if n_friction < 4 or n_wear < 2:
        raise ValveModelError(f"surrogate grid needs n_friction >= 4 and n_wear >= 2, was {n_friction}, {n_wear}")
    started = time.perf_counter()
    model = params.model_vector()
    omega_min = params.min_steady_speed
    b_fit = np.linspace(domain.friction_min, domain.friction_max, n_friction)[:-1]  # RUL 0 at the end
    w_fit = np.geomspace(domain.wear_min, domain.wear_max, n_wear)
    b_chk = 0.5 * (b_fit[1:] + b_fit[:-1])
    w_chk = np.sqrt(w_fit[1:] * w_fit[:-1])
    total = b_fit.size * w_fit.size + b_chk.size * w_chk.size
    done = 0

    def grid(bs: np.ndarray, ws: np.ndarray) -> np.ndarray:
        nonlocal done
        out = np.empty((bs.size, ws.size))
        for j, w in enumerate(ws):
            for i, b in enumerate(bs):
                out[i, j] = simulate_to_eol(float(b), float(w), model, omega_min, max_time_s)
            done += bs.size
            if progress is not None:
                progress(done, total)
        return out

    rul_fit = grid(b_fit, w_fit)
    bb, ww = np.meshgrid(b_fit, w_fit, indexing="ij")
    target = (rul_fit * ww).ravel()  # eq. 26: RUL * w is a quadratic in b
    design = np.stack([np.ones_like(target), bb.ravel(), bb.ravel() ** 2], axis=1)
    weight = 1.0 / target  # relative least squares
    coef, *_ = np.linalg.lstsq(design * weight[:, None], target * weight, rcond=None)
    rul_chk = grid(b_chk, w_chk)
    bc, wc = np.meshgrid(b_chk, w_chk, indexing="ij")
    pred = (coef[0] + coef[1] * bc + coef[2] * bc**2) / wc
    rel = np.abs(pred - rul_chk) / rul_chk
    max_rel = float(rel.max())
    rms_rel = float(np.sqrt(np.mean(rel**2)))
    success = bool(np.all(np.isfinite(coef)) and max_rel <= 0.02)
    message = ("fit within 2% of Algorithm 1 at every check point" if success
               else f"fit error {max_rel:.3g} exceeds 2% at some check point")
    return SurrogateFit(success=success, message=message, coefficients=(float(coef[0]), float(coef[1]), float(coef[2])),
                        domain=domain, max_rel_error=max_rel, rms_rel_error=rms_rel,
                        points_fit=int(target.size), points_checked=int(rel.size),
                        fit_time_s=time.perf_counter() - started)
