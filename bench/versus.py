"""``python -m bench.versus OTHER``: this checkout's service against another checkout's, side by side.

The host's speed moves by up to 2x within minutes, so two ``make bench`` runs made one after the
other do not compare versions. This starts one ``valve-health serve`` per checkout at once, each
on a fresh SQLite file (``OTHER`` is a directory holding another version, e.g. a ``git worktree``
of it, run from there with this interpreter), and alternates rounds between them with the same
pre-encoded bodies: rounds of one valve's 600-sample requests, then rounds of one fleet request
of 200 valves x 300 samples each. Prints the median ms per request and the median and range of
the throughput ratio (this / other) over the rounds; ``--json`` writes every round's.

Beside wall time it counts each server's CPU time over each round (user + system, all threads,
from /proc) and gives its ratio (the other's CPU over this one's, summed over the rounds). That
is the capacity figure, requests per second a saturated server of each version would answer on
the same cores; where it is above the wall-time ratio, part of what a version adds is serial
work (the request's thread busy while the prognostics pool waits). On a shared host both move
alike from round to round: the host's speed changes the CPU time a request takes as much as its
wall time.
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
from contextlib import ExitStack
from pathlib import Path

import httpx
import numpy as np
import orjson

from bench.processes import cpu_s, server
from bench.service import API, Logger, _batch, _setup, simulated_streams

FLEET_VALVES = 200
FLEET_SAMPLES = 300
SINGLE_SAMPLES = 600


def _alternate(loggers: list[Logger], pids: list[int], path: str,
               chunks: list[list[bytes]]) -> tuple[list[list[float]], list[list[float]]]:
    """(wall ms, server CPU ms) per request of each server over each chunk, the servers' order
    swapped every round."""
    wall: list[list[float]] = [[], []]
    cpu: list[list[float]] = [[], []]
    for r, chunk in enumerate(chunks):
        for which in ((0, 1) if r % 2 == 0 else (1, 0)):
            cpu_before = cpu_s(pids[which])
            started = time.perf_counter()
            for body in chunk:
                loggers[which].post(path, body)
            wall[which].append((time.perf_counter() - started) / len(chunk) * 1e3)
            cpu[which].append((cpu_s(pids[which]) - cpu_before) / len(chunk) * 1e3)
    return wall, cpu


def _ratio(wall: list[list[float]], cpu: list[list[float]]) -> dict:
    this, other = np.array(wall[0]), np.array(wall[1])
    ratio = other / this  # throughput of this over the other's
    return {"ms_this": [round(v, 3) for v in this], "ms_other": [round(v, 3) for v in other],
            "median_ms_this": float(np.median(this)), "median_ms_other": float(np.median(other)),
            "ratio_median": float(np.median(ratio)), "ratio_min": float(ratio.min()), "ratio_max": float(ratio.max()),
            "cpu_ms_this": [round(v, 3) for v in cpu[0]], "cpu_ms_other": [round(v, 3) for v in cpu[1]],
            # summed: a round is a few clock ticks (10 ms) of CPU, too coarse to take ratios of
            "cpu_ratio": float(sum(cpu[1]) / sum(cpu[0])) if sum(cpu[0]) > 0 else float("nan")}


def run(other: Path, *, single_rounds: int, per_round: int, fleet_rounds: int) -> dict:
    streams = simulated_streams(6, 3600.0)
    single = streams[0]
    per_stream = (len(single["t"]) - 1) // SINGLE_SAMPLES
    warm = 60  # the single valve's learning phase, before the timed rounds
    single_bodies = [orjson.dumps(_batch(single, SINGLE_SAMPLES * (k % per_stream), SINGLE_SAMPLES,
                                         3600.0 * (k // per_stream)))
                     for k in range(warm + single_rounds * per_round)]
    ids = [f"F{i:05d}" for i in range(FLEET_VALVES)]
    fleet_bodies = [orjson.dumps({"batches": [{"valve_id": v, **_batch(streams[k % len(streams)], FLEET_SAMPLES * r,
                                                                         FLEET_SAMPLES, 0.0)}
                                              for k, v in enumerate(ids)]})
                    for r in range(2 + fleet_rounds)]
    with ExitStack() as stack:
        bases, pids = [], []
        for wrapper in ((), ("env", "-C", str(other))):
            tmp = stack.enter_context(tempfile.TemporaryDirectory(prefix="valve-health-versus-"))
            proc = stack.enter_context(server(f"sqlite:///{tmp}/versus.db", log_dir=Path(tmp), wrapper=wrapper))
            with httpx.Client(base_url=proc.base_url, timeout=300) as client:
                _setup(client, ["S00000", *ids])
                for body in single_bodies[:warm]:
                    client.post(f"{API}/valves/S00000/telemetry", content=body,
                                headers={"content-type": "application/json"}).raise_for_status()
                for body in fleet_bodies[:2]:
                    client.post(f"{API}/telemetry", content=body,
                                headers={"content-type": "application/json"}).raise_for_status()
            bases.append(proc.base_url)
            pids.append(proc.pid)
        # fresh keep-alive connections for the timed rounds: one idle through the other server's
        # set-up would have timed out
        loggers = [Logger(base) for base in bases]
        for logger in loggers:
            stack.callback(logger.close)
        timed = single_bodies[warm:]
        single = _alternate(loggers, pids, f"{API}/valves/S00000/telemetry",
                            [timed[i:i + per_round] for i in range(0, len(timed), per_round)])
        fleet = _alternate(loggers, pids, f"{API}/telemetry", [[b] for b in fleet_bodies[2:]])
    return {"other": str(other), "single_valve": _ratio(*single), "fleet": _ratio(*fleet)}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m bench.versus", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("other", type=Path, help="a directory holding the other version (its app/ and prognostics/)")
    parser.add_argument("--single-rounds", type=int, default=30)
    parser.add_argument("--per-round", type=int, default=20, help="600-sample requests per single-valve round")
    parser.add_argument("--fleet-rounds", type=int, default=20)
    parser.add_argument("--json", type=Path, default=None)
    args = parser.parse_args(argv)
    if not ((args.other / "app" / "cli").is_dir() or (args.other / "app" / "cli.py").is_file()):
        parser.error(f"{args.other} holds no app/cli: give a checkout of valve-health")
    if min(args.single_rounds, args.per_round, args.fleet_rounds) < 1:
        parser.error("--single-rounds, --per-round and --fleet-rounds must be at least 1")
    report = run(args.other.resolve(), single_rounds=args.single_rounds, per_round=args.per_round,
                 fleet_rounds=args.fleet_rounds)
    for label, key in (("one valve, 600-sample requests", "single_valve"), ("fleet, 200 valves x 300 samples", "fleet")):
        r = report[key]
        print(f"{label}: this {r['median_ms_this']:.2f} ms, other {r['median_ms_other']:.2f} ms per request; "
              f"throughput this / other {r['ratio_median']:.3f} (rounds {r['ratio_min']:.3f}-{r['ratio_max']:.3f}); "
              f"server CPU per request: other / this {r['cpu_ratio']:.3f}")
    if args.json is not None:
        args.json.write_text(json.dumps(report, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
