"""Raw telemetry retention on both databases: exact rollups of known samples, what is never
dropped, bounded transactions that add up to one, and the per-minute read across rollups and raw."""

from __future__ import annotations

from datetime import timedelta

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from prognostics import FilterTuning, ValveParams
from prognostics.minute_rollup import minute_of, minute_rollups

from app.models.types import utcnow
from app.services.retention import RetentionPolicy, _droppable, prune
from tests.app.conftest import API
from tests.app.known_telemetry import KNOWN_ROLLUPS, M, OLD, post_known
from tests.app.stored import age_batches, batches_of, rollups_of

def _policy(max_batches=1000):
    return RetentionPolicy(days=1.0, max_batches=max_batches)


def test_known_samples_roll_up_exactly(registered, db):
    post_known(registered)
    with db.write() as session:
        age_batches(session, "v1", before_t=M + 150, received_at=utcnow() - OLD)
    report = prune(db, policy=_policy())
    assert report.as_dict() == {"valves": 1, "batches": 3, "samples": 9, "minutes": 3}
    with db.read() as session:
        assert rollups_of(session, "v1") == KNOWN_ROLLUPS
        assert [b.t0 for b in batches_of(session, "v1")] == [M + 180]
    # nothing more may go: a second run changes nothing
    assert prune(db, policy=_policy()).as_dict() == {"valves": 0, "batches": 0, "samples": 0, "minutes": 0}

    minutes = registered.get(f"{API}/valves/v1/minutes", params={"seconds": 3600}).json()
    assert minutes["minute_t"] == [M, M + 60, M + 120, M + 180]
    assert minutes["n"] == [2, 4, 3, 2]
    assert minutes["position_min_deg"] == [44.0, 40.0, 0.5, 0.2]
    assert minutes["position_max_deg"] == [45.0, 90.0, 90.5, 1.0]
    assert minutes["position_mean_deg"] == [44.5, 69.875, 47.0, 0.6]
    assert minutes["command_changes"] == [1, 1, 0, 1]
    assert minutes["moving_s"] == [0.0, 2.0, 2.0, 0.0]
    assert minutes["rolled_up"] == [True, True, True, False]
    # the prognosis is untouched by pruning
    assert registered.get(f"{API}/valves/v1/prognosis").json()["samples"] == 11


def test_recent_batches_and_the_last_batch_stay(registered, db):
    post_known(registered)
    # received now: inside the retention period
    assert prune(db, policy=_policy()).batches == 0
    # all old: the valve's last batch stays (a later batch may still add to its minute)
    with db.write() as session:
        age_batches(session, "v1", before_t=M + 1000, received_at=utcnow() - OLD)
    assert prune(db, policy=_policy()).as_dict() == {"valves": 1, "batches": 3, "samples": 9, "minutes": 3}
    with db.read() as session:
        assert rollups_of(session, "v1") == KNOWN_ROLLUPS
        assert len(batches_of(session, "v1")) == 1


def test_a_batch_sharing_a_minute_with_a_kept_one_stays(registered, db):
    """With the first two batches old and the third not: the second ends in minute M+120, where
    the third starts, so it stays; then the first ends in M+60, where the second starts."""
    post_known(registered)
    with db.write() as session:
        age_batches(session, "v1", before_t=M + 100, received_at=utcnow() - OLD)
    assert prune(db, policy=_policy()).batches == 0
    with db.write() as session:
        assert rollups_of(session, "v1") == []
        age_batches(session, "v1", before_t=M + 150, received_at=utcnow() - OLD)
    assert prune(db, policy=_policy()).batches == 3


@pytest.mark.parametrize("max_batches", [1, 2, 7])
def test_bounded_transactions_add_up_to_one(registered, db, samples, max_batches):
    """Pruning 300 s of simulated telemetry in 30 batches, a few batches per transaction, writes
    exactly the rollups of the whole dropped stream at once."""
    stream = samples.slice(0, 3000)
    for i, b in enumerate(stream.batches(100)):
        assert registered.post(f"{API}/valves/v1/telemetry", json=b.body(batch_id=f"b{i}")).status_code == 200
    with db.write() as session:
        age_batches(session, "v1", before_t=float(stream.t[-1]) + 1, received_at=utcnow() - OLD)
    report = prune(db, policy=_policy(max_batches))
    with db.read() as session:
        kept_t0 = batches_of(session, "v1")[0].t0
        stored = rollups_of(session, "v1")
    first_kept = int(np.searchsorted(stream.t, kept_t0))
    assert report.samples == first_kept and report.batches == first_kept // 100
    assert minute_of(kept_t0) > stream.t[first_kept - 1]  # whole minutes only
    params, tuning = ValveParams(), FilterTuning()
    whole = minute_rollups(stream.t[:first_kept], stream.command_ma[:first_kept], stream.position_deg[:first_kept],
                           deadband_rad=params.deadband, gap_s=tuning.gap_s,
                           next_sample=(float(stream.t[first_kept]), float(stream.command_ma[first_kept])))
    assert [r[0] for r in stored] == whole.minute_t.tolist()
    assert [r[1] for r in stored] == whole.n.tolist()
    assert [r[5] for r in stored] == whole.command_changes.tolist()
    np.testing.assert_array_equal([r[6] for r in stored], whole.moving_s)
    np.testing.assert_array_equal([r[4] for r in stored], whole.position_mean_deg)
    assert sum(r[6] for r in stored) > 0  # the simulated valve moved


class _Batch:
    def __init__(self, t0, t1, old=True):
        self.t0, self.t1 = t0, t1
        self.received_at = utcnow() - (OLD if old else timedelta(0))


@st.composite
def batch_lists(draw):
    n = draw(st.integers(1, 12))
    t, out = M, []
    for _ in range(n):
        t += draw(st.floats(0.1, 200))
        t1 = t + draw(st.floats(0, 150))
        out.append(_Batch(t, t1, old=draw(st.booleans())))
        t = t1
    return out, draw(st.integers(1, 12)), draw(st.none() | st.floats(M, M + 3000))


@settings(max_examples=300, deadline=None)
@given(batch_lists())
def test_droppable_invariants(case):
    batches, max_batches, last_t_offset = case
    last_t = batches[-1].t1 if last_t_offset is None else last_t_offset
    cutoff = utcnow() - timedelta(days=1)
    k = _droppable(batches, cutoff=cutoff, last_t=last_t, replayed_until=None, max_batches=max_batches)
    assert 0 <= k < len(batches)  # the last batch always stays
    for b in batches[:k]:
        assert b.received_at < cutoff and b.t1 <= last_t  # old and processed
    if k:
        assert minute_of(batches[k].t0) > batches[k - 1].t1  # whole minutes only
    # the cut is the latest whole-minute cut within the bound, or the first one beyond it
    eligible = next((i for i, b in enumerate(batches) if not (b.received_at < cutoff and b.t1 <= last_t)),
                    len(batches))
    cuts = [j for j in range(1, min(eligible, len(batches) - 1) + 1)
            if minute_of(batches[j].t0) > batches[j - 1].t1]
    if any(j <= max_batches for j in cuts):
        assert k == max(j for j in cuts if j <= max_batches)
    else:
        assert k == (cuts[0] if cuts else 0)
