"""``python -m bench`` (``make bench``): run the benchmarks, print a table, write bench/results.json.

Options: ``--valves N`` fleet size for the service figures (default 10,000), ``--database URL``
(default a fresh SQLite file; e.g. postgresql://postgres@127.0.0.1:5432/test), ``--core-only``.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
from pathlib import Path

from rich.console import Console
from rich.table import Table

TARGETS = {  # figure -> (ratio to the reference, or an absolute limit)
    "core": ("ratio", 100.0),
    "single_valve": ("ratio", 20.0),
    "fleet": ("ratio", 50.0),
    "get_prognosis": ("p99_ms", 20.0),
    "list_valves": ("p99_ms", 100.0),
    "rss_mb": ("mb", 500.0),
}


def machine() -> dict:
    cpu = platform.processor()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return {"cores": os.cpu_count(), "cpu": cpu, "python": platform.python_version(), "platform": platform.platform()}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m bench", description=__doc__)
    parser.add_argument("--valves", type=int, default=10_000)
    parser.add_argument("--database", default=None)
    parser.add_argument("--core-only", action="store_true")
    parser.add_argument("--out", default=str(Path(__file__).with_name("results.json")))
    args = parser.parse_args(argv)

    from bench import core

    console = Console(width=150)
    info = machine()
    console.print(f"machine: {info['cores']} cores, {info['cpu']}, Python {info['python']}")
    results: dict = {"machine": info}
    with console.status("core filter: compiled loop vs filterpy"):
        results["core"] = core.run()
    default = next(iter(results["core"].values()))
    reference = default["reference_steps_per_s"]
    if not args.core_only:
        from bench import service

        with console.status("service figures") as status:
            results["service"] = service.run(args.database, fleet_valves=args.valves,
                                             note=lambda s: status.update(f"service: {s}"),
                                             reference=core.reference_meter())
    results["reference_steps_per_s"] = reference

    table = Table(title=f"valve-health benchmark (reference: filterpy 1.4.5 UKF loop, {reference:,.0f} steps/s; "
                        "ratios: median over rounds, min-max in brackets)")
    for col in ("figure", "measured", "reference", "ratio / limit", "target", "met"):
        table.add_column(col, justify="right")
    verdicts = {}
    for label, r in results["core"].items():
        ok = r["ratio"] >= 100.0
        if r is default:
            verdicts["core"] = ok
        table.add_row(f"core filter, one valve ({label})", f"{r['steps_per_s']:,.0f} steps/s",
                      f"{r['reference_steps_per_s']:,.0f}",
                      f"{r['ratio']:.0f}x ({r['ratio_min']:.0f}-{r['ratio_max']:.0f})",
                      ">= 100x" if r is default else "(for comparison)",
                      ("yes" if ok else "no") if r is default else "")
    svc = results.get("service")
    if svc:
        for key, label in (("single_valve", "one valve, 600-sample batches over HTTP"),
                           ("fleet", "POST /telemetry, 200 valves x 300 samples")):
            r = svc[key]  # the ratio is the median over rounds, each against its own reference run
            target = TARGETS[key][1]
            verdicts[key] = r["ratio"] >= target
            table.add_row(label, f"{r['samples_per_s']:,.0f} samples/s", f"{r['reference_steps_per_s']:,.0f}",
                          f"{r['ratio']:.0f}x ({r['ratio_min']:.0f}-{r['ratio_max']:.0f})", f">= {target:.0f}x",
                          "yes" if verdicts[key] else "no")
        for key, label in (("get_prognosis", f"GET /valves/{{id}}/prognosis, {args.valves:,} valves"),
                           ("list_valves", f"GET /valves?sort=rul&limit=100, {args.valves:,} valves")):
            p = svc[key]
            verdicts[key] = p["p99_ms"] < TARGETS[key][1]
            table.add_row(label, f"p50 {p['p50_ms']:.1f} ms, p99 {p['p99_ms']:.1f} ms", "", "",
                          f"p99 < {TARGETS[key][1]:.0f} ms", "yes" if verdicts[key] else "no")
        m = svc["rss_mb"]
        verdicts["rss_mb"] = m["max"] < 500 and m["end"] - m["after_first_pass"] < 0.2 * m["after_first_pass"]
        table.add_row(f"server RSS, {args.valves:,} valves streaming",
                      f"{m['after_first_pass']:.0f} -> {m['end']:.0f} MB (max {m['max']:.0f})", "", "",
                      "< 500 MB, flat", "yes" if verdicts["rss_mb"] else "no")
        st = svc["startup"]
        table.caption = (f"database: {svc['database']}; server ready {st['ready_s']:.1f} s after start "
                         f"(migrations + loading the compiled kernels), first 600-sample batch {st['first_batch_ms']:.0f} ms")
    results["targets_met"] = verdicts
    console.print(table)
    Path(args.out).write_text(json.dumps(results, indent=2) + "\n")
    console.print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
