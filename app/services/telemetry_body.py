"""The telemetry body parser, first step of ingestion: raw request bytes -> validated
``ParsedBatch`` values (float64 arrays, vectorized checks: a pydantic ``list[float]`` is far
slower at 100k samples); every error names the field, the sample index and the problem."""

from __future__ import annotations

import math
import threading
import time
from dataclasses import dataclass
from typing import Any

import numpy as np
import orjson
import simdjson
from numba import njit

from app.errors import InvalidInput, Loc, PayloadTooLarge, echo
from app.schemas.identifiers import ID_RE, ID_RULE, MAX_BATCH_ID_LENGTH, TEXT_RE
from app.schemas.json_body import reject_duplicate_keys
from app.settings import Settings

ARRAY_FIELDS = ("t", "command_ma", "position_deg")
BATCH_FIELDS = frozenset((*ARRAY_FIELDS, "batch_id"))
FLEET_BATCH_FIELDS = BATCH_FIELDS | {"valve_id"}
_NUMBER_TYPES = frozenset((float, int))


@dataclass(frozen=True, slots=True)
class TelemetryLimits:
    """What a body may hold; the values (and their defaults) are the ``Settings`` fields."""

    max_samples: int
    max_batches: int
    max_valve_batches: int
    max_t_s: float  # latest acceptable sample time: the server's clock plus the tolerance
    future_tolerance_s: float
    command_ma_min: float
    command_ma_max: float
    loop_fault_ma_low: float
    loop_fault_ma_high: float
    position_deg_min: float
    position_deg_max: float

    @classmethod
    def from_settings(cls, settings: Settings, *, now_s: float) -> "TelemetryLimits":
        """The limits of a request received at ``now_s`` (Unix time, s)."""
        return cls(
            max_samples=settings.max_batch_samples,
            max_batches=settings.max_request_batches,
            max_valve_batches=settings.max_valve_batches_per_request,
            max_t_s=now_s + settings.future_tolerance_s,
            future_tolerance_s=settings.future_tolerance_s,
            command_ma_min=settings.command_ma_min,
            command_ma_max=settings.command_ma_max,
            loop_fault_ma_low=settings.loop_fault_ma_low,
            loop_fault_ma_high=settings.loop_fault_ma_high,
            position_deg_min=settings.position_deg_min,
            position_deg_max=settings.position_deg_max,
        )


@dataclass(frozen=True, slots=True)
class ParsedBatch:
    """One validated batch: equal-length float64 arrays, t strictly increasing."""

    valve_id: str
    batch_id: str | None
    t_s: np.ndarray
    command_ma: np.ndarray
    position_deg: np.ndarray
    loc: tuple[str | int, ...] = ("body",)  # where the batch sits in the request
    # samples whose command is inside the NAMUR NE 43 band (what the filter sees); None: all are
    in_loop_band: np.ndarray | None = None

    @property
    def n(self) -> int:
        return int(self.t_s.shape[0])

    @property
    def loop_faults(self) -> int:
        """Samples with a loop-fault command (below 3.6 mA or above 21 mA by default)."""
        return 0 if self.in_loop_band is None else int(self.n - np.count_nonzero(self.in_loop_band))


def loop_band(command_ma: np.ndarray, *, low_ma: float, high_ma: float) -> np.ndarray | None:
    """The NE 43 mask of a batch's commands (inside [low_ma, high_ma]), None when every sample is
    inside the band."""
    inside = (command_ma >= low_ma) & (command_ma <= high_ma)
    return None if inside.all() else inside


def _loop_band(command_ma: np.ndarray, limits: TelemetryLimits) -> np.ndarray | None:
    return loop_band(command_ma, low_ma=limits.loop_fault_ma_low, high_ma=limits.loop_fault_ma_high)


def _loads(body: bytes) -> Any:
    if not body:
        raise InvalidInput("request body is empty; expected a JSON object", loc=("body",),
                           type_="json_invalid")
    try:
        obj = orjson.loads(body)
    except orjson.JSONDecodeError as exc:
        raise InvalidInput(f"request body is not valid JSON: {exc}", loc=("body",),
                           type_="json_invalid") from exc
    reject_duplicate_keys(body)
    return obj


