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
from app.services.telemetry_body import (
    TelemetryLimits, _batch, _check_valve_batches, _loads, parse_fleet_batches, parse_valve_batch,
)
from app.settings import Settings

NOW_S = 2e9  # the server's clock in these tests (2033)
LIMITS = TelemetryLimits.from_settings(Settings(max_batch_samples=50, max_valve_batches_per_request=4),
                                       now_s=NOW_S)

MUTATIONS = {
    "none": lambda b, i: None,
    "bool sample": lambda b, i: b["command_ma"].__setitem__(i % len(b["command_ma"]), True),
    "string sample": lambda b, i: b["position_deg"].__setitem__(i % len(b["position_deg"]), "1.0"),
    "not increasing": lambda b, i: b["t"].__setitem__(i % len(b["t"]), -1.0),
    "out of band": lambda b, i: b["command_ma"].__setitem__(i % len(b["command_ma"]), 25.0),
    "loop fault": lambda b, i: b["command_ma"].__setitem__(i % len(b["command_ma"]), 3.0),
    "position out of band": lambda b, i: b["position_deg"].__setitem__(i % len(b["position_deg"]), -90.0),
    "short column": lambda b, i: b["position_deg"].pop(),
    "missing column": lambda b, i: b.pop("t"),
    "empty column": lambda b, i: b.__setitem__("command_ma", []),
    "too many samples": lambda b, i: b.__setitem__("t", list(range(60))),
    "bad valve id": lambda b, i: b.__setitem__("valve_id", "no spaces"),
    "bad batch id": lambda b, i: b.__setitem__("batch_id", ""),
    "NUL in batch id": lambda b, i: b.__setitem__("batch_id", "b\x00"),
    "newline after valve id": lambda b, i: b.__setitem__("valve_id", "v1\n"),
    "future time": lambda b, i: b["t"].__setitem__(-1, 1e308),
    "just past the tolerance": lambda b, i: b["t"].__setitem__(-1, NOW_S + 3600.5),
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
    return _check_valve_batches([_batch(item, ("body", "batches", i), LIMITS, valve_id=None)
                                 for i, item in enumerate(orjson.loads(raw)["batches"])], LIMITS)


def _outcome(fn):
    try:
        batches = fn()
    except ServiceError as exc:
        return ("error", type(exc).__name__, exc.items())
    return ("ok", [(b.valve_id, b.batch_id, b.loc, b.t_s.tolist(), b.command_ma.tolist(), b.position_deg.tolist(),
                    None if b.in_loop_band is None else b.in_loop_band.tolist())
                   for b in batches])


@settings(max_examples=150, deadline=None)
@given(n_batches=st.integers(1, 15), lengths=st.lists(st.integers(1, 8), min_size=1, max_size=4),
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
    assert (got[0] == "ok") == (name in ("none", "loop fault"))  # a loop fault is accepted, masked


def test_fleet_batches_are_separate_arrays_of_the_right_lengths():
    raw = orjson.dumps(_body(4, [3, 1, 5], [0.0, 1e9]))
    batches = parse_fleet_batches(raw, LIMITS)
    assert [b.n for b in batches] == [3, 1, 5, 3]
    for b in batches:
        assert b.t_s.dtype == np.float64 and b.t_s.flags.c_contiguous
    with pytest.raises(ServiceError):
        parse_fleet_batches(orjson.dumps({"batches": [{"valve_id": "v", "t": [1.0, 1.0], "command_ma": [4.0, 4.0],
                                                       "position_deg": [0.0, 0.0]}]}), LIMITS)


GOOD = b'{"t": [1, 2.5, 3], "command_ma": [4, 5.5, 20], "position_deg": [0.0, -0.0, 90]'
RAW = {
    "plain": GOOD + b'}',
    "batch id": GOOD + b', "batch_id": "a[b]"}',
    "escaped bracket in batch id": GOOD + b', "batch_id": "a\\u005b"}',
    "null batch id": GOOD + b', "batch_id": null}',
    "nested array": b'{"t": [[1], 2.5, 3], "command_ma": [4, 5.5, 20], "position_deg": [0.0, 1.0, 90]}',
    "nested at the end": b'{"t": [1, 2.5, [3]], "command_ma": [4, 5.5, 20], "position_deg": [0.0, 1.0, 90]}',
    "duplicate key": GOOD + b', "t": [7, 8, 9]}',
    "duplicate batch id key": GOOD + b', "batch_id": "x", "batch_id": "y"}',
    "byte-order mark": b"\xef\xbb\xbf" + GOOD + b'}',
    "big integer": b'{"t": [1, 2, 123456789012345678901234567890], "command_ma": [4, 5, 6], "position_deg": [0, 1, 2]}',
    "uint64": b'{"t": [1, 2, 18446744073709551615], "command_ma": [4, 5, 6], "position_deg": [0, 1, 2]}',
    "overflowing float": b'{"t": [1, 2, 1e400], "command_ma": [4, 5, 6], "position_deg": [0, 1, 2]}',
    "null sample": b'{"t": [1, 2, null], "command_ma": [4, 5, 6], "position_deg": [0, 1, 2]}',
    "lone surrogate": GOOD + b', "batch_id": "\\ud800"}',
    "trailing comma": b'{"t": [1, 2,], "command_ma": [4, 5], "position_deg": [0, 1]}',
    "trailing garbage": GOOD + b'} x',
    "not an object": b'[1, 2, 3]',
    "empty": b'',
}


def _single_reference(raw: bytes):
    return [_batch(_loads(raw), ("body",), LIMITS, valve_id="v1")]


@pytest.mark.parametrize("name", sorted(RAW))
def test_raw_single_bodies_like_the_reference(name):
    raw = RAW[name]
    assert _outcome(lambda: [parse_valve_batch(raw, "v1", LIMITS)]) == _outcome(lambda: _single_reference(raw))


@pytest.mark.parametrize("name", sorted(RAW))
def test_raw_fleet_bodies_like_the_reference(name):
    inner = RAW[name]
    if inner.startswith(b"{"):
        inner = b'{"valve_id": "v2", ' + inner[1:]
    raw = b'{"batches": [' + inner + b', {"valve_id": "v3", "t": [5], "command_ma": [4], "position_deg": [1]}]}'

    def reference():
        return [_batch(item, ("body", "batches", i), LIMITS, valve_id=None)
                for i, item in enumerate(_loads(raw)["batches"])]

    assert _outcome(lambda: parse_fleet_batches(raw, LIMITS)) == _outcome(reference)


def test_a_repeated_key_is_refused_wherever_it_is():
    one = b'{"valve_id": "v1", "t": [1], "command_ma": [4], "position_deg": [0]}'
    for raw, key in ((b'{"batches": [' + one + b'], "batches": [' + one + b']}', "batches"),
                     (b'{"batches": [' + one[:-1] + b', "t": [2]}]}', "t")):
        outcome = _outcome(lambda: parse_fleet_batches(raw, LIMITS))
        assert outcome == ("error", "InvalidInput", [{
            "msg": f"key {key!r} appears more than once in one JSON object", "type": "json_duplicate_key",
            "loc": ["body", key]}])


def test_future_times_are_refused_naming_the_sample_and_old_history_is_not():
    body = {"t": [NOW_S - 1e9, NOW_S, NOW_S + 3600.0, NOW_S + 3600.001], "command_ma": [4.0] * 4,
            "position_deg": [1.0] * 4}
    assert _outcome(lambda: [parse_valve_batch(orjson.dumps(body), "v1", LIMITS)]) == ("error", "InvalidInput", [{
        "msg": f"t[3] = {NOW_S + 3600.001!r} s is more than 3600 s ahead of the server's clock "
               f"({NOW_S:.3f} s, Unix time)", "type": "future_time", "loc": ["body", "t", 3]}])
    body = {key: values[:3] for key, values in body.items()}
    assert parse_valve_batch(orjson.dumps(body), "v1", LIMITS).n == 3


def test_one_valve_may_have_at_most_the_per_valve_batch_cap_in_a_request():
    body = _body(1, [2], [0.0])
    batch = body["batches"][0]
    body["batches"] = [{**batch, "batch_id": f"b{k}", "t": [t + 10.0 * k for t in batch["t"]]} for k in range(5)]
    body["batches"].insert(2, {**batch, "valve_id": "other"})
    got = _outcome(lambda: parse_fleet_batches(orjson.dumps(body), LIMITS))
    assert got == ("error", "PayloadTooLarge", [{
        "msg": "valve 'v0' has more than 4 batches in this request, the most one request may carry "
               "for one valve; merge them or send them in later requests", "type": "too_large",
        "loc": ["body", "batches", 5, "valve_id"]}])
    body["batches"].pop()
    assert len(parse_fleet_batches(orjson.dumps(body), LIMITS)) == 5


def test_echoed_bad_values_are_cut_to_64_characters():
    body = {"valve_id": "x" * 1_000_000, "t": [1.0], "command_ma": [4.0], "position_deg": [1.0]}
    (item,) = _outcome(lambda: parse_fleet_batches(orjson.dumps({"batches": [body]}), LIMITS))[2]
    assert item["msg"] == ("valve_id must be 1-64 characters of letters, digits and . _ : - (starting "
                           "with a letter or a digit), was '" + "x" * 63 + "…")


def test_plain_bodies_take_the_fast_path_and_doubtful_ones_do_not():
    from app.services.telemetry_body import _fast_batches

    for name in ("plain", "batch id", "null batch id"):
        assert _fast_batches(RAW[name], LIMITS, valve_id="v1") is not None, name
    for name in ("nested array", "nested at the end", "duplicate key", "duplicate batch id key", "byte-order mark",
                 "uint64",
                 "escaped bracket in batch id", "big integer", "null sample", "lone surrogate"):
        assert _fast_batches(RAW[name], LIMITS, valve_id="v1") is None, name


def test_a_reused_parser_leaves_the_batches_it_parsed_before_intact():
    import threading

    def body(k: int) -> bytes:
        return orjson.dumps({"batch_id": f"b{k}", "t": [k + 0.1 * i for i in range(20)],
                             "command_ma": [4.0 + k % 16] * 20, "position_deg": [float(k % 90)] * 20})

    def check(first: int, results: list) -> None:
        batches = [(k, parse_valve_batch(body(k), "v1", LIMITS)) for k in range(first, first + 200)]
        results.append(all(b.batch_id == f"b{k}" and b.t_s[0] == k and b.command_ma[0] == 4.0 + k % 16
                           and b.position_deg[-1] == float(k % 90) for k, b in batches))

    results: list = []
    threads = [threading.Thread(target=check, args=(1000 * i, results)) for i in range(4)]
    for thread in threads:
        thread.start()
    check(10_000, results)
    for thread in threads:
        thread.join()
    assert results == [True] * 5


def _gate_reference(t, u, y, limits: TelemetryLimits) -> int:
    """The fast path's checks as the array expressions they were before the one-pass kernel:
    0 fails, 1 passes with every command in the loop band, 2 passes with loop faults."""
    if not (np.isfinite(t).all() and np.isfinite(u).all() and np.isfinite(y).all()):
        return 0
    if t.max() > limits.max_t_s or not (np.diff(t) > 0).all():
        return 0
    if ((u < limits.command_ma_min) | (u > limits.command_ma_max)).any():
        return 0
    if ((y < limits.position_deg_min) | (y > limits.position_deg_max)).any():
        return 0
    inside = (u >= limits.loop_fault_ma_low) & (u <= limits.loop_fault_ma_high)
    return 1 if inside.all() else 2


def _edgy(values):
    return st.one_of(st.floats(allow_nan=True, allow_infinity=True), st.sampled_from(values))


@settings(max_examples=400, deadline=None)
@given(data=st.data(), n=st.integers(1, 12))
def test_the_one_pass_sample_check_decides_as_the_array_checks(data, n):
    """Every batch the kernel lets through the fast path (and whether it holds loop faults) is
    what the array checks decide, on values at and past every limit, NaN and infinities."""
    from app.services.telemetry_body import _samples_pass
    lim = LIMITS
    t = np.array(data.draw(st.lists(_edgy([0.0, -0.0, 1.0, 2.0, lim.max_t_s, np.nextafter(lim.max_t_s, np.inf)]),
                                    min_size=n, max_size=n)))
    if data.draw(st.booleans()):
        t = np.sort(t)  # mostly increasing, ties and NaN included
    u = np.array(data.draw(st.lists(_edgy([lim.command_ma_min, lim.command_ma_max, lim.loop_fault_ma_low,
                                           lim.loop_fault_ma_high, 3.0, 12.0, 24.5, -0.1]), min_size=n, max_size=n)))
    y = np.array(data.draw(st.lists(_edgy([lim.position_deg_min, lim.position_deg_max, 45.0, -20.5, 110.5]),
                                    min_size=n, max_size=n)))
    t, u, y = (np.frombuffer(a.tobytes(), dtype=np.float64) for a in (t, u, y))  # read-only, as parsed
    got = _samples_pass(t, u, y, lim.max_t_s, lim.command_ma_min, lim.command_ma_max, lim.position_deg_min,
                        lim.position_deg_max, lim.loop_fault_ma_low, lim.loop_fault_ma_high)
    assert got == _gate_reference(t, u, y, lim)


def test_a_loop_fault_body_takes_the_fast_path_with_its_mask():
    from app.services.telemetry_body import _fast_batches
    raw = b'{"t": [1, 2, 3], "command_ma": [4, 3.0, 21.5], "position_deg": [0, 1, 2]}'
    fast = _fast_batches(raw, LIMITS, valve_id="v1")
    assert fast is not None and fast[0].in_loop_band.tolist() == [True, False, False]
    assert fast[0].loop_faults == 2
    plain = _fast_batches(RAW["plain"], LIMITS, valve_id="v1")
    assert plain is not None and plain[0].in_loop_band is None
