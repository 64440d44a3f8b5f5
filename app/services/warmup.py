"""Every compiled kernel a service process runs, loaded from numba's on-disk cache (or compiled
into it) before requests arrive: the numerical library's, the travel check's and the telemetry
parser's sample check. ``serve``, ``warmup`` and the demo call it; without it the first
requests of a process each wait for a kernel load (5-10 ms) or, after a fresh install, a
compile."""

from __future__ import annotations

from prognostics.warmup import warm_up

from app.services.ne107 import compile_travel_check
from app.services.telemetry_body import compile_sample_check


def warm_up_service() -> float:
    """Load every kernel; returns seconds."""
    return warm_up() + compile_travel_check() + compile_sample_check()
