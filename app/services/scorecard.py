"""The scorecard: how the predictions made during every ended life compare with its true end
of life (``prognostics.metrics``: alpha-lambda, relative accuracy, 90% interval coverage and
the share of predictions whose valve wore out before their p05),
per life, per valve, per model and for the fleet.

A prediction at usage time u of a life with true end of life EOL is scored against the true
RUL EOL - u, inside the same window the evaluation uses (25-90% of EOL). Its point value is
the RUL mean (the p50 where the mean is unbounded); an unbounded prediction is never within
alpha, counts as not covered where its p05 is unbounded too, and is left out of the mean
relative accuracy (reported as ``unbounded``)."""

from __future__ import annotations

from collections import defaultdict
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from prognostics.metrics import (
    half_width_ratios, lambda_window, quantile_or_inf, relative_accuracy, scale_from_lives, within_alpha,
)

from app.db.engine import Database
from app.repositories import maintenance as maintenance_repo

ALPHA = 0.25
WINDOW = (0.25, 0.9)


def _value(v: Any) -> float:
    return float(v) if v is not None else np.inf


@dataclass
class Scores:
    """Per-prediction scores pooled over one or more lives."""

    in_alpha: list[bool] = field(default_factory=list)
    accuracy: list[float] = field(default_factory=list)  # finite predictions only
    covered: list[bool] = field(default_factory=list)
    early: list[bool] = field(default_factory=list)  # the true RUL below the p05
    # distance to the truth over the interval's half-width on its side (prognostics.metrics)
    half_width_ratios: list[float] = field(default_factory=list)
    # per life: (the lives_interval_scale each prediction was made with, its half-width ratio)
    lives_ratios: list[tuple[np.ndarray, np.ndarray]] = field(default_factory=list)
    unbounded: int = 0
    lives: int = 0

    def add(self, other: "Scores") -> None:
        self.in_alpha += other.in_alpha
        self.accuracy += other.accuracy
        self.covered += other.covered
        self.early += other.early
        self.half_width_ratios += other.half_width_ratios
        self.lives_ratios += other.lives_ratios
        self.unbounded += other.unbounded
        self.lives += other.lives

    def view(self) -> dict[str, Any]:
        n = len(self.in_alpha)
        return {"lives": self.lives, "predictions": n, "unbounded": self.unbounded,
                "in_alpha": float(np.mean(self.in_alpha)) if n else None,
                "relative_accuracy": float(np.mean(self.accuracy)) if self.accuracy else None,
                "coverage90": float(np.mean(self.covered)) if n else None,
                "early_miss90": float(np.mean(self.early)) if n else None,
                "interval_scale_needed90": _scale_needed(self.half_width_ratios),
                "lives_interval_scale_suggested": scale_from_lives(self.lives_ratios)}


def _scale_needed(ratios: list[float]) -> float | None:
    """The factor on the p05-p95 half-widths about the p50 that would have made 90% of the
    intervals contain the truth; None without predictions or where no finite factor would."""
    if not ratios:
        return None
    k = quantile_or_inf(np.array(ratios), 0.9)
    return k if np.isfinite(k) else None


def score_life(predictions: list[tuple[float, dict[str, Any], float]], eol_usage_s: float) -> Scores:
    """Scores of a life's predictions ``(usage_time_s, rul_s summary, lives_interval_scale)``
    against its true EOL."""
    scores = Scores(lives=1)
    if not predictions or not eol_usage_s > 0:
        return scores
    usage = np.array([u for u, _, _ in predictions])
    mask = lambda_window(usage, eol_usage_s, *WINDOW) & (usage < eol_usage_s)
    if not mask.any():
        return scores
    ruls = [r for (_, r, _), keep in zip(predictions, mask) if keep]
    truth = eol_usage_s - usage[mask]
    point = np.array([_value(r.get("mean") if r.get("mean") is not None else r.get("p50")) for r in ruls])
    lo = np.array([_value(r.get("p05")) for r in ruls])
    hi = np.array([_value(r.get("p95")) for r in ruls])
    finite = np.isfinite(point)
    scores.in_alpha = within_alpha(point, truth, ALPHA).tolist()
    scores.accuracy = relative_accuracy(point[finite], truth[finite]).tolist()
    scores.covered = ((lo <= truth) & (truth <= hi)).tolist()
    scores.early = (truth < lo).tolist()  # an unbounded p05 too: the valve wore out before it
    mid = np.array([_value(r.get("p50")) for r in ruls])
    scores.half_width_ratios = half_width_ratios(lo, mid, hi, truth).tolist()
    scales = np.array([scale for (_, _, scale), keep in zip(predictions, mask) if keep])
    scores.lives_ratios = [(scales, np.array(scores.half_width_ratios))]
    scores.unbounded = int((~finite).sum())
    return scores


@dataclass(frozen=True)
class _LifeRow:
    valve_id: str
    life: int
    model_id: str
    eol_usage_s: float
    eol_source: str | None
    ended_by: str | None


def scorecard(db: Database) -> dict[str, Any]:
    with db.read() as session:
        per_life = [(_LifeRow(life.valve_id, life.life, life.model_id, life.eol_usage_s, life.eol_source,
                              life.ended_by), site,
                     score_life(maintenance_repo.life_predictions(session, life.valve_id, life.life), life.eol_usage_s))
                    for life, site in maintenance_repo.ended_lives(session)]
    valves: dict[str, Scores] = defaultdict(Scores)
    models: dict[str, Scores] = defaultdict(Scores)
    model_valves: dict[str, set[str]] = defaultdict(set)
    fleet = Scores()
    lives = []
    for life, site, scores in per_life:
        lives.append({"valve_id": life.valve_id, "life": life.life, "model_id": life.model_id, "site": site,
                      "eol_usage_s": life.eol_usage_s, "eol_source": life.eol_source, "ended_by": life.ended_by,
                      **scores.view()})
        valves[life.valve_id].add(scores)
        models[life.model_id].add(scores)
        model_valves[life.model_id].add(life.valve_id)
        fleet.add(scores)
    valve_model = {life.valve_id: life.model_id for life, _, _ in per_life}
    return {
        "alpha": ALPHA, "window": list(WINDOW), "fleet": fleet.view(),
        "models": [{"model_id": m, "valves": len(model_valves[m]), **s.view()} for m, s in sorted(models.items())],
        "valves": [{"valve_id": v, "model_id": valve_model[v], **s.view()} for v, s in sorted(valves.items())],
        "lives": lives,
    }
