"""GET /scorecard: predictions of ended lives against their true end of life, per life, valve,
model and fleet, with values designed so that every figure is known."""

from __future__ import annotations

import math

import pytest
import sqlalchemy as sa

from app.models.types import utcnow
from app.repositories import telemetry as telemetry_repo
from app.services.scorecard import score_life
from tests.app.conftest import API, model_body

EOL = 100.0


def _rul(truth: float, factor: float, band: tuple[float, float] = (0.8, 1.2)) -> dict:
    return {"mean": truth * factor, "p05": truth * band[0], "p50": truth * factor, "p95": truth * band[1]}


def _life(good_every: int = 2) -> list[tuple[float, dict]]:
    """Predictions every 5 s of usage up to EOL: every ``good_every``-th is 10% high (in alpha,
    relative accuracy 0.9, covered), the others 50% high (out, 0.5, not covered)."""
    out = []
    for k, u in enumerate(range(0, 100, 5)):
        truth = EOL - u
        out.append((float(u), _rul(truth, 1.1) if k % good_every == 0 else _rul(truth, 1.5, (1.3, 1.7)), 1.0))
    return out


def test_score_life_counts_the_window_only():
    s = score_life(_life(), EOL)
    # 25..90 s: 14 predictions, indices 5..18, of which 7 even (good)
    assert len(s.in_alpha) == 14 and sum(s.in_alpha) == 7
    assert sum(s.covered) == 7
    assert s.early == [k % 2 == 1 for k in range(5, 19)]  # the 50%-high ones: the truth below their p05
    assert sum(s.accuracy) / 14 == pytest.approx((7 * 0.9 + 7 * 0.5) / 14)
    assert s.unbounded == 0
    # the good ones lie a third of their lower half-width from the p50, the others 2.5 of it
    assert s.half_width_ratios == pytest.approx([1 / 3 if k % 2 == 0 else 2.5 for k in range(5, 19)])
    assert s.view()["interval_scale_needed90"] == pytest.approx(2.5)
    assert score_life(_life(1), EOL).view()["interval_scale_needed90"] == pytest.approx(1 / 3)


def test_the_scale_needed_is_the_90th_percentile_of_the_ratios():
    """Ten predictions whose truth lies 0.1, 0.2, ..., 1.0 of the upper half-width above the p50:
    the 90% quantile of those is 0.91 (numpy's linear one), and intervals scaled by it hold 9."""
    preds = [(30.0 + k, {"mean": 50.0, "p05": 40.0, "p50": 50.0, "p95": 60.0}, 1.0) for k in range(10)]
    truths = [EOL - u for u, _, _ in preds]
    for (u, r, _), truth, frac in zip(preds, truths, [0.1 * (k + 1) for k in range(10)]):
        r["p50"] = r["mean"] = truth - frac * 10.0
        r["p05"], r["p95"] = r["p50"] - 10.0, r["p50"] + 10.0
    s = score_life(preds, EOL)
    assert s.view()["interval_scale_needed90"] == pytest.approx(0.91)
    # the lives' scale for 95% (prognostics.metrics.scale_from_lives), made at scale 1: 0.9 + 0.55 * 0.1
    assert s.view()["lives_interval_scale_suggested"] == pytest.approx(0.955)
    # the same intervals made at lives scale 2: half-widths twice those at scale 1, so 2 x that
    doubled = score_life([(u, r, 2.0) for u, r, _ in preds], EOL)
    assert doubled.view()["lives_interval_scale_suggested"] == pytest.approx(2 * 0.955)
    assert doubled.view()["interval_scale_needed90"] == pytest.approx(0.91)  # as served
    # two lives: the median of what each needed at scale 1
    both = score_life(preds, EOL)
    both.add(doubled)
    assert both.view()["lives_interval_scale_suggested"] == pytest.approx((0.955 + 2 * 0.955) / 2)


def test_unbounded_predictions_are_misses_left_out_of_accuracy():
    preds = [(50.0, {"mean": None, "p05": 40.0, "p50": None, "p95": None}, 1.0),
             (60.0, {"mean": None, "p05": None, "p50": None, "p95": None}, 1.0),
             (70.0, _rul(30.0, 1.0), 1.0)]
    s = score_life(preds, EOL)
    assert s.in_alpha == [False, False, True]
    assert s.covered == [True, False, True]  # [40, unbounded] contains 50; [unbounded] does not
    assert s.early == [False, True, False]  # an unbounded p05: the valve wore out before it
    assert s.accuracy == [1.0] and s.unbounded == 2
    assert s.half_width_ratios[:2] == [math.inf, math.inf]  # an unbounded p50: no finite scale centres on it
    assert s.view()["interval_scale_needed90"] is None
    assert s.view()["lives_interval_scale_suggested"] is None


def test_a_valve_outliving_its_interval_is_not_an_early_miss():
    late = [(float(u), _rul(EOL - u, 0.7, (0.5, 0.9)), 1.0) for u in (30.0, 50.0)]  # the truth above the p95
    s = score_life(late, EOL)
    assert s.covered == [False, False] and s.early == [False, False]
    assert s.view()["early_miss90"] == 0.0 and s.view()["coverage90"] == 0.0


