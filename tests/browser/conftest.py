"""Fixtures for the browser tests: Debian's headless Chromium driven by Playwright, a real
uvicorn server on a migrated SQLite file with keys, a fitted model and fresh telemetry.

Skipped only where /usr/bin/chromium is missing and CI is not set; in CI a missing browser fails.
"""

from __future__ import annotations

import os
import time
from collections.abc import Iterator
from pathlib import Path

import httpx
import numpy as np
import pytest

from tests.live_server import LiveServer, serve

CHROMIUM = Path("/usr/bin/chromium")
CHROMIUM_ARGS = ["--no-sandbox", "--disable-gpu", "--disable-background-networking",
                 "--disable-component-update", "--disable-sync", "--no-first-run"]
SCREENSHOTS = Path(__file__).resolve().parents[2] / "artifacts" / "screenshots"
API = "/api/v1"
KEYS = "adm-0123456789abcdef:admin:Shift lead,ing-0123456789abcdef:ingest,rd-0123456789abcdef:read"
ADMIN = {"Authorization": "Bearer adm-0123456789abcdef"}
INGEST = {"Authorization": "Bearer ing-0123456789abcdef"}


def _require_browser() -> None:
    problem = None
    if not CHROMIUM.exists():
        problem = f"{CHROMIUM} is missing (apt-get install chromium)"
    else:
        try:
            import playwright.sync_api  # noqa: F401
        except ImportError:
            problem = "playwright is not installed (pip install -e '.[test]')"
    if problem is None:
        return
    if os.environ.get("CI"):
        pytest.fail(f"browser tests cannot run in CI: {problem}", pytrace=False)
    pytest.skip(problem)


@pytest.fixture(scope="session")
def browser():
    _require_browser()
    from playwright.sync_api import sync_playwright

    with sync_playwright() as playwright:
        chromium = playwright.chromium.launch(executable_path=str(CHROMIUM), headless=True, args=CHROMIUM_ARGS)
        yield chromium
        chromium.close()


class Console:
    """Console errors and uncaught exceptions of every page opened in a test, while the test
    runs: once it has returned, its server may stop before its pages close (fixtures end in any
    order), and a page still polling or reconnecting then is no error of the page."""

    def __init__(self) -> None:
        self.errors: list[str] = []
        self.recording = True

    def _record(self, error: str) -> None:
        if self.recording:
            self.errors.append(error)

    def watch(self, page) -> None:
        page.on("console", lambda m: self._record(f"console.{m.type}: {m.text}") if m.type == "error" else None)
        page.on("pageerror", lambda e: self._record(f"pageerror: {e}"))


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_call(item):
    """Stop recording console errors when the test body ends (see Console)."""
    yield
    watcher = getattr(item, "funcargs", {}).get("console")
    if isinstance(watcher, Console):
        watcher.recording = False


@pytest.fixture
def console() -> Iterator[Console]:
    watcher = Console()
    yield watcher
    assert watcher.errors == [], watcher.errors


@pytest.fixture
def page(browser, console):
    # the harness evaluates its predicates in the page (wait_for_function), which the CSP
    # forbids; test_pages_keep_their_content_security_policy loads the pages under it
    context = browser.new_context(viewport={"width": 1280, "height": 900}, accept_downloads=True,
                                  bypass_csp=True)
    context.set_default_timeout(10_000)
    tab = context.new_page()
    console.watch(tab)
    yield tab
    context.close()


@pytest.fixture
def screenshot(page):
    SCREENSHOTS.mkdir(parents=True, exist_ok=True)

    def take(name: str) -> Path:
        path = SCREENSHOTS / f"{name}.png"
        page.screenshot(path=str(path), full_page=True)
        return path

    return take


class Telemetry:
    """Simulated 10 Hz telemetry of a wearing valve; each valve's stream is timed so that its
    120 s end about now (an up-to-date fleet, nothing stale)."""

    def __init__(self, sim) -> None:
        self.t = sim.t_s - sim.t_s[0]
        self.command_ma, self.position_deg = sim.command_ma, sim.position_deg
        self.cursor: dict[str, int] = {}
        self.start_t: dict[str, float] = {}

    def post(self, server: LiveServer, valve_id: str, n: int = 300, *, command_ma: float | None = None) -> dict:
        """The valve's next ``n`` samples (every command ``command_ma`` when given: a broken loop)."""
        start = self.cursor.get(valve_id, 0)
        stop = min(start + n, self.t.size)
        t0 = self.start_t.setdefault(valve_id, time.time() - self.t[-1] + 5.0)
        command = self.command_ma[start:stop] if command_ma is None else np.full(stop - start, command_ma)
        body = {"t": (t0 + self.t[start:stop]).tolist(), "command_ma": command.tolist(),
                "position_deg": self.position_deg[start:stop].tolist(), "batch_id": f"{valve_id}-{start}"}
        response = httpx.post(f"{server.url}{API}/valves/{valve_id}/telemetry", json=body, headers=INGEST,
                              timeout=60)
        assert response.status_code == 200, response.text
        self.cursor[valve_id] = stop
        return response.json()


@pytest.fixture(scope="session")
def simulated():
    from prognostics import ValveParams
    from prognostics.simulate import Scenario, paper_scenarios, simulate

    friction = paper_scenarios(ValveParams())["friction"]
    return simulate(Scenario("browser", friction.friction_wear_rate * 20, 0.0, 0.8, duration_s=120.0),
                    rng=np.random.default_rng(3)).telemetry


@pytest.fixture
def telemetry(simulated) -> Telemetry:
    return Telemetry(simulated)


@pytest.fixture
def server(tmp_path) -> Iterator[LiveServer]:
    """A served app with keys, model m1 fitted, and valves a1, a2 (north) and b1 (south) registered."""
    from app.db.engine import Database
    from app.main import create_app
    from app.db.migrate import upgrade
    from app.settings import Settings
    from app.worker import run_once
    from prognostics import ValveParams

    url = f"sqlite:///{tmp_path / 'browser.db'}"
    upgrade(url)
    with serve(create_app(Settings(database_url=url, api_keys=KEYS))) as live:
        # set-up calls, not what the tests check: httpx's 5 s default once timed out a PUT on a
        # loaded CI host, in-process beside the previous test's Chromium
        with httpx.Client(base_url=live.url, headers=ADMIN, timeout=30.0) as http:
            assert http.put(f"{API}/models/m1", json=ValveParams().as_dict()).status_code == 201
            db = Database.from_url(url)
            assert run_once(db) is not None
            db.dispose()
            for valve_id, site in (("a1", "north"), ("a2", "north"), ("b1", "south")):
                response = http.put(f"{API}/valves/{valve_id}",
                                    json={"model_id": "m1", "site": site, "label": f"test valve {valve_id}"})
                assert response.status_code == 201
        yield live
