"""``valve-health serve`` and ``valve-health worker`` as real subprocesses on loopback, for the
benchmarks, the soak and the fault tests (which kill them, stop their database, run two)."""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import tempfile
import time
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path

import httpx


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def rss_mb(pid: int) -> float:
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024.0
    return float("nan")


def cpu_s(pid: int) -> float:
    """CPU seconds (user + system, every thread) the process has used so far."""
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")  # utime, stime: fields 14, 15


class Process:
    """One ``valve-health`` subprocess; its stderr goes to ``log_path``."""

    def __init__(self, command: list[str], env: dict[str, str], log_path: Path, wrapper: Sequence[str] = ()) -> None:
        self.log_path = log_path
        self._log = open(log_path, "wb")
        self.popen = subprocess.Popen([*wrapper, sys.executable, "-m", "app.cli", *command], env=env,
                                      stdout=subprocess.DEVNULL, stderr=self._log)

    @property
    def pid(self) -> int:
        return self.popen.pid

    def log_tail(self, chars: int = 3000) -> str:
        self._log.flush()
        return self.log_path.read_text(errors="replace")[-chars:]

    def alive(self) -> bool:
        return self.popen.poll() is None

    def kill(self) -> None:
        """SIGKILL: no clean-up of any kind, as a crash or the OOM killer would do it."""
        if self.alive():
            self.popen.send_signal(signal.SIGKILL)
        self.popen.wait(30)

    def stop(self, timeout_s: float = 20.0) -> None:
        if self.alive():
            self.popen.terminate()
            try:
                self.popen.wait(timeout_s)
            except subprocess.TimeoutExpired:
                self.kill()
        self._log.close()


def _env(database_url: str, env: dict[str, str] | None) -> dict[str, str]:
    return {**os.environ, "VALVE_HEALTH_DATABASE_URL": database_url, "VALVE_HEALTH_API_KEYS": "", **(env or {})}


class Server(Process):
    def __init__(self, command: list[str], env: dict[str, str], log_path: Path, port: int,
                 wrapper: Sequence[str] = ()) -> None:
        super().__init__(command, env, log_path, wrapper)
        self.port = port
        self.base_url = f"http://127.0.0.1:{port}"
        self.ready_s = float("nan")

    def wait_ready(self, timeout_s: float = 120.0) -> float:
        """Seconds until ``/healthz`` answered 200."""
        started = time.perf_counter()
        deadline = started + timeout_s
        while time.perf_counter() < deadline:
            if not self.alive():
                raise RuntimeError(f"valve-health serve exited {self.popen.returncode}: {self.log_tail()}")
            try:
                if httpx.get(self.base_url + "/healthz", timeout=2).status_code == 200:
                    self.ready_s = time.perf_counter() - started
                    return self.ready_s
            except httpx.HTTPError:
                pass
            time.sleep(0.2)
        raise RuntimeError(f"valve-health serve not ready within {timeout_s:.0f} s: {self.log_tail()}")


def start_server(database_url: str, *, env: dict[str, str] | None = None, worker: bool = True,
                 log_dir: Path | None = None, log_level: str = "warning", wrapper: Sequence[str] = (),
                 args: Sequence[str] = ()) -> Server:
    """A ``valve-health serve`` on a spare loopback port, ready to answer; ``wrapper`` is a
    command prefix (e.g. ``setpriv`` to drop capabilities), ``args`` more options of ``serve``
    (e.g. ``--workers 2``)."""
    port = free_port()
    log_dir = log_dir or Path(tempfile.mkdtemp(prefix="valve-health-proc-"))
    command = ["serve", "--port", str(port), "--log-level", log_level, *([] if worker else ["--no-worker"]), *args]
    server = Server(command, _env(database_url, env), log_dir / f"serve-{port}.log", port, wrapper)
    try:
        server.wait_ready()
    except BaseException:
        server.stop()
        raise
    return server


def start_worker(database_url: str, *, env: dict[str, str] | None = None, log_dir: Path | None = None,
                 poll_s: float = 0.2) -> Process:
    """A ``valve-health worker`` process (it has no port; watch its jobs in the database)."""
    log_dir = log_dir or Path(tempfile.mkdtemp(prefix="valve-health-proc-"))
    path = log_dir / f"worker-{time.monotonic_ns()}.log"
    return Process(["worker", "--poll-s", str(poll_s)], _env(database_url, env), path)


@contextmanager
def server(database_url: str, **kwargs) -> Iterator[Server]:
    """``start_server`` as a context: stopped (SIGTERM, then SIGKILL) on the way out."""
    proc = start_server(database_url, **kwargs)
    try:
        yield proc
    finally:
        proc.stop()
