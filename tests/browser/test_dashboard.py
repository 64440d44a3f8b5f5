"""The dashboard in headless Chromium against a real server: the fleet lists the valves and a
row updates live, the valve page draws its charts and exports CSV, the sign-in form works, and
no page logs a console error. Screenshots land in artifacts/screenshots/."""

from __future__ import annotations

import csv
import io
import json

# counts the pixels of a canvas within 40 (per channel) of an rgb colour: is a series drawn?
COUNT_PIXELS = """([selector, r, g, b]) => {
  const canvas = document.querySelector(selector);
  const data = canvas.getContext("2d").getImageData(0, 0, canvas.width, canvas.height).data;
  let n = 0;
  for (let i = 0; i < data.length; i += 4) {
    if (data[i + 3] > 200 && Math.abs(data[i] - r) < 40 && Math.abs(data[i + 1] - g) < 40
        && Math.abs(data[i + 2] - b) < 40) n++;
  }
  return n;
}"""


def _pixels(chart: str, rgb: tuple[int, int, int]) -> str:
    """A JS expression: how many pixels of ``chart``'s canvas have the colour ``rgb``."""
    return f"({COUNT_PIXELS})({json.dumps([f'{chart} canvas', *rgb])})"


def _rows(page):
    return page.locator("#fleet-table tbody tr")


def test_fleet_lists_valves_and_a_row_updates_live(page, server, telemetry, screenshot):
    telemetry.post(server, "a1")
    telemetry.post(server, "a2")
    page.goto(f"{server.url}/?token=rd")
    page.wait_for_selector("#live-state[data-state=live]")
    assert "token" not in page.url  # signed in, and the key is out of the address bar
    assert page.evaluate("sessionStorage.getItem('valve-health.api-key')") == "rd"
    page.wait_for_function("document.querySelectorAll('#fleet-table tbody tr').length === 3")
    b1 = page.locator("tr[data-valve-id=b1]")
    assert b1.get_attribute("data-status") == "no_data"
    assert "stale" in (b1.get_attribute("class") or "")  # never heard from
    # most urgent first: valves with a prognosis before the one without
    assert _rows(page).nth(2).get_attribute("data-valve-id") == "b1"
    assert page.locator("tr[data-valve-id=a1] td[data-col=rul]").inner_text() != "–"
    assert page.locator("#rul-histogram canvas").count() == 1

    result = telemetry.post(server, "b1")  # arrives over the WebSocket, no reload
    page.wait_for_function("document.querySelector('tr[data-valve-id=b1]').dataset.status !== 'no_data'",
                           timeout=5000)
    assert b1.get_attribute("data-status") == result["prognosis"]["status"]
    assert "stale" not in (b1.get_attribute("class") or "")
    assert page.locator("tr[data-valve-id=b1] td[data-col=age]").inner_text().endswith("s ago")
    screenshot("fleet")

    page.select_option("#site-filter", "south")
    page.wait_for_function("document.querySelectorAll('#fleet-table tbody tr').length === 1")
    assert _rows(page).first.get_attribute("data-valve-id") == "b1"
    page.select_option("#site-filter", "")
    page.click("#fleet-table th[data-sort=valve_id]")
    ids = [_rows(page).nth(i).get_attribute("data-valve-id") for i in range(3)]
    assert ids == ["a1", "a2", "b1"]
    page.click("#fleet-table th[data-sort=valve_id]")
    assert _rows(page).first.get_attribute("data-valve-id") == "b1"


def test_valve_page_draws_its_charts_and_exports_csv(page, server, telemetry, screenshot):
    for _ in range(4):
        telemetry.post(server, "a1", n=250)
    page.goto(f"{server.url}/valves/a1?token=rd")
    page.wait_for_selector("#live-state[data-state=live]")
    colours = {"#chart-friction": (181, 70, 47), "#chart-wear": (122, 79, 176), "#chart-rul": (217, 122, 0),
               "#chart-fm": (47, 143, 91), "#chart-trace": (47, 111, 173), "#chart-minutes": (47, 111, 173)}
    for chart, rgb in colours.items():
        page.wait_for_function(f"{_pixels(chart, rgb)} > 30")
    assert page.locator("#summary [data-col=status]").inner_text() != "no data"

    before = page.evaluate(_pixels("#chart-rul", colours["#chart-rul"]))
    telemetry.post(server, "a1", n=250)  # appended live
    page.wait_for_function(f"{_pixels('#chart-rul', colours['#chart-rul'])} !== {before}", timeout=5000)
    screenshot("valve")

    with page.expect_download() as download_info:
        page.click("#export-csv")
    download = download_info.value
    assert download.suggested_filename == "a1-history.csv"
    rows = list(csv.DictReader(io.StringIO(open(download.path()).read())))
    assert len(rows) == 5  # one snapshot per accepted batch
    assert float(rows[-1]["usage_time_s"]) > float(rows[0]["usage_time_s"])
    assert rows[-1]["rul_p50_s"] != ""

    page.select_option("#range", "600")  # last 10 min of usage: all of this short history
    page.wait_for_timeout(200)
    with page.expect_download() as download_info:
        page.click("#export-csv")
    assert len(open(download_info.value.path()).read().strip().splitlines()) == 6


def test_sign_in_form(page, server, screenshot):
    page.goto(f"{server.url}/")
    form = page.locator("#sign-in")
    form.wait_for(state="visible")
    assert page.locator("#fleet").is_hidden()
    screenshot("sign-in")
    page.fill("#sign-in input", "wrong")
    page.click("#sign-in button")
    page.wait_for_function("document.querySelector('#sign-in .error').textContent.includes('not known')")
    page.fill("#sign-in input", "ing")
    page.click("#sign-in button")
    page.wait_for_function("document.querySelector('#sign-in .error').textContent.includes('ingest')")
    page.fill("#sign-in input", "rd")
    page.click("#sign-in button")
    page.wait_for_selector("#fleet-table tbody tr")
    assert form.is_hidden()
    page.reload()  # the key is kept for the session
    page.wait_for_selector("#fleet-table tbody tr")
    assert form.is_hidden()
    page.click("#sign-out")
    form.wait_for(state="visible")
