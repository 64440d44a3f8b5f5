"""The event hub on its own: filters, one bounded queue per subscriber, slow ones dropped."""

from __future__ import annotations

import asyncio

from app.events.hub import EventHub
from app.events.protocol import PrognosisEvent


def _event(valve_id="v1", site="north", prognosis=None):
    return PrognosisEvent(valve_id=valve_id, site=site, last_t=1.0,
                          prognosis={"last_t": 1.0} if prognosis is None else prognosis)


def test_subscribers_get_only_what_their_filter_matches():
    async def scenario():
        hub = EventHub(db=None)
        every, one_valve, one_site = hub.subscribe(), hub.subscribe(valve_id="v2"), hub.subscribe(site="south")
        hub.dispatch(_event("v1", "north"))
        hub.dispatch(_event("v2", "south"))
        return every.queue.qsize(), one_valve.queue.qsize(), one_site.queue.qsize(), hub.delivered

    assert asyncio.run(scenario()) == (2, 1, 1, 4)


def test_a_full_queue_drops_that_subscriber_only():
    async def scenario():
        hub = EventHub(db=None, queue_size=2)
        slow, fast = hub.subscribe(), hub.subscribe()
        for _ in range(3):
            hub.dispatch(_event())
            fast.queue.get_nowait()  # this one keeps up
        return (slow.dropped.is_set(), slow.close, fast.dropped.is_set(), hub.subscribers,
                hub.dropped_clients, slow.queue.qsize())

    assert asyncio.run(scenario()) == (True, (1013, "client too slow"), False, 1, 1, 2)


def test_reference_only_events_are_not_sent_and_stop_closes_everyone():
    async def scenario():
        hub = EventHub(db=None)
        sub = hub.subscribe()
        hub.dispatch(PrognosisEvent(valve_id="v1", site=None, last_t=1.0, prognosis=None))
        queued = sub.queue.qsize()
        await hub.stop()
        return queued, sub.dropped.is_set(), sub.close, hub.subscribers

    assert asyncio.run(scenario()) == (0, True, (1012, "server restarting"), 0)
