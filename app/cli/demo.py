"""``valve-health demo``: the service on a fresh SQLite file with its refit worker, and a simulated
fleet (``prognostics.simulate``) streamed through the real HTTP API at accelerated time. A valve
whose simulated life reaches its true end gets a ``failed`` event there and, a while later, a
``replaced`` event and a new simulated life, so the demo runs until stopped. One valve's logger
goes quiet now and then (stale telemetry) and one valve's 4-20 mA loop breaks now and then (NAMUR
NE 43 loop faults), so the fleet shows every NE 107 category over time."""

from __future__ import annotations

import argparse
import sys
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import httpx
import numpy as np

from app.cli.startup_checks import ConfigurationError, bind_port, check_database, load_settings, port_number

API = "/api/v1"
MODEL_ID = "demo-actuator"
SITES = ("north", "south", "east", "west")
MODES = ("friction", "resistance", "both")
MOVING_FRACTIONS = (1.0, 0.75, 0.5, 0.3)
LIFE_FACTORS = (1.0, 0.6, 1.5, 0.8, 1.2)  # life at full motion relative to ~10,000 s
# the demo model's NE 107 rules: lives of hours at accelerated time, a fleet posted every second
DEMO_RULES = {"planning_horizon_s": 2500.0, "stroke_time_warning_fraction": 0.95, "stale_after_s": 8.0}
# (period, start, length) in wall seconds: when valve-07's logger is silent and valve-05's loop broken
OUTAGE = (150.0, 100.0, 25.0)
LOOP_FAULT = (90.0, 60.0, 15.0)
LOOP_FAULT_MA = 1.8  # what a broken 4-20 mA loop reads (below NAMUR NE 43's 3.6 mA)
MAX_BATCH_SAMPLES = 50_000  # a backlog after an outage goes in pieces


@dataclass
class DemoValve:
    valve_id: str
    site: str
    label: str
    scenario: object
    t_s: np.ndarray | None = None
    command_ma: np.ndarray | None = None
    position_deg: np.ndarray | None = None
    eol_s: float | None = None
    cursor: int = 0
    life: int = 1
    base_s: float = 0.0  # simulated time at which this life's t_s = 0 is streamed
    ended_at: float | None = None  # wall clock (monotonic) at which this life's stream ended
    outage: tuple[float, float, float] | None = None  # (period, start, length), wall s: nothing posted
    loop_fault: tuple[float, float, float] | None = None  # (period, start, length), wall s: broken loop

    def simulate(self, params, rng: np.random.Generator) -> None:
        """A new simulated life of this valve's scenario, streamed from its start."""
        from prognostics.simulate import simulate

        sim = simulate(self.scenario, params, rng=rng)
        self.t_s, self.command_ma, self.position_deg = (sim.telemetry.t_s, sim.telemetry.command_ma,
                                                       sim.telemetry.position_deg)
        self.eol_s = sim.truth.eol_s
        self.cursor = 0
        self.ended_at = None

    @property
    def done(self) -> bool:
        return self.t_s is not None and self.cursor >= self.t_s.size


