"""The dashboard in headless Chromium against a real server: the fleet lists the valves and a
row updates live, the valve page draws its charts and exports CSV, the sign-in form works, and
no page logs a console error. Screenshots land in artifacts/screenshots/."""

from __future__ import annotations

import csv
import io
import json
import math

import httpx
import pytest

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
    page.goto(f"{server.url}/?token=rd-0123456789abcdef")
    page.wait_for_selector("#live-state[data-state=live]")
    assert "token" not in page.url  # signed in, and the key is out of the address bar
    assert page.evaluate("sessionStorage.getItem('valve-health.api-key')") == "rd-0123456789abcdef"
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
    page.goto(f"{server.url}/valves/a1?token=rd-0123456789abcdef")
    page.wait_for_selector("#live-state[data-state=live]")
    colours = {"#chart-friction": (181, 70, 47), "#chart-wear": (122, 79, 176), "#chart-rul": (217, 122, 0),
               "#chart-fm": (47, 143, 91), "#chart-trace": (47, 111, 173), "#chart-minutes": (47, 111, 173)}
    for chart, rgb in colours.items():
        page.wait_for_function(f"{_pixels(chart, rgb)} > 30")
    assert page.locator("#summary [data-col=status]").inner_text() != "no data"
    # a learning valve's intervals are as modelled, and there is no growth check yet
    latest = httpx.get(f"{server.url}/api/v1/valves/a1/prognosis",
                       headers={"Authorization": "Bearer rd-0123456789abcdef"}).json()
    assert latest["status"] == "learning" and latest["friction_growth_ratio"] is None
    assert page.locator("#summary [data-col=calibration] strong").inner_text() == "×1.00"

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
    assert rows[-1]["interval_factor"] == "1" and rows[-1]["friction_growth_ratio"] == ""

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
    page.fill("#sign-in input", "ing-0123456789abcdef")
    page.click("#sign-in button")
    page.wait_for_function("document.querySelector('#sign-in .error').textContent.includes('ingest')")
    page.fill("#sign-in input", "rd-0123456789abcdef")
    page.click("#sign-in button")
    page.wait_for_selector("#fleet-table tbody tr")
    assert form.is_hidden()
    page.reload()  # the key is kept for the session
    page.wait_for_selector("#fleet-table tbody tr")
    assert form.is_hidden()
    page.click("#sign-out")
    form.wait_for(state="visible")


def test_sort_arrow_marks_the_sorted_column(page, server, telemetry):
    for valve_id, n in (("a1", 600), ("a2", 300), ("b1", 900)):
        telemetry.post(server, valve_id, n=n)
    page.goto(f"{server.url}/?token=rd-0123456789abcdef")
    page.wait_for_function("document.querySelectorAll('#fleet-table tbody tr').length === 3")
    # the default order (urgency) is no single column: no arrow, the toolbar says it
    assert page.locator("#fleet-table th.sorted").count() == 0
    assert page.locator("#sort-order").inner_text().startswith("most urgent first")
    page.click("#fleet-table th[data-sort=rul_p50]")
    sorted_th = page.locator("#fleet-table th.sorted")
    assert sorted_th.count() == 1 and sorted_th.get_attribute("data-sort") == "rul_p50"
    assert sorted_th.get_attribute("data-dir") == "asc"
    p50 = [float(_rows(page).nth(i).locator("td[data-col=rul]").inner_text()) for i in range(3)]
    assert p50 == sorted(p50)
    page.click("#fleet-table th[data-sort=rul_p50]")
    assert sorted_th.get_attribute("data-dir") == "desc"
    assert [float(_rows(page).nth(i).locator("td[data-col=rul]").inner_text()) for i in range(3)] == sorted(p50)[::-1]
    page.click("#sort-urgency")
    assert page.locator("#fleet-table th.sorted").count() == 0


