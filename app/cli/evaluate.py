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

from app.cli.startup_checks import bounded_integer


def _jsonable(obj):
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    if isinstance(obj, dict):
        return {k: _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, list):
        return [_jsonable(v) for v in obj]
    return obj


def _fmt(v, spec: str = ".3f") -> str:
    return "-" if v is None else format(v, spec)


def _progress(console: Console, *, transient: bool) -> Progress:
    """The bar long evaluations show on stderr (cleared when the output is JSON)."""
    return Progress(TextColumn("{task.description}"), BarColumn(), TextColumn("{task.percentage:>5.1f}%"),
                    TimeRemainingColumn(), console=console, transient=transient)


def _share_of_life(v) -> str:
    """A convergence time as a share of life; None is a valve that never converged."""
    return "never" if v is None else format(v, ".0%")


def family_table(summary: dict, seed: int) -> Table:
    """The family evaluation as a table that fits the console's width: cells wrap in narrow
    terminals instead of running past the edge."""
    band = summary.get("coverage_band")
    caption = None if band is None else (
        f"90% coverage inside 85-95%: {band['in_band']} of {band['types']} types ({band['above']} above, "
        f"{band['below']} below); a calibrated forecaster whose errors persist like these: "
        f"{band['calibrated_in_band']:.1f} of {band['types']} (docs/envelope.md)")
    table = Table(title=f"valve family {seed} (alpha = 0.25, window 25-90% of EOL; paper's eq. 26 in brackets)",
                  caption=caption)
    for col in ("type", "wear", "f_m", "dt s", "rad/s", "EOL h", "in_alpha", "cover90", "< p05", "width",
                "scale needed", "steady90", "bias", "|err| p90", "conv.", "conv. in_alpha"):
        table.add_column(col, justify="right", overflow="fold")
    for r in summary["types"]:
        p = r["paper"]
        table.add_row(r["name"], r["wear_mode"], f"{r['moving_fraction']:.2f}", f"{r['sample_period_s']:g}",
                      f"{r['nominal_speed_rad_s']:.2f}", f"{r['eol_true_s'] / 3600:.2f}",
                      f"{_fmt(r['in_alpha'])} [{_fmt(p['in_alpha'])}]",
                      f"{_fmt(r['coverage90'])} [{_fmt(p['coverage90'])}]",
                      f"{_fmt(r['early_miss90'])} [{_fmt(p['early_miss90'])}]", _fmt(r["rel_width90"]),
                      _fmt(r.get("interval_scale_needed90"), ".2f"),
                      f"{_fmt(r['steadiness90'])} [{_fmt(p['steadiness90'])}]",
                      f"{_fmt(r['error_median'], '+.3f')} [{_fmt(p['error_median'], '+.3f')}]",
                      f"{_fmt(r['abs_error90'])} [{_fmt(p['abs_error90'])}]",
                      _share_of_life(r["convergence_fraction"]),
                      _fmt(r["converged_in_alpha"]))
    for label in ("worst", "median"):
        agg = summary[label]
        table.add_row(label, "", "", "", "", "", f"{_fmt(agg.get('in_alpha'))} [{_fmt(agg['paper'].get('in_alpha'))}]",
                      f"{_fmt(agg.get('coverage90'))} [{_fmt(agg['paper'].get('coverage90'))}]",
                      f"{_fmt(agg.get('early_miss90'))} [{_fmt(agg['paper'].get('early_miss90'))}]",
                      _fmt(agg.get("rel_width90")), _fmt(agg.get("interval_scale_needed90"), ".2f"),
                      f"{_fmt(agg.get('steadiness90'))} [{_fmt(agg['paper'].get('steadiness90'))}]",
                      f"{_fmt(agg.get('error_median'), '+.3f')} [{_fmt(agg['paper'].get('error_median'), '+.3f')}]",
                      f"{_fmt(agg.get('abs_error90'))} [{_fmt(agg['paper'].get('abs_error90'))}]",
                      _share_of_life(agg.get("convergence_fraction")), _fmt(agg.get("converged_in_alpha")))
    return table


