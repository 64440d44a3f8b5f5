"""End-to-end service figures: a real ``valve-health serve`` process on a fresh database,
driven over HTTP from this process.

- one valve, batches of 600 samples, one request at a time (samples/s)
- the fleet endpoint, 200 valves x 300 samples per request (samples/s)
- GET /valves/{id}/prognosis and GET /valves?sort=rul with 10,000 valves registered (p50/p99)
- the server's resident memory while 10,000 valves stream (MB, first and last reading)
"""

from __future__ import annotations

import os
import shutil
import socket
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from contextlib import contextmanager
from pathlib import Path

import httpx
import numpy as np
import orjson

from prognostics import ValveParams
from prognostics.simulate import Scenario, simulate

API = "/api/v1"
MODEL = {"inertia": 0.02, "motor_constant": 0.15, "resistance": 10.0, "friction": 1.0, "supply_voltage": 24.0,
         "deadband": 0.02, "min_steady_speed": 0.2, "position_noise": 0.2}


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@contextmanager
def server(database_url: str):
    """A ``valve-health serve`` subprocess on 127.0.0.1; yields (base_url, pid)."""
    port = _free_port()
    env = {**os.environ, "VALVE_HEALTH_DATABASE_URL": database_url, "VALVE_HEALTH_API_KEYS": ""}
    proc = subprocess.Popen([sys.executable, "-m", "app.cli", "serve", "--port", str(port), "--log-level", "warning"],
                            env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    base = f"http://127.0.0.1:{port}"
    started = time.perf_counter()
    try:
        deadline = time.time() + 120
        while time.time() < deadline:
            if proc.poll() is not None:
                raise RuntimeError(f"server exited: {proc.stderr.read().decode()[-2000:]}")
            try:
                if httpx.get(base + "/healthz", timeout=1).status_code == 200:
                    break
            except httpx.HTTPError:
                time.sleep(0.2)
        else:
            raise RuntimeError("server did not start within 120 s")
        STARTUP["ready_s"] = time.perf_counter() - started
        yield base, proc.pid
    finally:
        proc.terminate()
        try:
            proc.wait(timeout=20)
        except subprocess.TimeoutExpired:
            proc.kill()


STARTUP: dict[str, float] = {}


def rss_mb(pid: int) -> float:
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024.0
    return float("nan")


def _streams(n_kinds: int, seconds: float) -> list[dict]:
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


def _percentiles(samples: list[float]) -> dict:
    a = np.asarray(samples) * 1e3
    return {"p50_ms": float(np.percentile(a, 50)), "p99_ms": float(np.percentile(a, 99)), "n": int(a.size)}


def run(database_url: str | None = None, *, fleet_valves: int = 10_000, note: Callable[[str], None] = print) -> dict:
    tmp = tempfile.mkdtemp(prefix="valve-health-bench-")
    url = database_url or f"sqlite:///{tmp}/bench.db"
    results: dict = {"database": url.split("://")[0]}
    try:
        with server(url) as (base, pid), httpx.Client(base_url=base, timeout=300) as client:
            streams = _streams(6, 3600.0)
            ids = [f"V{i:05d}" for i in range(fleet_valves)]
            note(f"registering {fleet_valves} valves")
            _setup(client, ids)

            note("one valve, batches of 600 samples")
            stream = streams[0]
            n_req = 40
            bodies = [orjson.dumps(_batch(stream, 600 * k, 600, 0.0)) for k in range(n_req + 1)]
            headers = {"content-type": "application/json"}
            first = time.perf_counter()
            client.post(f"{API}/valves/{ids[0]}/telemetry", content=bodies[0], headers=headers).raise_for_status()
            results["startup"] = {"ready_s": STARTUP["ready_s"], "first_batch_ms": (time.perf_counter() - first) * 1e3}
            started = time.perf_counter()
            for body in bodies[1:]:  # bodies are encoded beforehand: the logger's work is not timed
                client.post(f"{API}/valves/{ids[0]}/telemetry", content=body, headers=headers).raise_for_status()
            elapsed = time.perf_counter() - started
            results["single_valve"] = {"samples_per_s": n_req * 600 / elapsed, "requests": n_req}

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
            timings, sent = [], 0
            bodies = [fleet_request(g) for g in groups]
            for body in bodies:
                started = time.perf_counter()
                r = client.post(f"{API}/telemetry", content=body, headers={"content-type": "application/json"})
                r.raise_for_status()
                timings.append(time.perf_counter() - started)
                sent += per_req * n_samp
                rss.append(rss_mb(pid))
            results["fleet"] = {"samples_per_s": sent / sum(timings), "requests": len(timings),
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
            for g in groups * 2:
                client.post(f"{API}/telemetry", content=fleet_request(g),
                            headers={"content-type": "application/json"}).raise_for_status()
                rss.append(rss_mb(pid))
            results["rss_mb"] = {"start": rss[0], "after_first_pass": rss[len(groups)], "end": rss[-1],
                                 "max": max(rss)}
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return results
