"""``python -m bench.versus``: the checkout against itself, a few rounds, over real servers."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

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
    assert "throughput this / other" in run.stdout


def test_refuses_a_directory_that_is_no_checkout(tmp_path):
    run = subprocess.run([sys.executable, "-m", "bench.versus", str(tmp_path)], capture_output=True, text=True,
                         timeout=120, cwd=ROOT)
    assert run.returncode == 2
    assert "holds no app/cli" in run.stderr and "Traceback" not in run.stderr
