"""The surrogate refit worker: claims refit jobs from the database and runs the offline fit."""

from app.worker.refit import WorkerThread, run_forever, run_once

__all__ = ["WorkerThread", "run_forever", "run_once"]
