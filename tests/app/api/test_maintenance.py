"""POST/GET /valves/{id}/events: what the maintenance team did, and the valve's lives. A
replacement or repair starts the next life from the model's nominal state, the previous life's
history kept and labelled; a failure (or a replacement after the estimate crossed end of life)
gives the ended life its true end."""

from __future__ import annotations

import pytest
from prognostics import FilterTuning, ValveParams, ingest, initial_estimate

from app.models.types import utcnow
from app.repositories import telemetry as telemetry_repo
from tests.app.conftest import API

def _post(client, kind, t, note=None, valve="v1"):
    return client.post(f"{API}/valves/{valve}/events", json={"kind": kind, "t": t, "note": note})


def test_replacement_starts_a_new_life_and_keeps_the_old_history(registered, samples):
    first, second = samples.slice(0, 1000), samples.slice(1020, 1620)
    old = registered.post(f"{API}/valves/v1/telemetry", json=first.body()).json()["prognosis"]
    assert old["life"] == 1 and old["samples"] == 1000
    t_fail = float(first.t[-1]) + 0.05
    failed = _post(registered, "failed", t_fail, "seized at 40%")
    assert failed.status_code == 201
    assert {k: failed.json()[k] for k in ("kind", "t", "note", "life", "starts_life")} == {
        "kind": "failed", "t": t_fail, "note": "seized at 40%", "life": 1, "starts_life": None}
    assert failed.json()["usage_time_s"] == old["usage_time_s"]
    assert registered.get(f"{API}/valves/v1").json()["life"] == 1  # a failure alone starts nothing

    replaced = _post(registered, "replaced", t_fail + 1.0).json()
    assert (replaced["life"], replaced["starts_life"]) == (1, 2)
    valve = registered.get(f"{API}/valves/v1").json()
    assert (valve["life"], valve["samples"], valve["usage_time_s"], valve["prognosis"]) == (2, 0, 0.0, None)
    assert registered.get(f"{API}/valves/v1/prognosis").status_code == 404

    # samples of the new life start after the replacement; the filter starts from nominal
    stale = registered.post(f"{API}/valves/v1/telemetry", json=second.slice(0, 5).body() | {
        "t": [t_fail + 0.5 + 0.1 * i for i in range(5)]})
    assert stale.status_code == 409
    new = registered.post(f"{API}/valves/v1/telemetry", json=second.body()).json()["prognosis"]
    assert (new["life"], new["samples"]) == (2, 600)
    assert new["usage_time_s"] < old["usage_time_s"]

    history = registered.get(f"{API}/valves/v1/history").json()["items"]
    assert [(h["life"], h["samples"]) for h in history] == [(1, 1000), (2, 600)]
    assert [h["prognosis"]["life"] for h in history] == [1, 2]
    only_new = registered.get(f"{API}/valves/v1/history", params={"life": 2}).json()["items"]
    assert [h["samples"] for h in only_new] == [600]

    events = registered.get(f"{API}/valves/v1/events").json()
    assert events["life"] == 2
    assert [(e["kind"], e["life"], e["starts_life"]) for e in events["items"]] == [("failed", 1, None),
                                                                                 ("replaced", 1, 2)]
    assert events["lives"] == [
        {"life": 1, "model_id": "m1", "started_t": None, "ended_t": t_fail + 1.0, "ended_by": "replaced",
         "usage_time_s": old["usage_time_s"], "eol_usage_s": old["usage_time_s"], "eol_source": "failed",
         "start_friction": None, "start_wear_rate": None},
        {"life": 2, "model_id": "m1", "started_t": t_fail + 1.0, "ended_t": None, "ended_by": None,
         "usage_time_s": None, "eol_usage_s": None, "eol_source": None, "start_friction": None,
         "start_wear_rate": None},
    ]


def test_replacement_after_the_estimate_crossed_end_of_life_gives_the_true_end(registered, db, samples):
    b = samples.slice(0, 300)
    registered.post(f"{API}/valves/v1/telemetry", json=b.body())
    # the estimate crossed end of life at 21.5 s of usage (as the ingestion would have stored it)
    with db.write() as session:
        telemetry_repo.insert_snapshots(session, [
            {"valve_id": "v1", "last_t": float(b.t[-1]) + k, "usage_time_s": u, "samples": 300 + k,
             "model_version": 1, "life": 1, "rul_p50_s": 0.0, "created_at": utcnow(),
             "prognosis": {"status": status, "usage_time_s": u}}
            for k, (u, status) in enumerate([(20.0, "tracking"), (21.5, "end_of_life"), (23.0, "end_of_life")],
                                            start=1)])
    assert _post(registered, "inspected", float(b.t[-1]) + 5).status_code == 201
    assert _post(registered, "repaired", float(b.t[-1]) + 6).json()["starts_life"] == 2
    life = registered.get(f"{API}/valves/v1/events").json()["lives"][0]
    assert (life["eol_usage_s"], life["eol_source"], life["ended_by"]) == (21.5, "estimate", "repaired")


def test_preventive_replacement_has_no_true_end(registered, samples):
    registered.post(f"{API}/valves/v1/telemetry", json=samples.slice(0, 300).body())
    assert _post(registered, "replaced", float(samples.t[299]) + 1).status_code == 201
    life = registered.get(f"{API}/valves/v1/events").json()["lives"][0]
    assert (life["eol_usage_s"], life["ended_by"]) == (None, "replaced")


