"""``valve-health probe PATH...``: GET each path of the local service (``/healthz``, ``/readyz``)
and exit 0 when every one answers 200, else 1 with the first failure's reason: a container
health check that needs no curl in the image."""

from __future__ import annotations

import argparse
import sys

from app.cli.startup_checks import load_settings


def cmd_probe(args: argparse.Namespace) -> int:
    import httpx

    base = args.url or f"http://127.0.0.1:{load_settings().port}"
    for path in args.paths:
        try:
            r = httpx.get(base.rstrip("/") + path, timeout=args.timeout_s)
        except httpx.HTTPError as exc:
            print(f"valve-health probe: {path}: {type(exc).__name__}", file=sys.stderr)
            return 1
        if r.status_code != 200:
            reason = r.json().get("reason", "") if r.headers.get("content-type", "").startswith("application/json") else ""
            print(f"valve-health probe: {path} answered {r.status_code}{': ' + reason if reason else ''}",
                  file=sys.stderr)
            return 1
    return 0


def register(subparsers) -> None:
    probe = subparsers.add_parser("probe", help="GET the service's probes (exit 0 when every one answers 200)")
    probe.add_argument("paths", nargs="+", metavar="PATH", help="e.g. /healthz /readyz")
    probe.add_argument("--url", default=None, help="the service's base URL (default http://127.0.0.1:VALVE_HEALTH_PORT)")
    probe.add_argument("--timeout-s", type=float, default=5.0, help="per request, s")
    probe.set_defaults(func=cmd_probe)
