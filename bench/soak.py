"""``python -m bench.soak`` (``make soak``): the service under steady load for a long time, on
loopback only. Two ``valve-health serve --no-worker`` processes and one ``valve-health worker``
on one PostgreSQL database (a private schema, dropped afterwards); a fleet of data loggers posts
each valve's next batch in turn at a steady total rate, alternating between the processes, with
dashboard reads and 1% hostile requests mixed in; half-way through, the valve model changes and
the worker refits its surrogate.

It prints throughput, p50/p99 latency, errors by kind (every hostile request must get the status
it deserves, everything else 200), each process's RSS after the first round and at the end
(growth < 10%), and checks that every acknowledged sample is in the database exactly once.
Exits 1 when a check fails, 2 on a bad argument. Bounded by ``--duration`` and ``--max-requests``.
"""

from __future__ import annotations

import argparse
import http.client
import ipaddress
import json
import math
import sys
import tempfile
import threading
import time
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import orjson
from sqlalchemy import text
from sqlalchemy.engine import make_url

from bench.processes import rss_mb, start_server, start_worker
from bench.service import MODEL, fresh_database, simulated_streams

API = "/api/v1"
DEFAULT_DATABASE = "postgresql://postgres@127.0.0.1:5432/test"
SAMPLES_PER_BATCH = 100  # 10 s of telemetry at 10 Hz
# keys long enough for any minimum the service may require
KEYS = {"admin": "soak-admin-" + "a" * 32, "ingest": "soak-ingest-" + "i" * 32, "read": "soak-read-" + "r" * 32}
HOSTILE_EVERY = 100  # one request in a hundred
RSS_GROWTH_LIMIT = 0.10


def _is_loopback_url(url: str) -> bool:
    host = make_url(url).host
    if not host or host == "localhost":
        return True  # no host: a Unix socket
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


@dataclass
class Tally:
    """What every thread saw, under one lock."""

    latency_s: dict[str, list[float]] = field(default_factory=dict)
    errors: Counter = field(default_factory=Counter)  # unexpected outcomes by kind
    hostile: Counter = field(default_factory=Counter)  # (kind, got expected status) -> count
    acknowledged: dict[str, list[tuple[str, int]]] = field(default_factory=dict)  # valve -> (batch_id, n)
    last_surrogate: dict[str, tuple[float, int | None]] = field(default_factory=dict)  # valve -> (at, version)
    requests: int = 0
    samples: int = 0
    lock: threading.Lock = field(default_factory=threading.Lock)

    def took(self, kind: str, seconds: float) -> None:
        with self.lock:
            self.latency_s.setdefault(kind, []).append(seconds)
            self.requests += 1


class Connection:
    """A keep-alive connection to one server that reconnects after any failure. A request that
    finds its idle connection closed by the server (its keep-alive timeout) is sent again once
    on a new one, as HTTP clients do; any other failure is the caller's to count."""

    def __init__(self, base_url: str) -> None:
        host, port = base_url.removeprefix("http://").split(":")
        self.host, self.port = host, int(port)
        self.conn: http.client.HTTPConnection | None = None

    def request(self, method: str, path: str, body: bytes | None, key: str | None) -> tuple[int, dict, bytes]:
        headers = {"content-type": "application/json"}
        if key:
            headers["authorization"] = f"Bearer {key}"
        reused = self.conn is not None
        try:
            return self._send(method, path, body, headers)
        except (BrokenPipeError, ConnectionResetError, http.client.RemoteDisconnected):
            if not reused:
                raise
            return self._send(method, path, body, headers)

    def _send(self, method: str, path: str, body: bytes | None, headers: dict) -> tuple[int, dict, bytes]:
        if self.conn is None:
            self.conn = http.client.HTTPConnection(self.host, self.port, timeout=60)
        try:
            self.conn.request(method, path, body=body, headers=headers)
            response = self.conn.getresponse()
            return response.status, dict(response.getheaders()), response.read()
        except (OSError, http.client.HTTPException):
            self.conn.close()
            self.conn = None
            raise


def _arrays(stream: dict, start: int, t_base: float) -> dict:
    sl = slice(start, start + SAMPLES_PER_BATCH)
    return {"t": (stream["t"][sl] + t_base).tolist(), "command_ma": stream["command_ma"][sl].tolist(),
            "position_deg": stream["position_deg"][sl].tolist()}


