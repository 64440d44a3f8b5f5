"""End-to-end service figures: a real ``valve-health serve`` process on a fresh database,
driven over HTTP from this process.

- one valve, batches of 600 samples, one request at a time (samples/s)
- the fleet endpoint, 200 valves x 300 samples per request, one request at a time (samples/s)
- GET /valves/{id}/prognosis and GET /valves?sort=rul with 10,000 valves registered (p50/p99)
- the server's resident memory while 10,000 valves stream (MB, first and last reading)

The timed POSTs go out the way a data logger sends them: bodies encoded beforehand, one
keep-alive connection of the standard library's ``http.client`` (httpx, used for set-up, adds
~0.7 ms of its own per request on this machine, a fifth of a 600-sample request). The
reference filter (``bench.core``) runs between rounds of requests, so that each ratio compares
rates measured within the same minute: this host's speed drifts by up to 2x.
"""

from __future__ import annotations

import os
import shutil
import tempfile
import time
from collections.abc import Callable
from contextlib import contextmanager
from pathlib import Path

import http.client

import httpx
import numpy as np
import orjson

from bench.processes import rss_mb, server
from prognostics import ValveParams
from prognostics.simulate import Scenario, simulate

API = "/api/v1"
MODEL = {"inertia": 0.02, "motor_constant": 0.15, "resistance": 10.0, "friction": 1.0, "supply_voltage": 24.0,
         "deadband": 0.02, "min_steady_speed": 0.2, "position_noise": 0.2}


def simulated_streams(n_kinds: int, seconds: float) -> list[dict]:
    """A few simulated valves' telemetry, reused (time-shifted) across the fleet."""
    params = ValveParams()
    out = []
    for i in range(n_kinds):
        sim = simulate(Scenario(f"k{i}", 1e-3 * (1 + i % 3), 1e-5 * (i % 2), (1.0, 0.75, 0.5)[i % 3],
                                duration_s=seconds), params, rng=np.random.default_rng(100 + i))
        tel = sim.telemetry
        out.append({"t": tel.t_s, "command_ma": tel.command_ma, "position_deg": tel.position_deg})
    return out


def _batch(stream: dict, start: int, n: int, t_offset: float) -> dict:
    sl = slice(start, start + n)
    return {"t": (stream["t"][sl] + t_offset).tolist(), "command_ma": stream["command_ma"][sl].tolist(),
            "position_deg": stream["position_deg"][sl].tolist()}


def _setup(client: httpx.Client, valve_ids: list[str]) -> None:
    client.put(f"{API}/models/bench", json=MODEL).raise_for_status()
    deadline = time.time() + 120
    while client.get(f"{API}/models/bench").json()["surrogate"]["status"] != "ready":
        if time.time() > deadline:
            raise RuntimeError("surrogate not ready within 120 s")
        time.sleep(0.2)
    for vid in valve_ids:
        client.put(f"{API}/valves/{vid}", json={"model_id": "bench", "site": f"site-{hash(vid) % 8}"}).raise_for_status()


class Logger:
    """One keep-alive connection that POSTs pre-encoded JSON bodies."""

    def __init__(self, base: str) -> None:
        host, port = base.removeprefix("http://").split(":")
        self.connection = http.client.HTTPConnection(host, int(port), timeout=300)

    def post(self, path: str, body: bytes) -> bytes:
        self.connection.request("POST", path, body=body, headers={"content-type": "application/json"})
        response = self.connection.getresponse()
        data = response.read()
        if response.status != 200:
            raise RuntimeError(f"POST {path}: {response.status} {data[:500]!r}")
        return data

    def close(self) -> None:
        self.connection.close()


def _rounds(reference: Callable[[], float], requests: list[Callable[[], int]], per_round: int) -> dict:
    """Run ``requests`` (each returns the samples it sent) in rounds of ``per_round`` with the
    reference measured between rounds; a round's ratio is its rate over the mean of the
    reference runs just before and just after it, and the figure is the median ratio."""
    rates, refs, ratios, sent_all, time_all = [], [reference()], [], 0, 0.0
    for start in range(0, len(requests), per_round):
        sent, started = 0, time.perf_counter()
        for request in requests[start:start + per_round]:
            sent += request()
        elapsed = time.perf_counter() - started
        refs.append(reference())
        rates.append(sent / elapsed)
        ratios.append(sent / elapsed / (0.5 * (refs[-2] + refs[-1])))
        sent_all += sent
        time_all += elapsed
    return {"samples_per_s": sent_all / time_all, "samples_per_s_median_round": float(np.median(rates)),
            "reference_steps_per_s": float(np.median(refs)), "ratio": float(np.median(ratios)),
            "ratio_min": float(min(ratios)), "ratio_max": float(max(ratios)), "requests": len(requests),
            "rounds": len(ratios), "round_ratios": [round(r, 1) for r in ratios],
            "round_samples_per_s": [round(r) for r in rates], "round_reference_steps_per_s": [round(r) for r in refs]}


def _percentiles(samples: list[float]) -> dict:
    a = np.asarray(samples) * 1e3
    return {"p50_ms": float(np.percentile(a, 50)), "p99_ms": float(np.percentile(a, 99)), "n": int(a.size)}


