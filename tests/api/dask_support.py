"""A real Dask cluster for tests: ``dask scheduler`` and ``dask worker`` processes on 127.0.0.1."""

from __future__ import annotations

import subprocess
import sys
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path

import pytest

from pidlab.service.cluster import worker_env

from .support import deadline_loop, free_port, pidlab_env


@dataclass
class DaskProcesses:
    """A scheduler and its workers, each a separate process (as on a real cluster)."""

    log_dir: Path
    address: str = ""
    scheduler: subprocess.Popen[bytes] | None = None
    workers: list[subprocess.Popen[bytes]] = field(default_factory=list)

    def _env(self) -> dict[str, str]:
        env = pidlab_env(self.log_dir / "data")
        env.update(worker_env())
        return env

    def start_scheduler(self) -> None:
        port = free_port()
        self.address = f"tcp://127.0.0.1:{port}"
        log = (self.log_dir / "scheduler.log").open("ab")
        self.scheduler = subprocess.Popen(
            [sys.executable, "-m", "dask", "scheduler", "--host", "127.0.0.1", "--port", str(port),
             "--no-dashboard", "--no-show"],
            env=self._env(), stdout=log, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL)
        log.close()

    def start_worker(self) -> subprocess.Popen[bytes]:
        """One single-threaded worker process without a nanny (so killing it kills the worker)."""
        k = len(self.workers)
        log = (self.log_dir / f"worker-{k}.log").open("ab")
        proc = subprocess.Popen(
            [sys.executable, "-m", "dask", "worker", self.address, "--nthreads", "1",
             "--no-nanny", "--no-dashboard", "--host", "127.0.0.1", "--name", f"w{k}",
             "--death-timeout", "60"],
            env=self._env(), stdout=log, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL)
        log.close()
        self.workers.append(proc)
        return proc

    def wait_for_workers(self, n: int, seconds: float = 120) -> None:
        from distributed import Client

        from pidlab.service.cluster import _warm

        with Client(self.address, timeout=seconds, set_as_default=False) as client:
            client.wait_for_workers(n, timeout=seconds)
            client.run(_warm)  # numba kernels loaded before the first test's points

    def stop(self) -> None:
        for proc in [*self.workers, self.scheduler]:
            if proc is not None and proc.poll() is None:
                proc.kill()
                proc.wait(30)


@pytest.fixture(scope="session")
def dask_cluster(tmp_path_factory: pytest.TempPathFactory) -> Iterator[DaskProcesses]:
    """``dask scheduler`` and two ``dask worker`` processes (``w1`` is the one a test may
    kill), killed at teardown."""
    procs = DaskProcesses(tmp_path_factory.mktemp("dask"))
    try:
        procs.start_scheduler()
        for _ in deadline_loop(60, 0.1):  # the scheduler must listen before workers connect
            if procs.scheduler is not None and procs.scheduler.poll() is not None:
                raise RuntimeError((procs.log_dir / "scheduler.log").read_text()[-2000:])
            if "Scheduler at" in (procs.log_dir / "scheduler.log").read_text():
                break
        for _ in range(2):
            procs.start_worker()
        procs.wait_for_workers(2)
        yield procs
    finally:
        procs.stop()
