"""The serve command's warm-up loads the kernels a tracking valve's batches reach."""

from __future__ import annotations

from app.cli.warmup import warm_tracking_kernels


def test_the_tracking_kernels_are_loaded():
    from prognostics import rul, usage

    assert warm_tracking_kernels() >= 0.0
    # the growth sums and the rate profile ahead (with the root finder it calls)
    for kernel in (usage._growth_pass, rul._profile_table, rul._resistance_part):
        assert kernel.signatures, kernel