def _float_array(value: Any, loc: Loc, limits: TelemetryLimits) -> np.ndarray:
    field = loc[-1]
    if not isinstance(value, list):
        raise InvalidInput(f"{field} must be an array of numbers, was {type(value).__name__}",
                           loc=loc, type_="list_type")
    if not value:
        raise InvalidInput(f"{field} must contain at least 1 sample, was empty", loc=loc,
                           type_="too_short")
    if len(value) > limits.max_samples:
        raise PayloadTooLarge(
            f"{field} has {len(value)} samples; a batch holds at most {limits.max_samples}",
            loc=loc,
        )
    # JSON true/false and numeric strings would convert silently; check element types in C
    if not set(map(type, value)) <= _NUMBER_TYPES:
        for index, item in enumerate(value):
            if type(item) not in _NUMBER_TYPES:
                raise InvalidInput(f"{field}[{index}] must be a number, was {echo(item)}",
                                   loc=(*loc, index), type_="float_type")
    try:
        array = np.array(value, dtype=np.float64)
    except OverflowError as exc:  # an integer beyond float64
        raise InvalidInput(f"{field} holds a number too large for float64: {exc}", loc=loc,
                           type_="finite_number") from exc
    bad = ~np.isfinite(array)
    if bad.any():
        index = int(np.argmax(bad))
        raise InvalidInput(f"{field}[{index}] must be finite, was {echo(value[index])}",
                           loc=(*loc, index), type_="finite_number")
    return array


def _check_band(array: np.ndarray, lo: float, hi: float, loc: Loc, unit: str, why: str) -> None:
    outside = (array < lo) | (array > hi)
    if outside.any():
        index = int(np.argmax(outside))
        field = loc[-1]
        raise InvalidInput(
            f"{field}[{index}] = {float(array[index])!r} {unit} is outside {lo:g}..{hi:g} {unit} ({why})",
            loc=(*loc, index), type_="out_of_range",
        )


def _check_id(value: Any, loc: Loc, what: str) -> str:
    if not isinstance(value, str) or not ID_RE.fullmatch(value):
        raise InvalidInput(f"{what} must be {ID_RULE}, was {echo(value)}", loc=loc,
                           type_="string_pattern_mismatch")
    return value


def _batch(obj: Any, loc: Loc, limits: TelemetryLimits, *, valve_id: str | None) -> ParsedBatch:
    if not isinstance(obj, dict):
        raise InvalidInput(f"a telemetry batch must be a JSON object, was {type(obj).__name__}",
                           loc=loc, type_="dict_type")
    allowed = BATCH_FIELDS if valve_id is not None else FLEET_BATCH_FIELDS
    unknown = sorted(set(obj) - allowed)
    if unknown:
        raise InvalidInput(f"unknown field {echo(unknown[0])}; a batch has {', '.join(sorted(allowed))}",
                           loc=(*loc, unknown[0][:64]), type_="extra_forbidden")
    if valve_id is None:
        if "valve_id" not in obj:
            raise InvalidInput("valve_id is required", loc=(*loc, "valve_id"), type_="missing")
        valve_id = _check_id(obj["valve_id"], (*loc, "valve_id"), "valve_id")
    batch_id = obj.get("batch_id")
    if batch_id is not None and not _valid_batch_id(batch_id):
        raise InvalidInput(
            f"batch_id must be a string of 1 to {MAX_BATCH_ID_LENGTH} characters without control "
            f"characters, was {echo(batch_id)}", loc=(*loc, "batch_id"), type_="string_type")
    arrays = {}
    for field in ARRAY_FIELDS:
        if field not in obj:
            raise InvalidInput(f"{field} is required", loc=(*loc, field), type_="missing")
        arrays[field] = _float_array(obj[field], (*loc, field), limits)
    n = arrays["t"].shape[0]
    for field in ("command_ma", "position_deg"):
        if arrays[field].shape[0] != n:
            raise InvalidInput(
                f"{field} has {arrays[field].shape[0]} samples but t has {n}; the arrays must "
                "have equal lengths", loc=(*loc, field), type_="length_mismatch")
    t = arrays["t"]
    not_increasing = np.diff(t) <= 0
    if not_increasing.any():
        index = int(np.argmax(not_increasing)) + 1
        raise InvalidInput(
            f"t must be strictly increasing: t[{index}] = {float(t[index])!r} is not after "
            f"t[{index - 1}] = {float(t[index - 1])!r}", loc=(*loc, "t", index), type_="not_increasing")
    ahead = t > limits.max_t_s
    if ahead.any():
        index = int(np.argmax(ahead))
        raise InvalidInput(
            f"t[{index}] = {float(t[index])!r} s is more than {limits.future_tolerance_s:g} s ahead "
            f"of the server's clock ({limits.max_t_s - limits.future_tolerance_s:.3f} s, Unix time)",
            loc=(*loc, "t", index), type_="future_time")
    _check_band(arrays["command_ma"], limits.command_ma_min, limits.command_ma_max,
                (*loc, "command_ma"), "mA", "not a reading of a 4-20 mA loop, even a faulty one")
    _check_band(arrays["position_deg"], limits.position_deg_min, limits.position_deg_max,
                (*loc, "position_deg"), "deg", "not a plausible quarter-turn position reading")
    return ParsedBatch(valve_id=valve_id, batch_id=batch_id, t_s=t,
                          command_ma=arrays["command_ma"], position_deg=arrays["position_deg"],
                          loc=tuple(loc), in_loop_band=_loop_band(arrays["command_ma"], limits))


