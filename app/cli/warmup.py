"""``valve-health warmup``: compile the numerical kernels into numba's on-disk cache (or load
them from it) and print how long it took; an image build runs it so no start pays a compile."""

from __future__ import annotations

import argparse
import time


def warm_tracking_kernels() -> float:
    """Load (or compile) the compiled kernels that only a converged valve's batches reach, the
    growth sums (``prognostics.usage.update_growth``) and the wear rate's profile ahead
    (``WearTrend.profile``), which ``prognostics.warmup.warm_up``'s short case never gets to;
    returns seconds. Without it the first tracking batches of a process each wait for a kernel
    load (5-10 ms each here). Called through the functions ``ingest`` and ``predict`` call, with
    the argument types they pass, so the signatures loaded are theirs."""
    import numpy as np
    from prognostics.rul import WearTrend
    from prognostics.usage import GrowthState, update_growth

    started = time.perf_counter()
    update_growth(GrowthState(), np.full(3, 0.1), np.full(3, 1e-6), np.full(3, 1e-6))
    log_b = np.linspace(0.0, 0.3, 40)
    trend = WearTrend().add(np.exp(log_b), 1e-3 * (1.0 + log_b), 0.0)
    trend.profile(float(np.exp(log_b[-1])), 1e-4, 0.5)
    return time.perf_counter() - started


def cmd_warmup(_args: argparse.Namespace) -> int:
    from prognostics.warmup import warm_up

    from app.services.ne107 import compile_travel_check

    print(f"compiled kernels ready in {warm_up() + warm_tracking_kernels() + compile_travel_check():.1f} s")
    return 0


def register(subparsers) -> None:
    warmup = subparsers.add_parser("warmup", help="compile (or load) the numerical kernels into numba's cache")
    warmup.set_defaults(func=cmd_warmup)
