"""The prognosis wire form: RUL/EOL figures that rest on capped draws (the library reports
``rul_cap_s`` for draws that never reach end of life) are null, with the reason."""

from __future__ import annotations

import dataclasses

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from prognostics import FilterTuning, ValveParams, ingest, initial_estimate, predict
from prognostics.rul import N_DRAWS, Summary

from app.schemas.prognosis import SUMMARY_LEVELS, prognosis_document

P, T = ValveParams(), FilterTuning()
CAP = T.rul_cap_s


def _still_valve_prognosis():
    """A valve that has not moved: its moving fraction is ~0, so most RUL draws hit the cap."""
    t = 1.7e9 + np.arange(600) * 0.1
    noise = np.random.default_rng(1).normal(0.0, 0.1, t.size)
    estimate = ingest(P, T, initial_estimate(P, T), t, np.full(t.size, 12.0), 45.0 + noise).estimate
    return predict(P, T, None, estimate)


def test_a_still_valve_has_null_capped_figures_and_a_reason():
    p = _still_valve_prognosis()
    assert p.rul_s.p50 == CAP and p.unbounded_fraction > 0.5  # what the library reports
    doc = prognosis_document(p, rul_cap_s=CAP)
    assert doc["unbounded_fraction"] == p.unbounded_fraction
    assert doc["rul_s"]["mean"] is None and doc["rul_s"]["p50"] is None and doc["rul_s"]["p95"] is None
    assert doc["eol_usage_s"]["p50"] is None and doc["eol_usage_s"]["mean"] is None
    assert doc["rul_s"]["p05"] == p.rul_s.p05 < CAP
    assert doc["rul_unbounded_reason"] == (f"{p.unbounded_fraction:.0%} of the RUL draws never reach end of "
                                           "life: the valve has hardly moved, so its usage barely wears it")


def test_a_bounded_prognosis_is_sent_unchanged(samples):
    b = samples.slice(0, 1000)
    p = predict(P, T, None, ingest(P, T, initial_estimate(P, T), b.t, b.command_ma, b.position_deg).estimate)
    assert p.unbounded_fraction == 0.0
    doc = prognosis_document(p, rul_cap_s=CAP)
    assert doc["rul_s"] == p.rul_s.as_dict() and doc["eol_usage_s"] == p.eol_usage_s.as_dict()
    assert doc["rul_unbounded_reason"] is None


@settings(max_examples=200, deadline=None)
@given(capped=st.integers(0, N_DRAWS), spread=st.floats(1.0, 1e8))
def test_no_figure_sent_rests_on_a_capped_draw(capped, spread):
    """Draws sorted, the top ``capped`` at the cap: a percentile sent is below the cap and its
    interpolation touches no capped draw."""
    draws = np.sort(np.linspace(1.0, spread, N_DRAWS))
    if capped:
        draws[-capped:] = CAP
    summary = Summary(float(draws.mean()), *(float(np.percentile(draws, 100 * q)) for q in SUMMARY_LEVELS.values()))
    p = dataclasses.replace(_STILL, rul_s=summary, unbounded_fraction=capped / N_DRAWS)
    doc = prognosis_document(p, rul_cap_s=CAP)["rul_s"]
    for key, q in SUMMARY_LEVELS.items():
        pos = q * (N_DRAWS - 1)
        touches_cap = capped > 0 and int(np.ceil(pos)) >= N_DRAWS - capped
        assert (doc[key] is None) or (not touches_cap and doc[key] == summary.as_dict()[key] < CAP), key
        if not touches_cap and int(np.ceil(pos)) < N_DRAWS - capped - 1:
            assert doc[key] is not None, key  # only the capped share (and one draw beside it) is hidden
    assert (doc["mean"] is None) == (capped > 0)


_STILL = _still_valve_prognosis()


def test_the_growth_check_is_sent_as_the_ratio_of_observed_to_predicted_growth():
    p = _still_valve_prognosis()
    assert p.growth_log_ratio is None and prognosis_document(p, rul_cap_s=CAP)["friction_growth_ratio"] is None
    checked = dataclasses.replace(p, growth_log_ratio=np.log(0.95))
    assert prognosis_document(checked, rul_cap_s=CAP)["friction_growth_ratio"] == 0.95
