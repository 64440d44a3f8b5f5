"""``valve-health warmup``: compile the numerical kernels into numba's on-disk cache (or load
them from it) and print how long it took; an image build runs it so no start pays a compile."""

from __future__ import annotations

import argparse


def cmd_warmup(_args: argparse.Namespace) -> int:
    from app.services.warmup import warm_up_service

    print(f"compiled kernels ready in {warm_up_service():.1f} s")
    return 0


def register(subparsers) -> None:
    warmup = subparsers.add_parser("warmup", help="compile (or load) the numerical kernels into numba's cache")
    warmup.set_defaults(func=cmd_warmup)
