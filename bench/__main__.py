"""``python -m bench``: run the benchmarks, print a table, write bench/results.json."""

from __future__ import annotations

import json
import os
import platform
import sys
from pathlib import Path

from rich.console import Console
from rich.table import Table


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
    from bench import core

    console = Console()
    info = machine()
    console.print(f"machine: {info['cores']} cores, {info['cpu']}")
    results = {"machine": info}
    with console.status("core filter: compiled loop vs filterpy"):
        results["core"] = core.run()
    table = Table(title="core filter, one valve (UKF steps per second)")
    for col in ("integration", "filterpy reference", "valve-health", "ratio"):
        table.add_column(col, justify="right")
    for label, r in results["core"].items():
        table.add_row(label, f"{r['reference_steps_per_s']:,.0f}", f"{r['steps_per_s']:,.0f}", f"{r['ratio']:.0f}x")
    console.print(table)
    out = Path(__file__).with_name("results.json")
    out.write_text(json.dumps(results, indent=2) + "\n")
    console.print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
