"""The fleet body's one-pass validation (``parse_fleet_batches``) against validating each batch on
its own (``_batch``, the reference): same batches for valid bodies, the same first error for
invalid ones."""

from __future__ import annotations

import numpy as np
import orjson
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from app.errors import ServiceError
from app.schemas.telemetry import TelemetryLimits, _batch, parse_fleet_batches

LIMITS = TelemetryLimits(max_samples=50)

MUTATIONS = {
    "none": lambda b, i: None,
    "bool sample": lambda b, i: b["command_ma"].__setitem__(i % len(b["command_ma"]), True),
    "string sample": lambda b, i: b["position_deg"].__setitem__(i % len(b["position_deg"]), "1.0"),
    "not increasing": lambda b, i: b["t"].__setitem__(i % len(b["t"]), -1.0),
    "out of band": lambda b, i: b["command_ma"].__setitem__(i % len(b["command_ma"]), 25.0),
    "position out of band": lambda b, i: b["position_deg"].__setitem__(i % len(b["position_deg"]), -90.0),
    "short column": lambda b, i: b["position_deg"].pop(),
    "missing column": lambda b, i: b.pop("t"),
    "empty column": lambda b, i: b.__setitem__("command_ma", []),
    "too many samples": lambda b, i: b.__setitem__("t", list(range(60))),
    "bad valve id": lambda b, i: b.__setitem__("valve_id", "no spaces"),
    "bad batch id": lambda b, i: b.__setitem__("batch_id", ""),
    "unknown field": lambda b, i: b.__setitem__("extra", 1),
    "not an object": lambda b, i: b.clear() or b.update({"__list__": True}),
}


def _body(n_batches: int, lengths: list[int], offsets: list[float]) -> dict:
    batches = []
    for k in range(n_batches):
        n = lengths[k % len(lengths)]
        t0 = offsets[k % len(offsets)]
        batches.append({"valve_id": f"v{k % 3}", "batch_id": f"b{k}",
                        "t": [t0 + 0.1 * j for j in range(n)],
                        "command_ma": [4.0 + 16.0 * ((j * 7) % 11) / 10.0 for j in range(n)],
                        "position_deg": [float((j * 13) % 90) for j in range(n)]})
    return {"batches": batches}


def _reference(raw: bytes):
    return [_batch(item, ("body", "batches", i), LIMITS, valve_id=None)
            for i, item in enumerate(orjson.loads(raw)["batches"])]


def _outcome(fn):
    try:
        batches = fn()
    except ServiceError as exc:
        return ("error", type(exc).__name__, exc.detail())
    return ("ok", [(b.valve_id, b.batch_id, b.loc, b.t_s.tolist(), b.command_ma.tolist(), b.position_deg.tolist())
                   for b in batches])


@settings(max_examples=150, deadline=None)
@given(n_batches=st.integers(1, 6), lengths=st.lists(st.integers(1, 8), min_size=1, max_size=4),
       offsets=st.lists(st.floats(-1e6, 1e9), min_size=1, max_size=3),
       mutations=st.lists(st.tuples(st.integers(0, 5), st.sampled_from(sorted(MUTATIONS)), st.integers(0, 20)),
                          max_size=3))
def test_fleet_parsing_equals_batch_by_batch(n_batches, lengths, offsets, mutations):
    body = _body(n_batches, lengths, offsets)
    for k, name, i in mutations:
        item = body["batches"][k % n_batches]
        if not isinstance(item, dict):
            continue
        try:
            MUTATIONS[name](item, i)
        except (KeyError, IndexError, ZeroDivisionError):  # the column is gone or empty already
            pass
        if "__list__" in item:
            body["batches"][k % n_batches] = [1, 2]
    raw = orjson.dumps(body)
    assert _outcome(lambda: parse_fleet_batches(raw, LIMITS)) == _outcome(lambda: _reference(raw))


@pytest.mark.parametrize("name", sorted(MUTATIONS))
@pytest.mark.parametrize("where", [0, 2])
def test_each_problem_is_reported_like_batch_by_batch(name, where):
    body = _body(3, [4, 2, 5], [0.0, 100.0])
    MUTATIONS[name](body["batches"][where], 1)
    if "__list__" in body["batches"][where]:
        body["batches"][where] = [1, 2]
    raw = orjson.dumps(body)
    got, expected = _outcome(lambda: parse_fleet_batches(raw, LIMITS)), _outcome(lambda: _reference(raw))
    assert got == expected
    assert (got[0] == "ok") == (name == "none")


def test_fleet_batches_are_separate_arrays_of_the_right_lengths():
    raw = orjson.dumps(_body(4, [3, 1, 5], [0.0, 1e9]))
    batches = parse_fleet_batches(raw, LIMITS)
    assert [b.n for b in batches] == [3, 1, 5, 3]
    for b in batches:
        assert b.t_s.dtype == np.float64 and b.t_s.flags.c_contiguous
    with pytest.raises(ServiceError):
        parse_fleet_batches(orjson.dumps({"batches": [{"valve_id": "v", "t": [1.0, 1.0], "command_ma": [4.0, 4.0],
                                                       "position_deg": [0.0, 0.0]}]}), LIMITS)
