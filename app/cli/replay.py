"""``valve-health replay VALVE_ID``: re-estimate one valve's current life under its model's current
version now, in this process, with a progress bar (a worker holding the replay is followed instead)."""

from __future__ import annotations

import argparse
import json
import signal
import sys
import threading
from typing import Any, TextIO

from app.cli.startup_checks import check_database, load_settings

BAR_WIDTH = 30
FOLLOW_POLL_S = 0.5


class ProgressBar:
    """``[#########---------------------]  30%  12/40 batches`` redrawn in place on ``stream``."""

    def __init__(self, stream: TextIO) -> None:
        self.stream = stream
        self.drawn = False

    def update(self, view: dict[str, Any]) -> None:
        progress = view["progress"] or 0.0
        filled = round(progress * BAR_WIDTH)
        total = view["batches_total"] if view["batches_total"] is not None else "?"
        self.stream.write(f"\r[{'#' * filled}{'-' * (BAR_WIDTH - filled)}] {progress:4.0%}  "
                          f"{view['batches_done']}/{total} batches  {view['state']}")
        self.stream.flush()
        self.drawn = True

    def close(self) -> None:
        if self.drawn:
            self.stream.write("\n")
            self.stream.flush()


def cmd_replay(args: argparse.Namespace) -> int:
    from app.db.engine import Database
    from app.errors import ServiceError
    from app.models.replay import ACTIVE_STATES
    from app.services import replay as service
    from app.worker.refit import default_worker_id

    settings = load_settings(replay_chunk_batches=args.chunk_batches)
    check_database(settings.database_url)
    db = Database.from_settings(settings)
    stop = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):  # stop at the next checkpoint; the worker resumes it
        signal.signal(sig, lambda *_: stop.set())
    bar = ProgressBar(sys.stderr)
    try:
        try:
            view, _ = service.request_replay(db, valve_id=args.valve_id)
        except ServiceError as exc:
            print(f"valve-health replay: {exc.message}", file=sys.stderr)
            return 1
        bar.update(view)
        ran = service.run_next(db, worker_id=f"cli:{default_worker_id()}",
                               policy=service.ReplayPolicy.from_settings(settings), valve_id=args.valve_id,
                               stop=stop, progress=bar.update)
        view = service.get_replay(db, valve_id=args.valve_id)
        while ran is None and view["state"] in ACTIVE_STATES and not stop.is_set():  # a worker holds it
            stop.wait(FOLLOW_POLL_S)
            view = service.get_replay(db, valve_id=args.valve_id)
            bar.update(view)
    finally:
        bar.close()
        db.dispose()
    print(json.dumps(view, default=str))
    return 0 if view["state"] == "done" else 1


def register(subparsers) -> None:
    parser = subparsers.add_parser(
        "replay", help="re-estimate a valve's current life from its stored telemetry under its model's current version")
    parser.add_argument("valve_id")
    parser.add_argument("--chunk-batches", type=int, default=None,
                        help="stored batches per checkpoint (default VALVE_HEALTH_REPLAY_CHUNK_BATCHES)")
    parser.set_defaults(func=cmd_replay)
