"""The alarms panel and NE 107 badges in headless Chromium: alarms listed most severe first and
updated live, acknowledged and silenced from the browser with an admin key (the key's name
recorded), shown without buttons to a read key; badges in the NE 107 colours."""

from __future__ import annotations

import time

import httpx
import numpy as np

from tests.browser.conftest import ADMIN, API, INGEST

READ_TOKEN, ADMIN_TOKEN = "rd-0123456789abcdef", "adm-0123456789abcdef"
NE107_RGB = {"failure": "rgb(192, 57, 43)", "check_function": "rgb(230, 126, 34)",
             "out_of_specification": "rgb(241, 196, 15)", "maintenance_required": "rgb(47, 111, 173)",
             "good": "rgb(47, 143, 91)"}
BADGE_COLOURS = """() => Object.fromEntries(["failure", "check_function", "out_of_specification",
  "maintenance_required", "good"].map((c) => {
    const span = document.createElement("span");
    span.className = `ne107 ${c}`;
    document.body.append(span);
    const colour = getComputedStyle(span).backgroundColor;
    span.remove();
    return [c, colour];
  }))"""


def _stuck(server, valve_id: str) -> None:
    """70 s commanded to 90 deg while the valve stays at 10 deg: no movement when commanded."""
    t = time.time() - 75.0 + np.arange(0.0, 70.0, 0.1)
    body = {"t": t.tolist(), "command_ma": [20.0] * t.size, "position_deg": (10.0 + 0.05 * np.sin(t)).tolist()}
    assert httpx.post(f"{server.url}{API}/valves/{valve_id}/telemetry", json=body, headers=INGEST).status_code == 200


def _alarm(server, valve_id: str, condition: str) -> dict:
    items = httpx.get(f"{server.url}{API}/alarms", params={"valve_id": valve_id, "state": "all"},
                      headers=ADMIN).json()["items"]
    found = [a for a in items if a["condition"] == condition]
    assert len(found) == 1, items
    return found[0]


def _badge(page, valve_id: str) -> str:
    return page.locator(f"tr[data-valve-id={valve_id}] td[data-col=ne107] span").evaluate(
        "(e) => getComputedStyle(e).backgroundColor")


def test_acknowledge_and_silence_from_the_browser(page, server, telemetry, screenshot):
    telemetry.post(server, "a1")
    telemetry.post(server, "a2", command_ma=1.8)  # a broken loop: NE 43 loop fault
    _stuck(server, "b1")
    page.goto(f"{server.url}/?token={ADMIN_TOKEN}")
    page.wait_for_selector("#live-state[data-state=live]")
    # a valve that does not move looks worn out to the filter as well: four conditions, four alarms
    page.wait_for_function("document.querySelectorAll('#alarms tbody tr').length === 5")
    rows = page.locator("#alarms tbody tr")
    # most severe first
    assert [(rows.nth(i).get_attribute("data-valve"), rows.nth(i).get_attribute("data-severity"))
            for i in range(5)] == [("b1", "failure"), ("b1", "failure"), ("a2", "check_function"),
                                   ("b1", "out_of_specification"), ("b1", "maintenance_required")]
    assert "no movement when commanded" in page.locator("#alarms tbody").inner_text()
    assert page.locator("#alarm-count").inner_text() == "5 active, 5 not acknowledged"
    # the fleet: NE 107 badges in their colours, the failed valve first
    assert page.locator("#fleet-table tbody tr").first.get_attribute("data-valve-id") == "b1"
    assert page.locator("#fleet-table tr[data-valve-id=b1]").get_attribute("data-ne107") == "failure"
    assert _badge(page, "b1") == NE107_RGB["failure"]
    assert _badge(page, "a2") == NE107_RGB["check_function"]
    assert page.evaluate(BADGE_COLOURS) == NE107_RGB

    loop = _alarm(server, "a2", "loop_fault")["id"]
    page.click(f"#alarms tr[data-alarm-id='{loop}'] button[data-action=ack]")
    page.wait_for_selector(f"#alarms tr[data-alarm-id='{loop}'][data-acknowledged=yes]")
    assert "by Shift lead" in page.locator(f"#alarms tr[data-alarm-id='{loop}'] td[data-col=ack]").inner_text()
    acked = _alarm(server, "a2", "loop_fault")
    assert (acked["acknowledged"], acked["acknowledged_by"]) == (True, "Shift lead")
    assert page.locator(f"#alarms tr[data-alarm-id='{loop}'] button[data-action=ack]").is_disabled()

    stuck = _alarm(server, "b1", "no_movement")["id"]
    page.click(f"#alarms tr[data-alarm-id='{stuck}'] button[data-action=silence]")
    page.wait_for_selector(f"#alarms tr[data-alarm-id='{stuck}'].silenced")
    assert "silenced until" in page.locator(f"#alarms tr[data-alarm-id='{stuck}'] td[data-col=state]").inner_text()
    silenced = _alarm(server, "b1", "no_movement")
    assert silenced["silenced"] is True and silenced["state"] == "active"

    # live, without a reload: a new alarm appears; an acknowledged one that clears goes
    telemetry.post(server, "a1", command_ma=22.5)
    page.wait_for_selector("#alarms tr[data-valve=a1][data-severity=check_function]", timeout=5000)
    screenshot("fleet-alarms")
    telemetry.post(server, "a2")  # its loop works again: the acknowledged alarm clears
    page.wait_for_function(f"!document.querySelector(\"#alarms tr[data-alarm-id='{loop}']\")", timeout=5000)
    assert _alarm(server, "a2", "loop_fault")["state"] == "cleared"


def test_a_read_key_sees_the_alarms_but_no_buttons(page, server, telemetry):
    telemetry.post(server, "a2", command_ma=1.8)
    page.goto(f"{server.url}/?token={READ_TOKEN}")
    page.wait_for_function("document.querySelectorAll('#alarms tbody tr').length === 1")
    assert page.locator("#alarms tr[data-valve=a2]").get_attribute("data-severity") == "check_function"
    assert page.locator("#alarms button").count() == 0
    assert page.locator("#alarms th[data-col=actions]").is_hidden()


def test_the_valve_page_shows_its_ne107_badge(page, server, telemetry):
    _stuck(server, "b1")
    page.goto(f"{server.url}/valves/b1?token={READ_TOKEN}")
    # the summary is redrawn as data arrive: check one element in one go
    page.wait_for_function("""(() => {
      const e = document.querySelector("#summary [data-col=ne107]");
      if (!e || e.textContent !== "failure") return false;
      const style = getComputedStyle(e);
      return style.backgroundColor === "%s" && style.color === "rgb(255, 255, 255)";  // readable on it
    })()""" % NE107_RGB["failure"])