@contextmanager
def fresh_database(database_url: str | None, tmp: str):
    """A URL to an empty database: a SQLite file in ``tmp``, or on PostgreSQL a new schema
    (the URL's search_path points at it) that is dropped afterwards."""
    if database_url is None:
        yield f"sqlite:///{tmp}/bench.db"
        return
    if not database_url.startswith(("postgresql", "postgres")):
        yield database_url
        return
    from urllib.parse import quote

    from sqlalchemy import text

    from app.db.engine import make_engine

    schema = f"bench_{os.getpid()}_{int(time.time())}"
    engine = make_engine(database_url)
    with engine.begin() as conn:
        conn.execute(text(f'CREATE SCHEMA "{schema}"'))
    sep = "&" if "?" in database_url else "?"
    try:
        yield f"{database_url}{sep}options={quote(f'-csearch_path={schema}')}"
    finally:
        with engine.begin() as conn:
            conn.execute(text(f'DROP SCHEMA "{schema}" CASCADE'))
        engine.dispose()


def run(database_url: str | None = None, *, fleet_valves: int = 10_000, note: Callable[[str], None] = print,
        reference: Callable[[], float]) -> dict:
    """The service figures; ``reference()`` measures the reference filter's steps/s (it is
    called between rounds of requests)."""
    tmp = tempfile.mkdtemp(prefix="valve-health-bench-")
    results: dict = {"database": (database_url or "sqlite").split("://")[0].split("+")[0]}
    try:
        with fresh_database(database_url, tmp) as url, server(url, log_dir=Path(tmp)) as proc, \
                httpx.Client(base_url=proc.base_url, timeout=300) as client:
            base, pid = proc.base_url, proc.pid
            streams = simulated_streams(6, 3600.0)
            ids = [f"V{i:05d}" for i in range(fleet_valves)]
            note(f"registering {fleet_valves} valves")
            _setup(client, ids)

            note("one valve, batches of 600 samples")
            stream = streams[0]
            n_req = 200
            per_stream = (len(stream["t"]) - 1) // 600
            bodies = [orjson.dumps(_batch(stream, 600 * (k % per_stream), 600, 3600.0 * (k // per_stream)))
                      for k in range(n_req + 1)]
            logger = Logger(base)
            single_path = f"{API}/valves/{ids[0]}/telemetry"
            first = time.perf_counter()
            logger.post(single_path, bodies[0])
            results["startup"] = {"ready_s": proc.ready_s, "first_batch_ms": (time.perf_counter() - first) * 1e3}
            queue = iter(bodies[1:])

            def single() -> int:
                logger.post(single_path, next(queue))
                return 600

            results["single_valve"] = _rounds(reference, [single] * n_req, per_round=20)

            note("fleet endpoint, 200 valves x 300 samples per request")
            per_req, n_samp = 200, 300
            cursor = {vid: 0 for vid in ids}
            rss = [rss_mb(pid)]

            def fleet_request(group: list[str]) -> bytes:
                batches = []
                for vid in group:
                    s = streams[int(vid[1:]) % len(streams)]
                    batches.append({"valve_id": vid, **_batch(s, cursor[vid], n_samp, 0.0)})
                    cursor[vid] += n_samp
                return orjson.dumps({"batches": batches})

            # every valve gets a first batch (also gives all 10,000 a prognosis for the GETs)
            groups = [ids[i:i + per_req] for i in range(1, len(ids), per_req)]
            fleet_bodies = iter([fleet_request(g) for g in groups])
            # encoding them can take longer than the server's keep-alive timeout on a busy host
            # (the next POST then fails with a broken pipe): a fresh connection for the timed part
            logger.close()
            logger = Logger(base)

            def fleet() -> int:
                logger.post(f"{API}/telemetry", next(fleet_bodies))
                rss.append(rss_mb(pid))
                return per_req * n_samp

            results["fleet"] = {**_rounds(reference, [fleet] * len(groups), per_round=5),
                                "valves_per_request": per_req, "samples_per_batch": n_samp}

            note("prognosis and fleet-page latency with 10,000 valves")
            rng = np.random.default_rng(0)
            lat = []
            for vid in rng.choice(ids[1:], 500):
                started = time.perf_counter()
                client.get(f"{API}/valves/{vid}/prognosis").raise_for_status()
                lat.append(time.perf_counter() - started)
            results["get_prognosis"] = _percentiles(lat)
            lat = []
            for _ in range(200):
                started = time.perf_counter()
                client.get(f"{API}/valves", params={"sort": "rul", "limit": 100}).raise_for_status()
                lat.append(time.perf_counter() - started)
            results["list_valves"] = _percentiles(lat)

            note("memory while the fleet keeps streaming")
            logger.close()  # idle through the GETs: past the server's keep-alive timeout
            logger = Logger(base)
            for g in groups * 2:
                logger.post(f"{API}/telemetry", fleet_request(g))
                rss.append(rss_mb(pid))
            logger.close()
            results["rss_mb"] = {"start": rss[0], "after_first_pass": rss[len(groups)], "end": rss[-1],
                                 "max": max(rss)}
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return results