def _hostile(index: int, valve_id: str, stream: dict, t_base: float) -> tuple[str, str, bytes, str | None, int]:
    """The ``index``-th hostile request: (kind, path, body, key, the status it must get). It goes
    to a valve whose last batch was just acknowledged, so a stale one is certainly stale."""
    path = f"{API}/valves/{valve_id}/telemetry"
    good = _arrays(stream, 0, t_base)
    ingest = KEYS["ingest"]
    cases = [
        ("invalid_json", path, b'{"t": [1, 2', ingest, 422),
        ("nan_literal", path, b'{"t": [NaN], "command_ma": [12.0], "position_deg": [45.0]}', ingest, 422),
        ("command_out_of_band", path, orjson.dumps({**good, "command_ma": [25.0] * len(good["t"])}), ingest, 422),
        ("t_not_increasing", path, orjson.dumps({**good, "t": good["t"][::-1]}), ingest, 422),
        ("length_mismatch", path, orjson.dumps({**good, "position_deg": good["position_deg"][:-1]}), ingest, 422),
        ("numbers_as_strings", path, orjson.dumps({**good, "t": [str(t) for t in good["t"]]}), ingest, 422),
        ("stale_batch", path, orjson.dumps({**good, "t": [t - 1e5 for t in good["t"]], "batch_id": f"stale-{index}"}),
         ingest, 409),
        ("unknown_valve", f"{API}/valves/NO-SUCH-{index}/telemetry", orjson.dumps(good), ingest, 404),
        ("unknown_key", path, orjson.dumps(good), "not-a-key-" + "x" * 32, 401),
        ("read_key_posts", path, orjson.dumps(good), KEYS["read"], 403),
    ]
    return cases[index % len(cases)]