def _designed_life(client, db, valve_id: str, predictions, eol: float, t0: float,
                   lives_scale: float | None = None) -> None:
    """Snapshots of life 1 as ingestion stores them (with ``lives_interval_scale`` in their
    documents if given, as since it is), then a failure at usage ``eol``."""
    with db.write() as session:
        telemetry_repo.insert_snapshots(session, [
            {"valve_id": valve_id, "last_t": t0 + u, "usage_time_s": u, "samples": k + 1, "model_version": 1,
             "life": 1, "rul_p50_s": r["p50"], "created_at": utcnow(),
             "prognosis": {"status": "tracking", "usage_time_s": u, "rul_s": r,
                           **({} if lives_scale is None else {"lives_interval_scale": lives_scale})}}
            for k, (u, r, _) in enumerate(predictions)])
        session.execute(sa.text("UPDATE valves SET usage_time_s = :u, last_t = :t WHERE valve_id = :v"),
                        {"u": eol, "t": t0 + eol, "v": valve_id})
    assert client.post(f"{API}/valves/{valve_id}/events", json={"kind": "failed", "t": t0 + eol}).status_code == 201
    assert client.post(f"{API}/valves/{valve_id}/events", json={"kind": "replaced", "t": t0 + eol + 1}).status_code == 201


def test_scorecard_per_life_valve_model_and_fleet(client, db):
    client.put(f"{API}/models/m1", json=model_body())
    client.put(f"{API}/models/m2", json=model_body(friction=1.2))
    for valve_id, model in (("v1", "m1"), ("v2", "m1"), ("v3", "m2"), ("v4", "m2")):
        client.put(f"{API}/valves/{valve_id}", json={"model_id": model, "site": "north"})
    _designed_life(client, db, "v1", _life(2), EOL, 1e6)   # 7 of 14 good
    _designed_life(client, db, "v2", _life(1), EOL, 1e6)   # 14 of 14 good
    _designed_life(client, db, "v3", _life(7), EOL, 1e6)   # indices 7 and 14 good: 2 of 14
    # v4 is maintained before it wore out: no true EOL, not scored
    client.post(f"{API}/valves/v4/events", json={"kind": "replaced", "t": 5.0})

    card = client.get(f"{API}/scorecard").json()
    assert card["alpha"] == 0.25 and card["window"] == [0.25, 0.9]
    lives = {(x["valve_id"], x["life"]): x for x in card["lives"]}
    assert set(lives) == {("v1", 1), ("v2", 1), ("v3", 1)}
    assert lives[("v1", 1)] | {} == {
        "valve_id": "v1", "life": 1, "model_id": "m1", "site": "north", "eol_usage_s": EOL,
        "eol_source": "failed", "ended_by": "replaced", "lives": 1, "predictions": 14, "unbounded": 0,
        "in_alpha": 0.5, "relative_accuracy": pytest.approx(0.7), "coverage90": 0.5,
        "early_miss90": 0.5, "interval_scale_needed90": pytest.approx(2.5),
        "lives_interval_scale_suggested": pytest.approx(2.5)}
    assert lives[("v3", 1)]["in_alpha"] == pytest.approx(2 / 14)
    models = {m["model_id"]: m for m in card["models"]}
    assert (models["m1"]["valves"], models["m1"]["lives"], models["m1"]["predictions"]) == (2, 2, 28)
    assert models["m1"]["in_alpha"] == pytest.approx(21 / 28)
    assert models["m2"]["in_alpha"] == pytest.approx(2 / 14) and models["m2"]["valves"] == 1
    assert [v["valve_id"] for v in card["valves"]] == ["v1", "v2", "v3"]
    assert card["fleet"]["predictions"] == 42 and card["fleet"]["in_alpha"] == pytest.approx(23 / 42)
    assert card["fleet"]["relative_accuracy"] == pytest.approx((23 * 0.9 + 19 * 0.5) / 42)
    assert math.isclose(card["fleet"]["coverage90"], 23 / 42)
    assert math.isclose(card["fleet"]["early_miss90"], 19 / 42)
    assert card["fleet"]["interval_scale_needed90"] == pytest.approx(2.5)
    assert [v["interval_scale_needed90"] for v in card["valves"]] == [pytest.approx(2.5), pytest.approx(1 / 3),
                                                                      pytest.approx(2.5)]


def test_empty_scorecard(client):
    card = client.get(f"{API}/scorecard").json()
    assert card["fleet"] == {"lives": 0, "predictions": 0, "unbounded": 0, "in_alpha": None,
                             "relative_accuracy": None, "coverage90": None,
                             "early_miss90": None, "interval_scale_needed90": None,
                             "lives_interval_scale_suggested": None}
    assert card["lives"] == card["valves"] == card["models"] == []


def test_the_suggested_lives_scale_counts_each_life_at_the_scale_it_was_made_with(client, db):
    client.put(f"{API}/models/m1", json=model_body())
    for valve_id in ("v1", "v2"):
        client.put(f"{API}/valves/{valve_id}", json={"model_id": "m1", "site": "north"})
    _designed_life(client, db, "v1", _life(1), EOL, 1e6)  # every truth 1/3 of a half-width off, scale 1
    _designed_life(client, db, "v2", _life(1), EOL, 1e6, lives_scale=0.5)  # the same, made at 0.5
    card = client.get(f"{API}/scorecard").json()
    lives = {x["valve_id"]: x for x in card["lives"]}
    assert lives["v1"]["lives_interval_scale_suggested"] == pytest.approx(1 / 3)
    assert lives["v2"]["lives_interval_scale_suggested"] == pytest.approx(0.5 / 3)
    assert lives["v2"]["interval_scale_needed90"] == pytest.approx(1 / 3)  # as served
    # the model's: the median of its two lives' (1/3 and 1/6)
    assert card["models"][0]["lives_interval_scale_suggested"] == pytest.approx(0.25)
