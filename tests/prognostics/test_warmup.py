"""The warm-up (serve, warmup, demo) loads the kernels a tracking valve's batches reach."""

from __future__ import annotations

from prognostics import rul, usage
from prognostics.warmup import warm_up


def test_the_tracking_kernels_are_loaded():
    assert warm_up() >= 0.0
    # the growth sums and the rate profile ahead (with the root finder it calls)
    for kernel in (usage._growth_pass, rul._profile_table, rul._resistance_part):
        assert kernel.signatures, kernel
