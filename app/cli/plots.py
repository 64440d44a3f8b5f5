"""Figures of an evaluation run, like the paper's figures 7-15: lumped damage and wear rate
with their spread, RUL against usage time with the alpha cone, and the moving fraction.
"""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from prognostics.evaluation import ALPHA, ScenarioResult  # noqa: E402
from prognostics.metrics import COVERAGE_BAND  # noqa: E402

HOUR = 3600.0


def plot_scenario(result: ScenarioResult, path: Path) -> Path:
    """Write a 2x2 figure for one scenario to ``path`` (PNG)."""
    truth = result.simulation.truth
    t_true = result.simulation.telemetry.t_s
    eol = result.metrics["eol_true_s"]
    step = max(1, result.usage_s.size // 4000)
    u = result.usage_s[::step] / HOUR
    fig, axes = plt.subplots(2, 2, figsize=(13, 8.5), constrained_layout=True)
    fig.suptitle(f"Scenario '{result.name}': true EOL {eol / HOUR:.2f} h usage, "
                 f"in-alpha {result.metrics['in_alpha']:.2f}, 90% coverage {result.metrics['coverage90']:.2f}")

    ax = axes[0, 0]
    b, sd = result.friction[::step], result.friction_std[::step]
    ax.fill_between(u, b - 2 * sd, b + 2 * sd, color="tab:blue", alpha=0.25, label="estimate ±2σ")
    ax.plot(u, b, color="tab:blue", lw=1, label="estimated b (lumped)")
    ax.plot(t_true[::step] / HOUR, truth.lumped_friction[::step], "k--", lw=1, label="true b·R/R₀")
    ax.axhline(result.simulation.params.eol_friction, color="tab:red", lw=1, ls=":", label="EOL threshold")
    ax.set(xlabel="usage time (h)", ylabel="friction b (N·m·s/rad)", title="Lumped damage")
    ax.legend(loc="upper left", fontsize=8)

    ax = axes[0, 1]
    w, wsd = result.wear_rate[::step], result.wear_rate_std[::step]
    ax.fill_between(u, w - 2 * wsd, w + 2 * wsd, color="tab:green", alpha=0.25, label="estimate ±2σ")
    ax.plot(u, w, color="tab:green", lw=1, label="estimated w_b")
    ax.plot(t_true[::step] / HOUR, truth.lumped_wear_rate[::step], "k--", lw=1, label="true lumped rate")
    hi = np.nanpercentile(w + 2 * wsd, 99)
    ax.set_ylim(0, max(hi, 1.5 * float(np.max(truth.lumped_wear_rate))))
    ax.set(xlabel="usage time (h)", ylabel="w_b (s/rad²)", title="Wear parameter")
    ax.legend(loc="upper right", fontsize=8)

    ax = axes[1, 0]
    tr, ptr = result.trace, result.paper_trace
    tu = tr.usage_s / HOUR
    true_rul = np.maximum(eol - tr.usage_s, 0) / HOUR
    ax.fill_between(tu, true_rul * (1 - ALPHA), true_rul * (1 + ALPHA), color="0.85", label=f"α = {ALPHA} cone")
    ax.plot(tu, true_rul, "k-", lw=1, label="true RUL")
    ax.fill_between(tu, tr.rul_p05 / HOUR, tr.rul_p95 / HOUR, color="tab:orange", alpha=0.3, label="p05–p95")
    ax.plot(tu, tr.rul_mean / HOUR, color="tab:orange", lw=1.2, label="mean RUL (wear trend)")
    ax.plot(tu, ptr.rul_mean / HOUR, color="tab:purple", lw=0.8, ls="--", label="mean RUL (paper, eq. 26)")
    ax.set_ylim(0, 1.6 * eol / HOUR)
    ax.axvspan(0.25 * eol / HOUR, 0.9 * eol / HOUR, color="tab:blue", alpha=0.04)
    ax.set(xlabel="usage time (h)", ylabel="RUL (usage h)", title="Remaining useful life")
    ax.legend(loc="upper right", fontsize=8)

    ax = axes[1, 1]
    ax.fill_between(tu, result.moving_fraction_p05, result.moving_fraction_p95, color="tab:cyan", alpha=0.3,
                    label="f_m p05–p95")
    ax.plot(tu, result.moving_fraction, color="tab:cyan", lw=1.2, label="estimated f_m")
    ax.axhline(result.metrics["true_moving_fraction"], color="k", ls="--", lw=1, label="true (whole life)")
    ax.set_ylim(0, 1.05)
    ax.set(xlabel="usage time (h)", ylabel="moving fraction", title="Usage: fraction of time moving")
    ax.legend(loc="lower right", fontsize=8)

    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def plot_lives_coverage(summary: dict, path: Path) -> Path:
    """Write the family's 90% coverage per type (``--lives``) to ``path`` (PNG): each type's first
    life at the defaults and its later lives at the lives scale the earlier ones set, against
    the 85-95% band."""
    rows = summary["types"]
    first, later = summary["coverage_band"], summary["later_lives"]
    x = np.arange(len(rows))
    fig, ax = plt.subplots(figsize=(max(6.0, 0.9 * len(rows) + 2.0), 4.5), constrained_layout=True)
    lo, hi = COVERAGE_BAND
    ax.axhspan(lo, hi, color="tab:green", alpha=0.12, label=f"{lo:.0%}–{hi:.0%} band")
    ax.axhline(0.9, color="tab:green", lw=0.8)
    ax.scatter(x, [r["coverage90"] for r in rows], s=60, color="0.2", zorder=3, label="first life (defaults)")
    n_later = max((len(r["later_lives"]) for r in rows), default=0)
    colors = plt.cm.viridis(np.linspace(0.2, 0.85, max(n_later, 1)))
    for j in range(n_later):
        xs = [i + 0.12 * (j + 1) for i, r in enumerate(rows) if len(r["later_lives"]) > j]
        ys = [r["later_lives"][j]["coverage90"] for r in rows if len(r["later_lives"]) > j]
        ax.scatter(xs, ys, s=30, marker="D", color=colors[j], zorder=3,
                   label=f"life {j + 2} (lives scale from {'life 1' if j == 0 else f'lives 1–{j + 1}'})")
    ax.set_xticks(x + 0.06 * n_later, [r["name"] for r in rows], rotation=30, ha="right", fontsize=8)
    low = min([r["coverage90"] for r in rows] + [l["coverage90"] for r in rows for l in r["later_lives"]])
    ax.set_ylim(min(0.7, low - 0.03), 1.01)
    ax.set(ylabel="share of p05–p95 intervals holding the true RUL",
           title=(f"family {summary['seed']}: first lives {first['in_band']} of {first['types']} in the band "
                  f"({first['below']} below); later lives {later['in_band']} of {later['lives']} "
                  f"({later['below']} below)"))
    ax.legend(loc="lower left", fontsize=8)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
