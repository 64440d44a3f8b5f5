"""Per-minute rollups: hand-computed values for a known stream, and rollups of consecutive
stretches of one stream equal the rollup of the whole."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from prognostics.minute_rollup import minute_of, minute_rollups

M = 1_700_000_040.0  # a minute boundary (28,333,334 minutes)
DEADBAND_RAD = 0.02  # 1.146 deg
GAP_S = 2.0

# 12 mA asks for 45 deg, 20 mA for 90 deg, 4 mA for 0 deg (eq. 12)
T = M + np.array([58, 59, 60, 61, 62, 119, 120, 121, 122], dtype=float)
COMMAND = np.array([12, 12, 20, 20, 20, 20, 4, 4, 4], dtype=float)
POSITION = np.array([45.0, 44.0, 40.0, 60.0, 89.5, 90.0, 90.5, 50.0, 0.5])


def test_known_stream_closed_by_the_next_sample():
    r = minute_rollups(T, COMMAND, POSITION, deadband_rad=DEADBAND_RAD, gap_s=GAP_S,
                       next_sample=(M + 180.0, 4.0))
    assert r.minute_t.tolist() == [M, M + 60, M + 120]
    assert r.n.tolist() == [2, 4, 3]
    assert r.position_min_deg.tolist() == [44.0, 40.0, 0.5]
    assert r.position_max_deg.tolist() == [45.0, 90.0, 90.5]
    assert r.position_mean_deg.tolist() == [44.5, 69.875, 47.0]
    # 59 -> 60 (12 -> 20 mA) and 119 -> 120 (20 -> 4 mA)
    assert r.command_changes.tolist() == [1, 1, 0]
    # 59 is 1.0 deg off its set-point (inside the deadband); 60, 61 and 120, 121 are driven;
    # 62 -> 119 and 122 -> 180 are gaps longer than 2 s
    assert r.moving_s.tolist() == [0.0, 2.0, 2.0]


def test_without_the_next_sample_the_last_one_opens_no_interval():
    r = minute_rollups(T[:8], COMMAND[:8], POSITION[:8], deadband_rad=DEADBAND_RAD, gap_s=GAP_S)
    assert r.n.tolist() == [2, 4, 2]
    assert r.moving_s.tolist() == [0.0, 2.0, 1.0]  # 121 -> ? is not counted


def test_empty_stream():
    r = minute_rollups(np.empty(0), np.empty(0), np.empty(0), deadband_rad=DEADBAND_RAD, gap_s=GAP_S)
    assert r.minute_t.size == r.n.size == r.moving_s.size == 0


@st.composite
def streams(draw):
    n = draw(st.integers(2, 200))
    dt = np.array(draw(st.lists(st.sampled_from([0.1, 0.5, 1.0, 3.0, 45.0]), min_size=n - 1, max_size=n - 1)))
    t = M + np.r_[0.0, np.cumsum(dt)]
    command = np.array(draw(st.lists(st.sampled_from([4.0, 8.0, 12.0, 20.0]), min_size=n, max_size=n)))
    position = np.array(draw(st.lists(st.floats(-20, 110), min_size=n, max_size=n)))
    split = draw(st.integers(1, n - 1))
    return t, command, position, split


@settings(max_examples=200, deadline=None)
@given(streams())
def test_stretches_add_up_to_the_whole(stream):
    """Rolling up a stream cut at a minute boundary, the first stretch closed by the first sample
    of the second, gives the minutes of rolling up the whole."""
    t, command, position, split = stream
    boundary = minute_of(t[split])
    cut = int(np.searchsorted(t, boundary))
    if cut == 0:
        return
    whole = minute_rollups(t, command, position, deadband_rad=DEADBAND_RAD, gap_s=GAP_S)
    first = minute_rollups(t[:cut], command[:cut], position[:cut], deadband_rad=DEADBAND_RAD, gap_s=GAP_S,
                           next_sample=(t[cut], command[cut]))
    second = minute_rollups(t[cut:], command[cut:], position[cut:], deadband_rad=DEADBAND_RAD, gap_s=GAP_S)
    for name in ("minute_t", "n", "position_min_deg", "position_max_deg", "position_mean_deg",
                 "command_changes", "moving_s"):
        np.testing.assert_array_equal(np.r_[getattr(first, name), getattr(second, name)], getattr(whole, name),
                                      err_msg=name)
    assert whole.n.sum() == t.size
