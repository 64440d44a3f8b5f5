"""Per-minute summaries of raw telemetry (count, position min/max/mean, command changes,
moving time): what is kept of a valve's samples once the raw ones are dropped.

Each interval between two consecutive samples counts for the minute its first sample is in, so
the summaries of consecutive stretches of one stream add up without counting an interval twice.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from prognostics.valve import DEG_PER_RAD, command_to_setpoint_rad

MINUTE_S = 60.0


@dataclass(frozen=True, slots=True)
class MinuteRollups:
    """One entry per minute that holds samples, arrays of shape (m,), minutes ascending.

    ``minute_t`` is the start of the minute on the telemetry clock (a multiple of 60 s).
    ``command_changes`` counts the intervals whose closing sample has another command than its
    opening one; ``moving_s`` is the usage time (intervals no longer than ``gap_s``) during which
    the positioner drives the motor: the measured position is more than the deadband away from
    the commanded set-point (eqs. 12-14) at the interval's opening sample.
    """

    minute_t: np.ndarray
    n: np.ndarray
    position_min_deg: np.ndarray
    position_max_deg: np.ndarray
    position_mean_deg: np.ndarray
    command_changes: np.ndarray
    moving_s: np.ndarray


def minute_of(t_s: np.ndarray | float) -> np.ndarray:
    """Start of the minute each time falls in, s."""
    return np.floor(np.asarray(t_s, dtype=np.float64) / MINUTE_S) * MINUTE_S


def minute_rollups(t_s: np.ndarray, command_ma: np.ndarray, position_deg: np.ndarray, *,
                   deadband_rad: float, gap_s: float,
                   next_sample: tuple[float, float] | None = None) -> MinuteRollups:
    """Summaries of the minutes of samples ``t_s`` (strictly increasing, shape (n,)).

    ``next_sample`` is ``(t_s, command_ma)`` of the sample that follows the last one in the stream,
    if known: it closes the last interval. Without it the last sample opens no interval.
    """
    t = np.asarray(t_s, dtype=np.float64)
    command = np.asarray(command_ma, dtype=np.float64)
    position = np.asarray(position_deg, dtype=np.float64)
    if t.size == 0:
        empty = np.empty(0)
        return MinuteRollups(empty, np.empty(0, dtype=np.int64), empty, empty, empty,
                             np.empty(0, dtype=np.int64), empty)
    minutes = minute_of(t)
    starts = np.flatnonzero(np.r_[True, minutes[1:] != minutes[:-1]])
    n = np.diff(np.r_[starts, t.size])

    # intervals opened by every sample, closed by the next one (or by next_sample)
    if next_sample is not None:
        t_close = np.r_[t[1:], next_sample[0]]
        command_close = np.r_[command[1:], next_sample[1]]
        opened = np.ones(t.size, dtype=bool)
    else:
        t_close = np.r_[t[1:], t[-1]]
        command_close = np.r_[command[1:], command[-1]]
        opened = np.r_[np.ones(t.size - 1, dtype=bool), False]
    dt = t_close - t
    changes = opened & (command_close != command)
    error_rad = np.abs(command_to_setpoint_rad(command) - position / DEG_PER_RAD)
    moving = opened & (dt <= gap_s) & (error_rad > deadband_rad)

    return MinuteRollups(
        minute_t=minutes[starts],
        n=n.astype(np.int64),
        position_min_deg=np.minimum.reduceat(position, starts),
        position_max_deg=np.maximum.reduceat(position, starts),
        position_mean_deg=np.add.reduceat(position, starts) / n,
        command_changes=np.add.reduceat(changes.astype(np.int64), starts),
        moving_s=np.add.reduceat(np.where(moving, dt, 0.0), starts),
    )