def later_lives_table(summary: dict) -> Table:
    """Each type's later lives (``--lives``): the scale its earlier lives set and what its
    intervals then held, with the band counts beside the first lives'."""
    later, first = summary["later_lives"], summary["coverage_band"]
    table = Table(title="later lives: lives_interval_scale from the type's earlier lives (aimed at 95% coverage)",
                  caption=(f"90% coverage inside 85-95%: {later['in_band']} of {later['lives']} later lives "
                           f"({later['above']} above, {later['below']} below; lowest "
                           f"{_fmt(later['coverage90_lowest'])}); first lives: {first['in_band']} of "
                           f"{first['types']} ({first['above']} above, {first['below']} below)"))
    for col in ("type", "first life cover90", "later lives: scale -> cover90 (< p05)"):
        table.add_column(col, justify="right", overflow="fold")
    for r in summary["types"]:
        table.add_row(r["name"], _fmt(r["coverage90"]), ", ".join(
            f"{_fmt(x['lives_interval_scale'], '.2f')} -> {_fmt(x['coverage90'])} ({_fmt(x['early_miss90'])})"
            for x in r["later_lives"]))
    return table


def cmd_family(args: argparse.Namespace, console: Console) -> int:
    from prognostics.evaluation import evaluate_family

    plot = plot_lives = None
    if args.plots:
        from app.cli.plots import plot_lives_coverage as plot_lives
        from app.cli.plots import plot_scenario as plot
    lives = args.lives or 1
    with _progress(console, transient=args.json) as progress:
        task = progress.add_task(f"family {args.seed}: {args.family} valve types"
                                 + (f" x {lives} lives" if lives > 1 else ""), total=float(args.family * lives))
        fam = evaluate_family(args.family, args.seed, lives=lives,
                              progress=lambda k, f: progress.update(task, completed=k + f))
    summary = _jsonable(fam.summary())
    if plot is not None:
        out = Path(args.plots)
        for vt, result in zip(fam.types, fam.results):
            console.print(f"wrote {plot(result, out / f'{vt.name}.png')}")
        if plot_lives is not None and "later_lives" in summary:
            console.print(f"wrote {plot_lives(summary, out / 'lives-coverage.png')}")
    if args.json:
        json.dump(summary, sys.stdout, indent=2)
        sys.stdout.write("\n")
        return 0
    Console().print(family_table(summary, args.seed))
    if "later_lives" in summary:
        Console().print(later_lives_table(summary))
    return 0


def cmd_evaluate(args: argparse.Namespace) -> int:
    from prognostics.evaluation import evaluate
    from prognostics.simulate import paper_nominal_params, paper_scenarios
    from prognostics.valve import ValveParams

    names = args.scenario or list(paper_scenarios())
    console = Console(stderr=True)
    if args.plots:  # checked before the long run, not after it
        try:
            from app.cli.plots import plot_scenario
        except ImportError as exc:  # matplotlib is the optional [eval] extra
            console.print(f"valve-health evaluate: --plots needs matplotlib ({exc}); "
                          "install it with pip install 'valve-health[eval]'")
            return 2
    if args.family:
        return cmd_family(args, console)
    if args.lives is not None:
        print("valve-health evaluate: --lives runs later lives of a family's types; give --family N", file=sys.stderr)
        return 2
    params = paper_nominal_params() if args.valve == "paper" else ValveParams()
    with _progress(console, transient=args.json) as progress:
        tasks = {name: progress.add_task(f"scenario {name}", total=1.0) for name in names}
        ev = evaluate(params, seed=args.seed, names=names,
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
        table = Table(title=f"valve-health evaluation, {args.valve} valve (alpha = 0.25, window 25-90% of EOL)")
        for col in ("scenario", "in_alpha", "paper in_alpha", "coverage90", "< p05", "rel_width90", "bias", "|err| p90",
                    "convergence_s", "eol_true_s", "f_m true/est"):
            table.add_column(col, justify="right", overflow="fold")
        for name, m in summary["scenarios"].items():
            table.add_row(name, f"{m['in_alpha']:.3f}", f"{m['paper']['in_alpha']:.3f}", f"{m['coverage90']:.3f}",
                          f"{m['early_miss90']:.3f}", f"{m['rel_width90']:.3f}", f"{m['error_median']:+.3f}",
                          f"{m['abs_error90']:.3f}",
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
    p.add_argument("--valve", choices=["default", "paper"], default="default",
                   help="the paper's scenarios on the default valve model or on the paper's nominal actuator")
    p.add_argument("--family", type=int, metavar="N", default=0,
                   help="instead, draw N valve types of family --seed inside the supported envelope "
                        "(docs/envelope.md) and run a whole life of each")
    p.add_argument("--lives", type=bounded_integer(1), metavar="L", default=None,
                   help="with --family: L lives of each type, lives 2..L with the lives_interval_scale the "
                        "type's earlier lives set (as an operator sets a model's from its scorecard)")
    p.set_defaults(func=cmd_evaluate)