def _valid_batch_id(batch_id: Any) -> bool:
    return (isinstance(batch_id, str) and 1 <= len(batch_id) <= MAX_BATCH_ID_LENGTH
            and TEXT_RE.fullmatch(batch_id) is not None)


def _check_valve_batches(batches: list[ParsedBatch], limits: TelemetryLimits) -> list[ParsedBatch]:
    """413 for a request that carries more than ``max_valve_batches`` batches of one valve."""
    counts: dict[str, int] = {}
    for b in batches:
        counts[b.valve_id] = counts.get(b.valve_id, 0) + 1
        if counts[b.valve_id] > limits.max_valve_batches:
            raise PayloadTooLarge(
                f"valve {b.valve_id!r} has more than {limits.max_valve_batches} batches in this "
                "request, the most one request may carry for one valve; merge them or send them "
                "in later requests", loc=(*b.loc, "valve_id"))
    return batches


def parse_valve_batch(body: bytes, valve_id: str, limits: TelemetryLimits) -> ParsedBatch:
    """Body of ``POST /valves/{valve_id}/telemetry``."""
    fast = _fast_batches(body, limits, valve_id=valve_id)
    if fast is not None:
        return fast[0]
    return _batch(_loads(body), ("body",), limits, valve_id=valve_id)


def parse_fleet_batches(body: bytes, limits: TelemetryLimits) -> list[ParsedBatch]:
    """Body of ``POST /telemetry``: ``{"batches": [...]}``; every batch is validated."""
    fast = _fast_batches(body, limits, valve_id=None)
    if fast is not None:
        return _check_valve_batches(fast, limits)
    obj = _loads(body)
    if not isinstance(obj, dict) or "batches" not in obj:
        raise InvalidInput('the body must be a JSON object {"batches": [...]}', loc=("body",),
                           type_="missing")
    unknown = sorted(set(obj) - {"batches"})
    if unknown:
        raise InvalidInput(f"unknown field {echo(unknown[0])}", loc=("body", unknown[0][:64]),
                           type_="extra_forbidden")
    batches = obj["batches"]
    if not isinstance(batches, list) or not batches:
        raise InvalidInput("batches must be a non-empty array of telemetry batches",
                           loc=("body", "batches"), type_="list_type")
    if len(batches) > limits.max_batches:
        raise PayloadTooLarge(
            f"batches has {len(batches)} entries; a request holds at most {limits.max_batches}",
            loc=("body", "batches"))
    return _check_valve_batches([_batch(item, ("body", "batches", i), limits, valve_id=None)
                                 for i, item in enumerate(batches)], limits)


# -- the fast path for valid bodies -----------------------------------------------------------------
#
# simdjson parses the body and copies each numeric array straight into a float64 buffer, with no
# Python float per sample (orjson + np.array spends ~3x as long on a 60,000-sample request).
# Every check of ``_batch`` is then made once over all batches with a few numpy calls. Whatever
# is not plainly valid (anything simdjson or a check refuses, duplicate keys, nested arrays)
# returns None, and the body goes through the batch-by-batch path above, which reports the
# first problem exactly; tests hold the two paths to the same outcome on every input.


# A parser allocates its buffers on first use, half of a 600-sample body's parse; parsers are not
# thread-safe, so each thread keeps one for small bodies (it holds the capacity of the largest
# body it parsed; a large body's parse is not dominated by the allocation). Nothing of a document
# is used after the call that parsed it (the columns are copies, the strings Python's).
_REUSED_PARSER_MAX_BYTES = 256 * 1024
_thread = threading.local()


def _parser(body_bytes: int) -> simdjson.Parser:
    if body_bytes > _REUSED_PARSER_MAX_BYTES:
        return simdjson.Parser()
    parser = getattr(_thread, "parser", None)
    if parser is None:
        parser = _thread.parser = simdjson.Parser()
    return parser