class Soak:
    def __init__(self, args: argparse.Namespace, servers: list, streams: list[dict], t_base: float) -> None:
        self.args, self.servers, self.streams, self.t_base = args, servers, streams, t_base
        self.valve_ids = [f"SOAK-{i:05d}" for i in range(args.valves)]
        self.tally = Tally()
        self.start = 0.0
        self.deadline = 0.0

    def _send_batch(self, conns: list[Connection], r: int, i: int) -> None:
        vid = self.valve_ids[i]
        stream = self.streams[i % len(self.streams)]
        body = orjson.dumps({"batch_id": f"{vid}-{r:05d}", **_arrays(stream, r * SAMPLES_PER_BATCH, self.t_base)})
        first = (i + r) % len(conns)
        for attempt in range(1000):  # a batch is retried (same batch_id) until it is answered
            conn = conns[(first + attempt) % len(conns)]
            started = time.perf_counter()
            try:
                status, headers, data = conn.request("POST", f"{API}/valves/{vid}/telemetry", body, KEYS["ingest"])
            except (OSError, http.client.HTTPException) as exc:
                with self.tally.lock:
                    self.tally.errors[f"POST telemetry: {type(exc).__name__}"] += 1
                time.sleep(0.5)
                continue
            self.tally.took("post_telemetry", time.perf_counter() - started)
            if status == 200:
                answer = orjson.loads(data)
                with self.tally.lock:
                    self.tally.acknowledged.setdefault(vid, []).append((f"{vid}-{r:05d}", SAMPLES_PER_BATCH))
                    self.tally.samples += answer["accepted"]
                    self.tally.last_surrogate[vid] = (time.monotonic(), answer["prognosis"]["surrogate_version"])
                    if answer["duplicate"]:
                        self.tally.errors["POST telemetry: acknowledged as a duplicate"] += 1
                return
            with self.tally.lock:
                self.tally.errors[f"POST telemetry: {status}"] += 1
            if status not in (429, 503):
                return
            time.sleep(min(float(headers.get("Retry-After", "1")), 5.0))

    def _send_hostile(self, conn: Connection, index: int, i: int) -> None:
        kind, path, body, key, expected = _hostile(index, self.valve_ids[i], self.streams[i % len(self.streams)],
                                                   self.t_base)
        started = time.perf_counter()
        try:
            status, _, _ = conn.request("POST", path, body, key)
        except (OSError, http.client.HTTPException) as exc:
            status = type(exc).__name__
        self.tally.took("hostile", time.perf_counter() - started)
        with self.tally.lock:
            self.tally.hostile[(kind, status == expected)] += 1
            if status != expected:
                self.tally.errors[f"hostile {kind}: {status}, expected {expected}"] += 1

    def _read(self, conn: Connection, path: str, kind: str) -> None:
        started = time.perf_counter()
        try:
            status, _, _ = conn.request("GET", path, None, KEYS["read"])
        except (OSError, http.client.HTTPException) as exc:
            status = type(exc).__name__
        self.tally.took(kind, time.perf_counter() - started)
        if status != 200:
            with self.tally.lock:
                self.tally.errors[f"GET {kind}: {status}"] += 1

    def logger(self, k: int, threads: int) -> None:
        """Thread ``k`` owns valves k, k + threads, ...: each valve's batches go out in order."""
        conns = [Connection(s.base_url) for s in self.servers]
        n, rate = len(self.valve_ids), self.args.rate
        for r in range(self.rounds):
            for i in range(k, n, threads):
                j = r * n + i  # this request's place in the fleet's schedule
                due = self.start + j / rate
                # bounded by the wall clock too: a service that falls behind does not stretch the run
                if max(due, time.monotonic()) > self.deadline or j >= self.args.max_requests:
                    return
                wait = due - time.monotonic()
                if wait > 0:
                    time.sleep(wait)
                self._send_batch(conns, r, i)
                if j % HOSTILE_EVERY == HOSTILE_EVERY // 2 and r > 0:
                    self._send_hostile(conns[j % len(conns)], j // HOSTILE_EVERY, i)
                if j % 20 == 10:
                    self._read(conns[j % len(conns)], f"{API}/valves/{self.valve_ids[i]}/prognosis", "get_prognosis")
                if j % 100 == 0:
                    self._read(conns[j % len(conns)], f"{API}/valves?sort=rul&limit=100", "list_valves")

    @property
    def rounds(self) -> int:
        return math.ceil(self.args.duration * self.args.rate / len(self.valve_ids)) + 1


def _put(base_url: str, path: str, body: dict) -> int:
    conn = Connection(base_url)
    status, _, data = conn.request("PUT", f"{API}{path}", orjson.dumps(body), KEYS["admin"])
    if status not in (200, 201):
        raise RuntimeError(f"PUT {path}: {status} {data[:300]!r}")
    return orjson.loads(data).get("version", 0)


def _surrogate(base_url: str) -> dict:
    status, _, data = Connection(base_url).request("GET", f"{API}/models/soak", None, KEYS["read"])
    return orjson.loads(data)


def _wait_ready(base_url: str, version: int, timeout_s: float = 300.0) -> float:
    started = time.monotonic()
    while time.monotonic() - started < timeout_s:
        model = _surrogate(base_url)
        if model["version"] == version and model["surrogate"]["status"] == "ready":
            return time.monotonic()
        if model["surrogate"]["status"] == "failed":
            raise RuntimeError(f"surrogate of version {version} failed: {model['surrogate']['message']}")
        time.sleep(0.2)
    raise RuntimeError(f"surrogate of version {version} not ready within {timeout_s:.0f} s")


def _percentiles_ms(values: list[float]) -> str:
    if not values:
        return "-"
    p50, p99 = np.percentile(np.asarray(values) * 1e3, [50, 99])
    return f"p50 {p50:.1f} ms, p99 {p99:.1f} ms, max {max(values) * 1e3:.0f} ms ({len(values)})"


def _stored(url: str) -> tuple[dict[tuple[str, str], int], dict[str, tuple[int, int]]]:
    """(valve_id, batch_id) -> rows stored, and valve -> (samples, batches) of its state."""
    from app.db.engine import make_engine

    engine = make_engine(url)
    try:
        with engine.connect() as conn:
            rows = conn.execute(text("SELECT valve_id, batch_id, count(*), sum(n) FROM telemetry_batches "
                                     "GROUP BY valve_id, batch_id")).all()
            states = conn.execute(text("SELECT valve_id, samples, batches FROM valves")).all()
    finally:
        engine.dispose()
    return ({(v, b): c for v, b, c, _ in rows}, {v: (s, b) for v, s, b in states})


def run(args: argparse.Namespace) -> dict:
    tmp = Path(tempfile.mkdtemp(prefix="valve-health-soak-"))
    report: dict = {"command": " ".join(sys.argv), "valves": args.valves, "rate_per_s": args.rate,
                    "duration_s": args.duration}
    note = print if not args.quiet else (lambda *_: None)
    env = {"VALVE_HEALTH_API_KEYS": ",".join(f"{k}:{role}" for role, k in KEYS.items()),
           "VALVE_HEALTH_WORKER_POLL_S": "0.5"}
    seconds = (args.duration * args.rate / args.valves + 2) * SAMPLES_PER_BATCH / 10 + 20
    note(f"simulating telemetry ({seconds:.0f} s per valve kind)")
    streams = simulated_streams(6, seconds)
    t_base = time.time() - 2 * 86400 - seconds  # history, well behind the server's clock
    with fresh_database(args.database, str(tmp)) as url:
        note("starting two API processes and a worker")
        first = start_server(url, env=env, worker=False, log_dir=tmp)  # applies the migrations
        processes = [first]
        try:
            processes.append(start_server(url, env=env, worker=False, log_dir=tmp))
            processes.append(start_worker(url, env=env, log_dir=tmp, poll_s=0.5))
            servers = processes[:2]
            _put(first.base_url, "/models/soak", MODEL)
            _wait_ready(first.base_url, 1)
            note(f"registering {args.valves} valves")
            for i in range(args.valves):
                _put(servers[i % 2].base_url, f"/valves/SOAK-{i:05d}", {"model_id": "soak", "site": f"site-{i % 8}"})
            soak = Soak(args, servers, streams, t_base)
            threads = [threading.Thread(target=soak.logger, args=(k, args.threads), daemon=True)
                       for k in range(args.threads)]
            soak.start = time.monotonic() + 0.5
            soak.deadline = soak.start + args.duration
            note(f"soaking for {args.duration:.0f} s at {args.rate:g} batches/s")
            for t in threads:
                t.start()
            first_round_s = args.valves / args.rate
            time.sleep(max(0.0, soak.start + first_round_s - time.monotonic()))
            rss_start = [rss_mb(p.pid) for p in processes]
            time.sleep(max(0.0, soak.start + args.duration / 2 - time.monotonic()))
            changed_at = time.monotonic()
            version = _put(first.base_url, "/models/soak", {**MODEL, "friction": MODEL["friction"] * 1.05})
            ready_at = _wait_ready(first.base_url, version)
            report["model_change"] = {"version": version, "at_s": changed_at - soak.start,
                                      "ready_after_s": ready_at - changed_at}
            for t in threads:
                t.join(args.duration + 120)
            elapsed = time.monotonic() - soak.start
            rss_end = [rss_mb(p.pid) for p in processes]
            alive = [p.alive() for p in processes]
        finally:
            for p in processes:
                p.stop()
        stored, states = _stored(url)

    tally = soak.tally
    acknowledged = {(vid, bid): n for vid, items in tally.acknowledged.items() for bid, n in items}
    twice = sum(1 for key in acknowledged if stored.get(key, 0) > 1)
    missing = sum(1 for key in acknowledged if stored.get(key, 0) == 0)
    unacknowledged = sum(1 for key in stored if key not in acknowledged)
    state_mismatch = sum(1 for vid in soak.valve_ids
                         if states.get(vid, (0, 0)) != (sum(n for _, n in tally.acknowledged.get(vid, [])),
                                                        len(tally.acknowledged.get(vid, []))))
    after_change = [v for at, v in tally.last_surrogate.values() if at > ready_at + 1.0]
    names = ["api-1", "api-2", "worker"]
    report.update({
        "elapsed_s": elapsed, "requests": tally.requests, "batches_acknowledged": len(acknowledged),
        "samples_acknowledged": tally.samples,
        "throughput": {"requests_per_s": tally.requests / elapsed, "batches_per_s": len(acknowledged) / elapsed,
                       "samples_per_s": tally.samples / elapsed},
        "latency": {kind: _percentiles_ms(v) for kind, v in sorted(tally.latency_s.items())},
        "errors": dict(tally.errors),
        "hostile": {f"{kind} {'as expected' if ok else 'UNEXPECTED'}": c for (kind, ok), c in sorted(tally.hostile.items())},
        "rss_mb": {name: {"start": round(s, 1), "end": round(e, 1), "growth": round(e / s - 1, 4)}
                   for name, s, e in zip(names, rss_start, rss_end)},
        "database": {"acknowledged_missing": missing, "acknowledged_stored_twice": twice,
                     "stored_unacknowledged": unacknowledged, "valve_state_mismatches": state_mismatch},
    })
    hostile_expected = sum(c for (_, ok), c in tally.hostile.items() if ok)
    report["checks"] = {
        "no errors apart from the deliberate bad input": not tally.errors,
        "hostile requests all answered as they deserve": hostile_expected > 0 and hostile_expected == sum(tally.hostile.values()),
        "every process alive": all(alive),
        f"API RSS growth < {RSS_GROWTH_LIMIT:.0%}": all(e < s * (1 + RSS_GROWTH_LIMIT)
                                                     for s, e in zip(rss_start[:2], rss_end[:2])),
        "every acknowledged sample stored exactly once": missing == twice == unacknowledged == state_mismatch == 0,
        "prognoses after the model change use its surrogate": bool(after_change) and set(after_change) == {version},
        "the service kept up with the requested rate (90%)":
            len(acknowledged) >= 0.9 * min(args.rate * args.duration, args.max_requests),
    }
    report["passed"] = all(report["checks"].values())
    return report


def _print(report: dict) -> None:
    t = report["throughput"]
    print(f"\nsoak: {report['valves']} valves, {report['rate_per_s']:g} batches/s of {SAMPLES_PER_BATCH} samples, "
          f"{report['elapsed_s']:.0f} s, two API processes and one worker on PostgreSQL")
    print(f"throughput: {t['requests_per_s']:.1f} requests/s, {t['batches_per_s']:.1f} batches/s, "
          f"{t['samples_per_s']:,.0f} samples/s ({report['requests']} requests, "
          f"{report['samples_acknowledged']:,} samples acknowledged)")
    for kind, text_ in report["latency"].items():
        print(f"latency {kind}: {text_}")
    m = report["model_change"]
    print(f"model changed at {m['at_s']:.0f} s to version {m['version']}; its surrogate ready {m['ready_after_s']:.1f} s later")
    print("errors:", report["errors"] or "none")
    print("hostile:", ", ".join(f"{k}: {v}" for k, v in report["hostile"].items()))
    for name, r in report["rss_mb"].items():
        print(f"RSS {name}: {r['start']:.0f} -> {r['end']:.0f} MB ({r['growth']:+.1%})")
    print("database:", ", ".join(f"{k} {v}" for k, v in report["database"].items()))
    for check, ok in report["checks"].items():
        print(f"[{'ok' if ok else 'FAIL'}] {check}")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m bench.soak", description=__doc__.split("\n\n")[0])
    parser.add_argument("--database", default=DEFAULT_DATABASE, help=f"PostgreSQL URL on loopback (default {DEFAULT_DATABASE})")
    parser.add_argument("--duration", type=float, default=600.0, help="seconds of load (default 600)")
    parser.add_argument("--valves", type=int, default=1000)
    parser.add_argument("--rate", type=float, default=50.0, help="batches per second over the fleet (default 50)")
    parser.add_argument("--threads", type=int, default=16, help="logger threads (default 16)")
    parser.add_argument("--max-requests", type=int, default=1_000_000, help="upper bound on batches sent")
    parser.add_argument("--json", default=None, help="also write the report to this file")
    parser.add_argument("--quiet", action="store_true")
    args = parser.parse_args(argv)
    if not args.database.startswith(("postgresql://", "postgres://")):
        print(f"python -m bench.soak: --database must be a postgresql:// URL, was {args.database.split('://')[0]}://...",
              file=sys.stderr)
        return 2
    if not _is_loopback_url(args.database):
        print("python -m bench.soak: the soak runs on loopback only; --database must name 127.0.0.1, ::1, "
              "localhost or a Unix socket", file=sys.stderr)
        return 2
    if not (args.duration > 0 and args.valves > 0 and args.rate > 0 and args.threads > 0 and args.max_requests > 0):
        print("python -m bench.soak: --duration, --valves, --rate, --threads and --max-requests must be positive",
              file=sys.stderr)
        return 2
    report = run(args)
    _print(report)
    if args.json:
        Path(args.json).write_text(json.dumps(report, indent=2, default=str))
    return 0 if report["passed"] else 1


if __name__ == "__main__":
    sys.exit(main())