@pytest.mark.parametrize(("body", "status", "loc"), [
    ({"kind": "painted", "t": 1.0}, 422, ["body", "kind"]),
    ({"kind": "replaced"}, 422, ["body", "t"]),
    ({"kind": "replaced", "t": "soon"}, 422, ["body", "t"]),
    ({"kind": "replaced", "t": 1.0, "note": "x" * 1001}, 422, ["body", "note"]),
    ({"kind": "replaced", "t": 1.0, "by": "me"}, 422, ["body", "by"]),
    ({"kind": "inspected", "t": 1.0, "start": {"friction": 1.2}}, 422, ["body", "start"]),
    ({"kind": "repaired", "t": 1.0, "start": {"friction": 0.0}}, 422, ["body", "start", "friction"]),
    ({"kind": "repaired", "t": 1.0, "start": {"friction": 1.2, "b": 1}}, 422, ["body", "start", "b"]),
    ({"kind": "repaired", "t": 1.0, "start": {"wear_rate": -1e-6}}, 422, ["body", "start", "wear_rate"]),
    # at or past the model's end-of-life friction (default model: about 2.3 N m s/rad)
    ({"kind": "repaired", "t": 1.0, "start": {"friction": 25.0}}, 422, ["body", "start", "friction"]),
])
def test_bad_events_are_422_and_change_nothing(registered, body, status, loc):
    response = registered.post(f"{API}/valves/v1/events", json=body)
    assert response.status_code == status
    assert response.json()["errors"][0]["loc"] == loc
    assert registered.get(f"{API}/valves/v1/events").json()["items"] == []


def test_a_repair_short_of_new_starts_the_next_life_from_the_given_friction(registered, samples):
    """The new life's first batch gives exactly what the library gives from that starting state."""
    first, second = samples.slice(0, 600), samples.slice(620, 1220)
    registered.post(f"{API}/valves/v1/telemetry", json=first.body())
    start = {"friction": 1.3, "wear_rate": 2e-5}
    repaired = _post_start(registered, "repaired", float(first.t[-1]) + 1.0, start)
    assert repaired.status_code == 201 and repaired.json()["starts_life"] == 2
    life = registered.get(f"{API}/valves/v1/events").json()["lives"][1]
    assert (life["start_friction"], life["start_wear_rate"]) == (1.3, 2e-5)

    served = registered.post(f"{API}/valves/v1/telemetry", json=second.body()).json()["prognosis"]
    params = ValveParams()
    expected = ingest(params, FilterTuning(), initial_estimate(params, FilterTuning(), friction=1.3, wear_rate=2e-5),
                      second.t, second.command_ma, second.position_deg).estimate
    nominal = ingest(params, FilterTuning(), initial_estimate(params, FilterTuning()),
                     second.t, second.command_ma, second.position_deg).estimate
    assert served["life"] == 2
    assert served["friction"]["mean"] == float(expected.filter.mean[2])
    assert served["friction"]["mean"] != pytest.approx(float(nominal.filter.mean[2]), rel=1e-6)


def _post_start(client, kind, t, start):
    return client.post(f"{API}/valves/v1/events", json={"kind": kind, "t": t, "start": start})


def test_events_out_of_order_or_before_telemetry_are_409(registered, samples):
    b = samples.slice(0, 300)
    registered.post(f"{API}/valves/v1/telemetry", json=b.body())
    last_t = float(b.t[-1])
    before = _post(registered, "replaced", last_t - 1.0)
    assert before.status_code == 409 and before.json()["type"] == "event_before_telemetry"
    assert registered.get(f"{API}/valves/v1").json()["life"] == 1
    # an inspection may be recorded for a time already streamed: usage at that time
    inspected = _post(registered, "inspected", last_t - 1.0).json()
    assert inspected["usage_time_s"] == 0.0  # before the first snapshot of the life
    late = _post(registered, "inspected", last_t - 2.0)
    assert late.status_code == 409 and late.json()["type"] == "event_out_of_order"
    assert [e["t"] for e in registered.get(f"{API}/valves/v1/events").json()["items"]] == [last_t - 1.0]


def test_events_of_an_unknown_valve_are_404(registered):
    assert _post(registered, "replaced", 1.0, valve="ghost").status_code == 404
    assert registered.get(f"{API}/valves/ghost/events").status_code == 404


def test_only_admin_records_events_and_read_lists_them(registered, make_client):
    a, r, i = "adm-0123456789abcdef", "rd-0123456789abcdef", "ing-0123456789abcdef"
    keyed = make_client(api_keys=f"{a}:admin,{r}:read,{i}:ingest")
    body = {"kind": "inspected", "t": 1.0}
    for key, status in ((r, 403), (i, 403), ("nope-0123456789abcdef", 401)):
        response = keyed.post(f"{API}/valves/v1/events", json=body, headers={"Authorization": f"Bearer {key}"})
        assert response.status_code == status, key
    assert keyed.post(f"{API}/valves/v1/events", json=body, headers={"Authorization": f"Bearer {a}"}).status_code == 201
    listed = keyed.get(f"{API}/valves/v1/events", headers={"Authorization": f"Bearer {r}"})
    assert listed.status_code == 200 and len(listed.json()["items"]) == 1
    assert keyed.get(f"{API}/valves/v1/events", headers={"Authorization": f"Bearer {i}"}).status_code == 403
