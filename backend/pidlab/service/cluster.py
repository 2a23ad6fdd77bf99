"""The Dask cluster that sweeps and robustness studies run on.

By default an embedded ``LocalCluster`` of worker *processes*, one per core (numba's
kernels release the GIL, but the Python glue of a session does not, so threads would
serialise), started on first use and closed with the server or the CLI. With
``PIDLAB_DASK_SCHEDULER=tcp://host:8786`` the same tasks go to an existing cluster
(``dask scheduler`` / ``dask worker`` on other machines, dask-jobqueue, dask-kubernetes);
its workers need pidlab importable, e.g. the same container image.

Tasks are plain module-level functions of :mod:`pidlab.core` (``sweep.run_points``,
``robustness.run_samples``), so a worker needs nothing but the package.
"""

from __future__ import annotations

import logging
import math
import os
import threading
from collections.abc import Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Any

import pidlab

if TYPE_CHECKING:
    from distributed import Client

log = logging.getLogger("pidlab.cluster")

ENV_SCHEDULER = "PIDLAB_DASK_SCHEDULER"
ENV_WORKERS = "PIDLAB_DASK_WORKERS"
#: Tasks per worker a job is cut into: enough for load balancing and a steady stream of
#: progress, few enough that scheduling costs stay small next to the work.
TASKS_PER_WORKER = 8
#: Points per task at most (a sweep point is ~10 ms of work, so ~0.25 s per task).
MAX_BATCH = 25


#: Dask's statistical profiler samples every worker thread's stack every 10 ms while a
#: task runs (for the dashboard's profile page, which pidlab does not serve); on the paper
#: sweep it cost about a tenth of the workers' CPU (bench/sweep.py: 1 worker +10.3 % CPU
#: over the serial loop with it, +7.6 % without; 2 workers 78 % → 82 % efficient).
WORKER_CONFIG = {"DASK_DISTRIBUTED__WORKER__PROFILE__ENABLED": "False"}


def worker_env() -> dict[str, str]:
    """Environment for worker processes: this pidlab importable first (as on the server),
    and :data:`WORKER_CONFIG` (set the same on the workers of a cluster of your own)."""
    backend = str(Path(pidlab.__file__).resolve().parents[1])
    path = os.environ.get("PYTHONPATH")
    parts = [backend] + ([p for p in path.split(os.pathsep) if p and p != backend] if path else [])
    return {"PYTHONPATH": os.pathsep.join(parts), **WORKER_CONFIG}


def batch_size(n_units: int, n_workers: int, max_batch: int = MAX_BATCH) -> int:
    """Units per task: about ``TASKS_PER_WORKER`` tasks per worker, at most ``max_batch``."""
    return max(1, min(max_batch, math.ceil(n_units / max(1, n_workers * TASKS_PER_WORKER))))


def _warm() -> bool:
    """Run on each worker: load (or compile) the numba kernels before the first point."""
    from pidlab.core import jobs

    jobs.warmup()
    return True


class Cluster:
    """A lazily started Dask client, shared by every job of this process (thread-safe)."""

    def __init__(self, address: str | None = None, n_workers: int | None = None) -> None:
        self.address = address
        self.n_workers_wanted = n_workers
        self._lock = threading.Lock()
        self._client: Client | None = None
        self._cluster: Any = None
        self._closed = False

    @classmethod
    def from_env(cls, environ: Mapping[str, str] | None = None) -> Cluster:
        env = os.environ if environ is None else environ
        address = env.get(ENV_SCHEDULER, "").strip() or None
        raw = env.get(ENV_WORKERS, "").strip()
        workers = None
        if raw:
            try:
                workers = int(raw)
            except ValueError:
                raise ValueError(f"{ENV_WORKERS} must be a whole number, got {raw!r}") from None
            if workers < 1:
                raise ValueError(f"{ENV_WORKERS} must be at least 1, got {workers}")
        return cls(address, workers)

    @property
    def started(self) -> bool:
        return self._client is not None

    def client(self) -> Client:
        """The Dask client; the first call starts the local cluster (a few seconds)."""
        with self._lock:
            if self._closed:
                raise RuntimeError("the cluster is shut down")
            if self._client is None:
                self._client = self._start()
            return self._client

    def _start(self) -> Client:
        import dask
        from distributed import Client, LocalCluster

        if self.address:
            log.info("using the Dask scheduler at %s", self.address)
            client = Client(self.address, timeout=30, set_as_default=False)
        else:
            n = self.n_workers_wanted or os.cpu_count() or 1
            log.info("starting a local Dask cluster of %d worker processes", n)
            # A nanny hands its worker this process's Dask config (which outranks the
            # worker's environment), so the profiler is turned off here too.
            with dask.config.set({"distributed.worker.profile.enabled": False}):
                self._cluster = LocalCluster(
                    n_workers=n, threads_per_worker=1, processes=True, dashboard_address=None,
                    host="127.0.0.1", env=worker_env(), silence_logs=logging.WARNING,
                )
            client = Client(self._cluster, set_as_default=False)
            try:
                client.run(_warm)
            except Exception:  # a worker that fails to warm up still compiles on first use
                log.exception("warming the Dask workers failed")
        return client

    def n_workers(self) -> int:
        """Workers (threads in all) the cluster has right now (at least 1)."""
        info = self.client().scheduler_info(n_workers=-1)
        threads = sum(int(w.get("nthreads", 1)) for w in info.get("workers", {}).values())
        return max(1, threads)

    def close(self) -> None:
        """Close the client, and the local cluster if this process started it (idempotent)."""
        with self._lock:
            self._closed = True
            client, cluster = self._client, self._cluster
            self._client = self._cluster = None
        if client is not None:
            try:
                client.close(timeout=10)
            except Exception:
                log.exception("closing the Dask client failed")
        if cluster is not None:
            try:
                cluster.close(timeout=20)
            except Exception:
                log.exception("closing the local Dask cluster failed")