def test_histogram_bins_every_valve_on_nice_edges(page, server, telemetry):
    for valve_id, n in (("a1", 600), ("a2", 300), ("b1", 900)):
        telemetry.post(server, valve_id, n=n)
    page.goto(f"{server.url}/?token=rd-0123456789abcdef")
    page.wait_for_function("document.querySelectorAll('#fleet-table tbody tr').length === 3")
    page.wait_for_function(f"{_pixels('#rul-histogram', (47, 111, 173))} > 30")  # bars are drawn
    bins = json.loads(page.locator("#rul-histogram").get_attribute("data-bins"))
    p50_h = [httpx.get(f"{server.url}/api/v1/valves/{v}", headers={"Authorization": "Bearer rd-0123456789abcdef"}).json()
             ["prognosis"]["rul_s"]["p50"] / 3600 for v in ("a1", "a2", "b1")]
    width, edges, counts = bins["width"], bins["edges"], bins["counts"]
    assert edges == [pytest.approx(i * width) for i in range(len(counts) + 1)]
    mantissa = width / 10 ** math.floor(math.log10(width))
    assert min(abs(mantissa - m) for m in (1, 2, 2.5, 5, 10)) < 1e-9  # a nice step
    assert 1 <= len(counts) <= 8 and sum(counts) == 3 and bins["unbounded"] == 0
    expected = [0] * len(counts)
    for h in p50_h:
        expected[min(int(h // width), len(counts) - 1)] += 1
    assert counts == expected
    assert edges[-1] >= min(max(p50_h), 2 * sorted(p50_h)[1]) - 1e-9  # the range covers the fleet (clipped at 2x p90)


def test_api_docs_render_without_internet(browser, server):
    context = browser.new_context()
    outside: list[str] = []

    def only_the_server(route):
        if route.request.url.startswith(server.url):
            route.continue_()
        else:
            outside.append(route.request.url)
            route.abort()

    context.route("**/*", only_the_server)
    tab = context.new_page()
    tab.goto(f"{server.url}/docs")
    tab.wait_for_selector(".swagger-ui .opblock-summary-path", timeout=15_000)
    paths = tab.locator(".opblock-summary-path").all_inner_texts()
    assert "/api/v1/valves/{valve_id}" in [p.replace("\u200b", "") for p in paths]
    assert outside == []
    context.close()


def test_scorecard_and_lives_on_the_dashboard(page, server, telemetry, screenshot):
    auth = {"Authorization": "Bearer adm-0123456789abcdef"}
    page.goto(f"{server.url}/?token=rd-0123456789abcdef")
    page.wait_for_function("document.querySelectorAll('#fleet-table tbody tr').length === 3")
    assert page.locator("#scorecard [data-role=empty]").is_visible()
    results = [telemetry.post(server, "a1", n=300) for _ in range(4)]
    last_t = results[-1]["prognosis"]["last_t"]
    for kind, t in (("failed", last_t), ("replaced", last_t + 1.0)):
        response = httpx.post(f"{server.url}/api/v1/valves/a1/events", json={"kind": kind, "t": t}, headers=auth)
        assert response.status_code == 201, response.text
    card = httpx.get(f"{server.url}/api/v1/scorecard", headers=auth).json()
    assert card["fleet"]["lives"] == 1 and card["fleet"]["predictions"] >= 2  # those from 25% to 90% of life
    page.reload()
    page.wait_for_selector("#scorecard table:not([hidden])")
    fleet_row = page.locator("#scorecard tr.fleet td")
    assert fleet_row.nth(3).inner_text() == str(card["fleet"]["predictions"])
    assert fleet_row.nth(4).inner_text() == f"{round(card['fleet']['in_alpha'] * 100)}%"
    early = page.locator("#scorecard tr.fleet td[data-col=early_miss]").inner_text()
    assert early == f"{math.floor(card['fleet']['early_miss90'] * 100 + 0.5)}%"  # Math.round's half up
    needed = card["fleet"]["interval_scale_needed90"]
    cell = page.locator("#scorecard tr.fleet td[data-col=scale_needed]").inner_text()
    assert cell == ("–" if needed is None else f"{needed:.2f}" if needed < 10 else f"{needed:.1f}")  # format.js num
    # the lives' scale to set is a model's: shown on its row, not on the fleet's
    suggested = card["models"][0]["lives_interval_scale_suggested"]
    cell = page.locator("#scorecard tr[data-model=m1] td[data-col=lives_scale]").inner_text()
    assert cell == ("–" if suggested is None else f"{suggested:.2f}" if suggested < 10 else f"{suggested:.1f}")
    assert page.locator("#scorecard tr.fleet td[data-col=lives_scale]").inner_text() == ""
    assert page.locator("#scorecard tr[data-model=m1]").count() == 1
    assert page.locator("tr[data-valve-id=a1] [data-life]").inner_text().strip() == "life 2"
    assert page.locator("tr[data-valve-id=a1]").get_attribute("data-status") == "no_data"
    screenshot("fleet-scorecard")

    page.goto(f"{server.url}/valves/a1?token=rd-0123456789abcdef")
    page.wait_for_selector("#events tbody tr[data-kind=replaced]")
    assert page.locator("#summary [data-col=life] strong").inner_text() == "2"
    kinds = page.locator("#events tbody tr").evaluate_all("rows => rows.map(r => r.dataset.kind)")
    assert kinds == ["failed", "replaced"]
    start = last_t + 2.0  # the new life's samples come after the replacement
    body = {"t": (start + telemetry.t[:300]).tolist(), "command_ma": telemetry.command_ma[:300].tolist(),
            "position_deg": telemetry.position_deg[:300].tolist(), "batch_id": "a1-life2-0"}
    new = httpx.post(f"{server.url}/api/v1/valves/a1/telemetry", json=body, headers=auth, timeout=60).json()
    assert new["prognosis"]["life"] == 2  # the first batch of the new life, shown live
    page.wait_for_function("document.querySelector('#summary [data-col=status]').textContent !== 'no data'")


def test_pages_keep_their_content_security_policy(browser, server, telemetry, console):
    """Under the service's CSP (no bypass) both pages load their scripts, styles and live
    stream with no violation in the console."""
    telemetry.post(server, "a1")
    context = browser.new_context(viewport={"width": 1280, "height": 900})
    try:
        tab = context.new_page()
        console.watch(tab)
        for path in ("/?token=rd-0123456789abcdef", "/valves/a1?token=rd-0123456789abcdef"):
            response = tab.goto(f"{server.url}{path}")
            assert "frame-ancestors 'none'" in response.headers["content-security-policy"]
            tab.wait_for_selector("#live-state[data-state=live]")
    finally:
        context.close()