@njit(cache=True, nogil=True)
def _samples_pass(t, u, y, max_t_s, command_ma_min, command_ma_max, position_deg_min, position_deg_max,
                  loop_fault_ma_low, loop_fault_ma_high):
    """Whether one batch's columns (equal lengths, n >= 1) pass every check of the full parser,
    in one pass: all finite, t strictly increasing and at most max_t_s, the command and the
    position inside their bands (a comparison with NaN fails). 0: they do not (the full parser
    then names the sample and the problem); 1: they do, every command inside the NE 43 loop
    band; 2: they do, with loop-fault commands (``loop_band`` gives the mask)."""
    previous = -math.inf
    faults = False
    for i in range(t.shape[0]):
        ti, ui, yi = t[i], u[i], y[i]
        if not (previous < ti <= max_t_s and math.isfinite(ti)):
            return 0
        if not (command_ma_min <= ui <= command_ma_max and position_deg_min <= yi <= position_deg_max):
            return 0
        if not (math.isfinite(ui) and math.isfinite(yi)):
            return 0
        if not (loop_fault_ma_low <= ui <= loop_fault_ma_high):
            faults = True
        previous = ti
    return 2 if faults else 1


def compile_sample_check() -> float:
    """Load (or compile) the fast path's sample check before requests arrive; returns seconds."""
    started = time.perf_counter()
    column = np.frombuffer(np.array([1.0, 2.0]).tobytes(), dtype=np.float64)  # read-only, as the parser's
    _samples_pass(column, column, column, 3.0, 0.0, 21.0, 0.0, 90.0, 3.6, 21.0)
    return time.perf_counter() - started


def _fast_batches(body: bytes, limits: TelemetryLimits, *,
                  valve_id: str | None) -> list[ParsedBatch] | None:
    if body.startswith(b"\xef\xbb\xbf"):  # simdjson skips a byte-order mark; JSON (and orjson) do not
        return None
    try:
        doc = _parser(len(body)).parse(body)
    except (ValueError, RuntimeError, TypeError):
        return None
    if valve_id is None:
        if not isinstance(doc, simdjson.Object) or list(doc.keys()) != ["batches"]:
            return None
        items = doc["batches"]
        if not isinstance(items, simdjson.Array) or not 1 <= len(items) <= limits.max_batches:
            return None
        allowed, expected_brackets = FLEET_BATCH_FIELDS, 1 + len(ARRAY_FIELDS) * len(items)
    else:
        items, allowed, expected_brackets = [doc], BATCH_FIELDS, len(ARRAY_FIELDS)
    rows = []
    try:
        for item in items:
            if not isinstance(item, simdjson.Object):
                return None
            keys = list(item.keys())
            if len(keys) != len(set(keys)) or not set(keys) <= allowed:
                return None
            vid = valve_id if valve_id is not None else item.get("valve_id")
            if not isinstance(vid, str) or not ID_RE.fullmatch(vid):
                return None
            batch_id = item.get("batch_id") if "batch_id" in keys else None  # a missing key's get costs 8 us
            if batch_id is not None:
                if not _valid_batch_id(batch_id):
                    return None
                expected_brackets += batch_id.count("[")
            columns = []
            for field in ARRAY_FIELDS:
                value = item.get(field)
                if not isinstance(value, simdjson.Array) or not 1 <= len(value) <= limits.max_samples:
                    return None
                column = np.frombuffer(value.as_buffer(of_type="d"), dtype=np.float64)
                if column.size != len(value):
                    return None
                columns.append(column)
            if not columns[0].size == columns[1].size == columns[2].size:
                return None
            rows.append((vid, batch_id, columns))
    except (TypeError, ValueError, RuntimeError):  # a column that is not all numbers
        return None
    # as_buffer flattens nested arrays: accept only when the body has no '[' but the known ones
    if body.count(b"[") != expected_brackets:
        return None
    masks = []
    for _, _, (t, u, y) in rows:
        passed = _samples_pass(t, u, y, limits.max_t_s, limits.command_ma_min, limits.command_ma_max,
                               limits.position_deg_min, limits.position_deg_max, limits.loop_fault_ma_low,
                               limits.loop_fault_ma_high)
        if not passed:
            return None
        masks.append(None if passed == 1 else _loop_band(u, limits))
    locs = [("body",)] if valve_id is not None else [("body", "batches", i) for i in range(len(rows))]
    return [ParsedBatch(valve_id=vid, batch_id=batch_id, t_s=cols[0], command_ma=cols[1],
                           position_deg=cols[2], loc=loc, in_loop_band=mask)
            for (vid, batch_id, cols), loc, mask in zip(rows, locs, masks)]