def fleet(n: int, params, *, max_usage_s: float | None = None) -> list[DemoValve]:
    """``n`` valves cycling through damage modes, usage fractions and wear rates."""
    from prognostics.simulate import Scenario, paper_scenarios

    base = paper_scenarios(params)
    w_b = base["friction"].friction_wear_rate
    w_r = base["resistance"].resistance_wear_rate
    out = []
    for i in range(n):
        mode = MODES[i % len(MODES)]
        fraction = MOVING_FRACTIONS[(i // len(MODES)) % len(MOVING_FRACTIONS)]
        life = LIFE_FACTORS[i % len(LIFE_FACTORS)]
        share_b = {"friction": 1.0, "resistance": 0.0, "both": 0.5}[mode]
        scenario = Scenario(f"{mode}-{int(fraction * 100)}", share_b * w_b / life,
                            (1.0 - share_b) * w_r / life, fraction, duration_s=max_usage_s)
        out.append(DemoValve(valve_id=f"valve-{i + 1:02d}", site=SITES[(i // 4) % len(SITES)],
                             label=f"{mode} wear, moving {fraction:.0%}, life x{life:g}", scenario=scenario,
                             outage=OUTAGE if i == 6 else None, loop_fault=LOOP_FAULT if i == 4 else None))
    return out


def _start_server(app, sock):
    import uvicorn

    host, port = sock.getsockname()[:2]
    server = uvicorn.Server(uvicorn.Config(app, host=host, port=port, log_level="warning"))
    thread = threading.Thread(target=server.run, kwargs={"sockets": [sock]}, name="demo-server", daemon=True)
    thread.start()
    deadline = time.monotonic() + 60
    while not server.started:
        if not thread.is_alive() or time.monotonic() > deadline:
            raise RuntimeError(f"the demo server did not start on 127.0.0.1:{port}")
        time.sleep(0.05)
    return server, thread


def _check(response: httpx.Response) -> dict:
    if response.status_code >= 400:
        raise RuntimeError(f"{response.request.method} {response.request.url} -> "
                           f"{response.status_code}: {response.text[:500]}")
    return response.json()


def _print_fleet(http: httpx.Client, valves: list[DemoValve], sim_s: float) -> None:
    page = _check(http.get(f"{API}/valves", params={"sort": "rul", "limit": 1000}))
    truth = {v.valve_id: v for v in valves}
    print(f"\n-- simulated time {sim_s:,.0f} s --")
    print(f"{'valve':<10} {'site':<6} {'status':<12} {'NE 107':<21} {'usage s':>9} {'RUL p50 s':>10} "
          f"{'true RUL s':>10}  profile")
    for item in page["items"]:
        v = truth.get(item["valve_id"])
        prog = item["prognosis"] or {}
        rul = (prog.get("rul_s") or {}).get("p50")
        true_rul = None if v is None or v.eol_s is None else max(v.eol_s - item["usage_time_s"], 0.0)
        print(f"{item['valve_id']:<10} {item['site'] or '':<6} {prog.get('status') or '-':<12} "
              f"{item['ne107']['category']:<21} {item['usage_time_s']:>9.0f} {'-' if rul is None else f'{rul:,.0f}':>10} "
              f"{'-' if true_rul is None else f'{true_rul:,.0f}':>10}  {v.label if v else ''}")
    sys.stdout.flush()


def _event(http: httpx.Client, v: DemoValve, kind: str, t: float, note: str) -> None:
    _check(http.post(f"{API}/valves/{v.valve_id}/events", json={"kind": kind, "t": t, "note": note}))


def stream(http: httpx.Client, valves: list[DemoValve], *, speed: float, batch_s: float,
           t0: float, report_every_s: float = 10.0, stop: threading.Event | None = None,
           replace_after_s: float | None = None, lives: int | None = None,
           renew: Callable[[DemoValve], None] | None = None) -> int:
    """Post every valve's next ``speed * batch_s`` simulated seconds each ``batch_s`` wall seconds.

    A life that reached its true end gets a ``failed`` event at its last sample. With
    ``replace_after_s`` (wall seconds) and ``renew`` (draws the valve's next simulated life), a
    ``replaced`` event follows that long after its stream ended, and the next life streams from
    then on, up to ``lives`` lives per valve (None: until ``stop``). Returns the samples accepted.
    """
    sim_s = 0.0
    posted = 0
    started = time.monotonic()
    next_report = started + report_every_s

    def within(window: tuple[float, float, float] | None, tick: float) -> bool:
        if window is None:
            return False
        period, start, length = window
        return start <= (tick - started) % period < start + length

    def renewable(v: DemoValve) -> bool:
        return replace_after_s is not None and renew is not None and (lives is None or v.life < lives)

    while not (stop and stop.is_set()):
        if all(v.done and not renewable(v) for v in valves):
            break
        tick = time.monotonic()
        sim_s += speed * batch_s
        batches = []
        for v in valves:
            if v.done:
                if v.ended_at is None:
                    v.ended_at = tick
                    if v.eol_s is not None:
                        _event(http, v, "failed", t0 + v.base_s + float(v.t_s[-1]),
                               "simulated: the true end of life was reached")
                elif renewable(v) and tick - v.ended_at >= replace_after_s:
                    _event(http, v, "replaced", t0 + sim_s, "simulated: a new actuator of the same model")
                    v.base_s = sim_s + 1.0
                    v.life += 1
                    renew(v)
                continue
            end = min(int(np.searchsorted(v.t_s + v.base_s, sim_s, side="right")), v.cursor + MAX_BATCH_SAMPLES)
            if end <= v.cursor or within(v.outage, tick):  # a silent logger sends its backlog later
                continue
            sl = slice(v.cursor, end)
            command = v.command_ma[sl]
            if within(v.loop_fault, tick):
                command = np.full_like(command, LOOP_FAULT_MA)
            batches.append({"valve_id": v.valve_id, "batch_id": f"{v.valve_id}-{v.life}-{v.cursor}",
                            "t": (v.t_s[sl] + v.base_s + t0).tolist(), "command_ma": command.tolist(),
                            "position_deg": v.position_deg[sl].tolist()})
            v.cursor = end
        if batches:
            result = _check(http.post(f"{API}/telemetry", json={"batches": batches}))
            posted += result["accepted"]
        if time.monotonic() >= next_report:
            _print_fleet(http, valves, sim_s)
            next_report = time.monotonic() + report_every_s
        time.sleep(max(0.0, batch_s - (time.monotonic() - tick)))
    _print_fleet(http, valves, sim_s)
    return posted


def _claim(path: Path):
    """An open lock file beside the database, locked for as long as this demo runs; a second
    demo on the same file is refused before it deletes anything."""
    import fcntl

    lock = open(f"{path}.lock", "a+")  # noqa: SIM115 - held until the process ends
    try:
        fcntl.flock(lock, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError:
        lock.close()
        raise ConfigurationError(f"another demo is running on {path}; stop it or pass --database") from None
    return lock


DEMO_FUTURE_TOLERANCE_S = 10 * 365 * 86400.0


def run_demo(*, valves: int = 12, speed: float = 200.0, port: int | None = None,
             database: str = "valve_health_demo.db", batch_s: float = 1.0, exit_when_done: bool = False,
             max_usage_s: float | None = None, seed: int = 2015, replace_after_s: float | None = 20.0,
             lives: int | None = None) -> int:
    from prognostics import ValveParams

    from app.db.migrate import upgrade
    from app.main import create_app
    from app.settings import Settings

    if valves < 1 or speed <= 0 or batch_s <= 0:
        raise ConfigurationError(f"--valves must be >= 1 (was {valves}), --speed and --batch-s "
                                 f"positive (were {speed}, {batch_s})")
    port = load_settings(host="127.0.0.1", port=port).port  # --port, else VALVE_HEALTH_PORT
    path = Path(database).resolve()
    check_database(f"sqlite:///{path}", connect=False)
    lock = _claim(path)
    sock = bind_port("127.0.0.1", port)  # refuse a busy port before deleting anything
    for suffix in ("", "-wal", "-shm"):
        Path(f"{path}{suffix}").unlink(missing_ok=True)
    # the demo runs its own service on an accelerated clock that never stops: its samples run
    # ahead of the wall clock by design, so its service's future tolerance covers years
    settings = Settings(database_url=f"sqlite:///{path}", host="127.0.0.1", port=port, api_keys="",
                        future_tolerance_s=DEMO_FUTURE_TOLERANCE_S)
    upgrade(settings.database_url)
    from app.services.warmup import warm_up_service

    print("valve-health demo: loading the compiled kernels (the first run after installing compiles "
          "them, about half a minute)")
    sys.stdout.flush()
    warm_up_service()
    server, thread = _start_server(create_app(settings, start_worker=True), sock)
    base = f"http://127.0.0.1:{port}"
    print(f"valve-health demo: serving on {base} (database {path})")
    print(f"  open {base}/ for the live fleet dashboard (API documentation: {base}/docs)")
    sys.stdout.flush()
    params = ValveParams()
    try:
        with httpx.Client(base_url=base, timeout=120) as http:
            _check(http.put(f"{API}/models/{MODEL_ID}", json={**params.as_dict(), "ne107": DEMO_RULES}))
            members = fleet(valves, params, max_usage_s=max_usage_s)
            rng = np.random.default_rng(seed)
            for v in members:
                _check(http.put(f"{API}/valves/{v.valve_id}",
                                json={"model_id": MODEL_ID, "site": v.site, "label": v.label}))
                v.simulate(params, rng)
                print(f"  simulated {v.valve_id}: {v.label}, {v.t_s.size:,} samples"
                      + (f", true EOL at {v.eol_s:,.0f} s" if v.eol_s is not None else ""))
                sys.stdout.flush()
            deadline = time.monotonic() + 120
            while _check(http.get(f"{API}/models/{MODEL_ID}"))["serving_surrogate_version"] is None:
                if time.monotonic() > deadline:
                    print("  surrogate not ready after 120 s; predictions simulate directly (slower)")
                    break
                time.sleep(0.2)
            posted = stream(http, members, speed=speed, batch_s=batch_s, t0=float(int(time.time())),
                            replace_after_s=replace_after_s, lives=lives, renew=lambda v: v.simulate(params, rng))
            print(f"valve-health demo: streamed {posted:,} samples; every stream has ended")
            if not exit_when_done:
                print(f"  still serving the dashboard on {base}/ - Ctrl-C to stop")
                sys.stdout.flush()
                while thread.is_alive():
                    time.sleep(0.5)
    except KeyboardInterrupt:
        print("\nvalve-health demo: stopping")
    finally:
        server.should_exit = True
        thread.join(30)
        sock.close()
        lock.close()
    return 0


def cmd_demo(args: argparse.Namespace) -> int:
    return run_demo(valves=args.valves, speed=args.speed, port=args.port, database=args.database,
                    batch_s=args.batch_s, exit_when_done=args.exit_when_done,
                    max_usage_s=args.max_usage_s, seed=args.seed,
                    replace_after_s=None if args.replace_after_s < 0 else args.replace_after_s, lives=args.lives)


def register(subparsers) -> None:
    demo = subparsers.add_parser("demo", help="serve on SQLite and stream a simulated fleet through the API")
    demo.add_argument("--valves", type=int, default=12, help="fleet size (>= 1, default 12)")
    demo.add_argument("--speed", type=float, default=200.0, help="simulated seconds per wall second")
    demo.add_argument("--batch-s", type=float, default=1.0, help="wall seconds between fleet posts")
    demo.add_argument("--port", type=port_number, default=None, help="port 1-65535 (default VALVE_HEALTH_PORT or 8000)")
    demo.add_argument("--database", default="valve_health_demo.db", help="SQLite file (recreated)")
    demo.add_argument("--max-usage-s", type=float, default=None, help="stop each stream after this much time")
    demo.add_argument("--seed", type=int, default=2015)
    demo.add_argument("--replace-after-s", type=float, default=20.0,
                      help="wall seconds after a valve's life ends until it is replaced and streams a new one "
                           "(negative: never)")
    demo.add_argument("--lives", type=int, default=None, help="stop each valve after this many lives (default: "
                                                               "run until stopped)")
    demo.add_argument("--exit-when-done", action="store_true", help="stop serving when the fleet is done")
    demo.set_defaults(func=cmd_demo)
