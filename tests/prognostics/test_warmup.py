"""The warm-up (serve, warmup, demo) loads the kernels a tracking valve's batches reach."""

from __future__ import annotations

from prognostics import rul, usage
from prognostics.warmup import warm_up


def test_the_tracking_kernels_are_loaded():
    assert warm_up() >= 0.0
    # the growth sums and the rate profile ahead (with the root finder it calls)
    for kernel in (usage._growth_pass, rul._profile_table, rul._resistance_part):
        assert kernel.signatures, kernel


def test_the_service_warm_up_loads_the_parser_and_travel_kernels_too():
    from app.services import ne107, telemetry_body
    from app.services.warmup import warm_up_service

    assert warm_up_service() >= 0.0
    assert telemetry_body._samples_pass.signatures
    assert ne107._travel_runs.signatures
