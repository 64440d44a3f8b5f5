"""``python -m bench.versus``: the checkout against itself, a few rounds, over real servers."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from pathlib import Path

import pytest

from bench.processes import cpu_s

ROOT = Path(__file__).resolve().parents[2]


@pytest.mark.slow
def test_the_checkout_against_itself_reports_every_round(tmp_path):
    out = tmp_path / "versus.json"
    run = subprocess.run([sys.executable, "-m", "bench.versus", str(ROOT), "--single-rounds", "2", "--per-round", "2",
                          "--fleet-rounds", "2", "--json", str(out)], capture_output=True, text=True, timeout=600,
                         cwd=ROOT)
    assert run.returncode == 0, run.stdout[-3000:] + run.stderr[-3000:]
    report = json.loads(out.read_text())
    for key in ("single_valve", "fleet"):
        r = report[key]
        assert len(r["ms_this"]) == len(r["ms_other"]) == 2
        assert all(v > 0 for v in r["ms_this"] + r["ms_other"])
        assert r["ratio_min"] <= r["ratio_median"] <= r["ratio_max"]
        assert len(r["cpu_ms_this"]) == len(r["cpu_ms_other"]) == 2
        assert all(v >= 0 for v in r["cpu_ms_this"] + r["cpu_ms_other"])
    # a fleet request is ~20 clock ticks of CPU, so both servers' sums are counted
    assert report["fleet"]["cpu_ratio"] > 0
    assert "throughput this / other" in run.stdout and "server CPU per request" in run.stdout


def test_cpu_seconds_count_this_process_work():
    before = cpu_s(os.getpid())
    deadline = time.process_time() + 0.3
    while time.process_time() < deadline:
        pass
    assert cpu_s(os.getpid()) - before >= 0.25


def test_refuses_a_directory_that_is_no_checkout(tmp_path):
    run = subprocess.run([sys.executable, "-m", "bench.versus", str(tmp_path)], capture_output=True, text=True,
                         timeout=120, cwd=ROOT)
    assert run.returncode == 2
    assert "holds no app/cli" in run.stderr and "Traceback" not in run.stderr
