"""``valve-health evaluate``: the paper's four scenarios against the simulator's ground truth
(``--plots`` draws them with ``app.cli.plots``, which needs the ``[eval]`` extra: matplotlib)."""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

from rich.console import Console
from rich.progress import BarColumn, Progress, TextColumn, TimeRemainingColumn
from rich.table import Table


def _jsonable(obj):
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    if isinstance(obj, dict):
        return {k: _jsonable(v) for k, v in obj.items()}
    return obj


def cmd_evaluate(args: argparse.Namespace) -> int:
    from prognostics.evaluation import evaluate
    from prognostics.simulate import paper_scenarios

    names = args.scenario or list(paper_scenarios())
    console = Console(stderr=True)
    if args.plots:  # checked before the long run, not after it
        try:
            from app.cli.plots import plot_scenario
        except ImportError as exc:  # matplotlib is the optional [eval] extra
            console.print(f"valve-health evaluate: --plots needs matplotlib ({exc}); "
                          "install it with pip install 'valve-health[eval]'")
            return 2
    with Progress(TextColumn("{task.description}"), BarColumn(), TextColumn("{task.percentage:>5.1f}%"),
                  TimeRemainingColumn(), console=console, transient=args.json) as progress:
        tasks = {name: progress.add_task(f"scenario {name}", total=1.0) for name in names}
        ev = evaluate(seed=args.seed, names=names,
                      progress=lambda name, f: progress.update(tasks[name], completed=f))
    summary = _jsonable(ev.summary())
    if args.plots:
        out = Path(args.plots)
        for name, result in ev.results.items():
            path = plot_scenario(result, out / f"{name}.png")
            console.print(f"wrote {path}")
    if args.json:
        json.dump(summary, sys.stdout, indent=2)
        sys.stdout.write("\n")
    else:
        table = Table(title="valve-health evaluation (alpha = 0.25, window 25-90% of EOL)")
        for col in ("scenario", "in_alpha", "paper in_alpha", "coverage90", "rel_width90", "convergence_s",
                    "eol_true_s", "f_m true/est"):
            table.add_column(col, justify="right")
        for name, m in summary["scenarios"].items():
            table.add_row(name, f"{m['in_alpha']:.3f}", f"{m['paper']['in_alpha']:.3f}", f"{m['coverage90']:.3f}",
                          f"{m['rel_width90']:.3f}",
                          "never" if m["convergence_s"] is None else f"{m['convergence_s']:.0f}",
                          f"{m['eol_true_s']:.0f}",
                          f"{m['true_moving_fraction']:.3f}/{m['estimated_moving_fraction']:.3f}")
        Console().print(table)
        s = summary["surrogate"]
        Console().print(f"surrogate: max rel error {s['max_rel_error']:.2e}, rms {s['rms_rel_error']:.2e}, "
                        f"fit {s['fit_time_s']:.2f} s; realtime factor {summary['realtime_factor']:.0f}x")
    return 0


def register(subparsers) -> None:
    p = subparsers.add_parser("evaluate", help="score the prognostics on the paper's four simulated scenarios")
    p.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    p.add_argument("--plots", metavar="DIR", default=None, help="write one PNG per scenario into DIR")
    p.add_argument("--seed", type=int, default=1, help="simulation seed (scenario i uses seed + i)")
    p.add_argument("--scenario", action="append", choices=["friction", "resistance", "combined75", "combined50"],
                   help="run only this scenario (repeatable)")
    p.set_defaults(func=cmd_evaluate)
