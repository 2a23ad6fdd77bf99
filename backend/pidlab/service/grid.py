"""Sweep and robustness jobs on the Dask cluster: batching, streaming, cancel, per-owner limits.

A job is a validated plan cut into *units* (a sweep's grid points, a study's samples),
batched into Dask tasks. One thread per job submits its tasks and collects them with
``as_completed``: each finished batch's rows are kept and published at once as
``{"type": "point", ...}`` frames, then one ``{"type": "end", ...}``. Cancel cancels the
outstanding futures; a worker that dies mid-task is Dask's business: the scheduler reruns
its tasks elsewhere, so no point is lost.

Running jobs live in memory (with the last ``MAX_KEPT`` finished ones); when a job ends its
document is also written to the store (``store.grid``), so after a restart ``GET``, export
and delete still find it (as a :class:`StoredJob`).
"""

from __future__ import annotations

import logging
import os
import threading
import time
from collections import OrderedDict
from collections.abc import Callable, Mapping, Sequence
from concurrent.futures import CancelledError
from dataclasses import dataclass, field
from typing import Any

from pidlab.core import robustness, sweep
from pidlab.encoding import dumps
from pidlab.service.cluster import Cluster, batch_size
from pidlab.service.hub import Hub
from pidlab.service.limits import LimitExceeded
from pidlab.service.store import new_id
from pidlab.service.store.grid import GridRepository, GridRow

log = logging.getLogger("pidlab.grid")

#: Finished jobs kept in memory for GET and export.
MAX_KEPT = 100
#: Jobs running at once on the cluster, all owners together.
MAX_ACTIVE = 20
#: Grid points (or samples) one owner may have outstanding across their jobs.
DEFAULT_POINTS_PER_OWNER = 20_000
ENV_POINTS_PER_OWNER = "PIDLAB_MAX_SWEEP_POINTS"

ACTIVE = ("queued", "running")


def points_per_owner(environ: Mapping[str, str] | None = None) -> int:
    env = os.environ if environ is None else environ
    raw = env.get(ENV_POINTS_PER_OWNER, "").strip()
    if not raw:
        return DEFAULT_POINTS_PER_OWNER
    try:
        value = int(raw)
    except ValueError:
        raise ValueError(f"{ENV_POINTS_PER_OWNER} must be a whole number, got {raw!r}") from None
    if value < 1:
        raise ValueError(f"{ENV_POINTS_PER_OWNER} must be at least 1, got {value}")
    return value


@dataclass(frozen=True)
class Work:
    """What a job needs from its plan: how many units, a task per batch, the document."""

    kind: str  # "sweep" | "robustness"
    n_units: int
    task: Callable[[list[int]], tuple[Callable[..., list[dict[str, Any]]], tuple[Any, ...]]]
    unit_of: Callable[[dict[str, Any]], int]
    document: Callable[[Sequence[dict[str, Any]], str, str | None], dict[str, Any]]
    max_batch: int
    plan: Any = None  # the SweepPlan or RobustnessPlan


def sweep_work(plan: sweep.SweepPlan) -> Work:
    def task(indices: list[int]) -> tuple[Callable[..., list[dict[str, Any]]], tuple[Any, ...]]:
        return sweep.run_points, (sweep.batch_specs(plan, indices),)

    return Work("sweep", plan.n_points, task, lambda row: int(row["index"]),
                lambda rows, status, reason: sweep.document(plan, rows, status=status, reason=reason),
                max_batch=25, plan=plan)


def robustness_work(study: robustness.RobustnessPlan) -> Work:
    request = study.request
    # one sample costs ~15 ms per controller (its disk margins) plus ~5 ms per controller and
    # scenario (the simulation): aim at ~0.4 s per task
    per_sample_ms = len(study.controllers) * (15 + 5 * len(study.scenarios))
    max_batch = max(1, 400 // per_sample_ms)

    def task(indices: list[int]) -> tuple[Callable[..., list[dict[str, Any]]], tuple[Any, ...]]:
        return robustness.run_samples, (request, indices)

    return Work("robustness", study.samples, task, lambda row: int(row["sample"]),
                lambda rows, status, reason: robustness.document(study, rows, status=status,
                                                                 reason=reason),
                max_batch=max_batch, plan=study)


@dataclass(eq=False)
class GridJob:
    id: str
    owner: str
    work: Work
    created_at: float
    hub: Hub = field(default_factory=Hub)
    lock: threading.Lock = field(default_factory=threading.Lock)
    ended: threading.Event = field(default_factory=threading.Event)
    cancel_requested: threading.Event = field(default_factory=threading.Event)
    status: str = "queued"
    reason: str | None = None
    updated_at: float = 0.0
    rows: list[dict[str, Any]] = field(default_factory=list)
    units_done: set[int] = field(default_factory=set)
    n_tasks: int = 0
    batch: int = 0
    collected: bool = False  # the collector has left its loop

    @property
    def kind(self) -> str:
        return self.work.kind

    @property
    def outstanding(self) -> int:
        return 0 if self.status not in ACTIVE else self.work.n_units - len(self.units_done)

    def document(self) -> dict[str, Any]:
        with self.lock:
            rows = list(self.rows)
            status, reason = self.status, self.reason
        doc = self.work.document(rows, status, reason)
        doc.update(id=self.id, n_units=self.work.n_units, done_units=len(self.units_done))
        return doc


@dataclass(eq=False)
class StoredJob:
    """A finished job read back from the store (the server no longer holds it in memory)."""

    id: str
    owner: str
    kind: str
    status: str
    created_at: float
    updated_at: float
    doc: dict[str, Any]

    @classmethod
    def of(cls, row: GridRow) -> StoredJob:
        return cls(row.id, row.owner, row.kind, row.status, row.created_at, row.updated_at,
                   row.document)

    @property
    def n_tasks(self) -> int:
        return int(self.doc.get("n_tasks", 0))

    @property
    def batch(self) -> int:
        return int(self.doc.get("batch", 0))

    def document(self) -> dict[str, Any]:
        doc = dict(self.doc)
        doc.pop("n_tasks", None)
        doc.pop("batch", None)
        return doc


class GridManager:
    """Runs sweep and robustness jobs on a :class:`Cluster`; thread-safe. With a ``store``,
    every finished job's document is kept there too."""

    def __init__(self, cluster: Cluster, *, max_points_per_owner: int | None = None,
                 clock: Callable[[], float] = time.time,
                 store: GridRepository | None = None) -> None:
        self.cluster = cluster
        self.store = store
        self.max_points_per_owner = max_points_per_owner or points_per_owner()
        self._clock = clock
        self._lock = threading.Lock()
        self._jobs: OrderedDict[str, GridJob] = OrderedDict()
        self._closing = False

    # -- submitting ------------------------------------------------------------------
    def submit(self, work: Work, *, owner: str) -> GridJob:
        now = self._clock()
        job = GridJob(new_id(), owner, work, now, updated_at=now)
        with self._lock:
            if self._closing:
                raise LimitExceeded("The server is shutting down; try again in a moment.", 5)
            active = [j for j in self._jobs.values() if j.status in ACTIVE]
            mine = sum(j.outstanding for j in active if j.owner == owner)
            limit = self.max_points_per_owner
            if mine + work.n_units > limit:
                raise LimitExceeded(
                    f"You have {mine} grid points outstanding and this job adds {work.n_units}; at "
                    f"most {limit} at once. Wait for a sweep to finish or cancel one.", 10)
            if len(active) >= MAX_ACTIVE:
                raise LimitExceeded(f"The server is busy: {len(active)} sweeps are running. "
                                    "Try again shortly.", 10)
            self._jobs[job.id] = job
            self._forget_old()
        threading.Thread(target=self._run, args=(job,), name=f"pidlab-grid-{job.id[:8]}",
                         daemon=True).start()
        return job

    def _forget_old(self) -> None:
        done = [j for j in self._jobs.values() if j.status not in ACTIVE]
        for j in done[: max(0, len(done) - MAX_KEPT)]:
            del self._jobs[j.id]

    # -- queries ---------------------------------------------------------------------
    def get(self, job_id: str, kind: str | None = None) -> GridJob | None:
        with self._lock:
            job = self._jobs.get(job_id)
        if job is None or (kind is not None and job.work.kind != kind):
            return None
        return job

    def find(self, job_id: str, kind: str) -> GridJob | StoredJob | None:
        """The job in memory, else a finished one from the store."""
        job = self.get(job_id, kind)
        if job is not None or self.store is None:
            return job
        row = self.store.get(job_id)
        return StoredJob.of(row) if row is not None and row.kind == kind else None

    # -- cancel and delete -----------------------------------------------------------
    def cancel(self, job_id: str, wait: float = 10.0) -> bool:
        job = self.get(job_id)
        if job is None:
            return False
        job.cancel_requested.set()
        job.ended.wait(wait)
        return True

    def delete(self, job_id: str) -> bool:
        found = self.cancel(job_id)
        if found:
            with self._lock:
                self._jobs.pop(job_id, None)
        if self.store is not None:
            found = self.store.delete(job_id) or found
        return found

    # -- running ---------------------------------------------------------------------
    def _run(self, job: GridJob) -> None:
        try:
            status, reason = self._execute(job)
        except Exception as exc:
            log.exception("grid job %s failed", job.id[:8])
            status, reason = "failed", f"internal error: {exc!r}"
        with job.lock:
            job.status, job.reason = status, reason
            job.updated_at = self._clock()
            done, total = len(job.units_done), job.work.n_units
        self._keep(job)
        job.hub.close(dumps({"type": "end", "status": status, "reason": reason, "done": done,
                             "n_units": total}).decode())
        job.ended.set()

    def _keep(self, job: GridJob) -> None:
        """Write the finished job's document to the store (unless it was deleted meanwhile)."""
        if self.store is None or self.get(job.id) is None:
            return
        try:
            doc = job.document()
            doc.update(n_tasks=job.n_tasks, batch=job.batch)
            self.store.save(job.id, kind=job.kind, owner=job.owner, status=job.status,
                            created_at=job.created_at, updated_at=job.updated_at, document=doc)
        except Exception:  # the store closing under a shutdown: the job stays in memory
            log.exception("keeping grid job %s failed", job.id[:8])

    def _execute(self, job: GridJob) -> tuple[str, str | None]:
        from distributed import as_completed

        if job.cancel_requested.is_set():
            return "stopped", "cancelled before it started"
        client = self.cluster.client()
        if job.cancel_requested.is_set():
            return "stopped", "cancelled before it started"
        work = job.work
        job.batch = batch_size(work.n_units, self.cluster.n_workers(), work.max_batch)
        batches = sweep.grid_indices(work.n_units, job.batch)
        futures = []
        for k, indices in enumerate(batches):
            fn, args = work.task(indices)
            futures.append(client.submit(fn, *args, key=f"pidlab-{work.kind}-{job.id[:12]}-{k}",
                                         pure=False))
        with job.lock:
            job.status = "running"
            job.n_tasks = len(futures)
            job.updated_at = self._clock()
        done_futures: set[Any] = set()
        watcher = threading.Thread(target=self._watch_cancel, args=(job, client, futures),
                                   daemon=True)
        watcher.start()
        try:
            for fut in as_completed(futures, loop=client.loop):
                if job.cancel_requested.is_set():
                    break
                if fut.status != "finished":
                    if fut.status == "cancelled":
                        continue
                    exc = fut.exception()
                    client.cancel([f for f in futures if f not in done_futures])
                    return "failed", f"a task failed on the cluster: {exc!r}"
                try:
                    rows = fut.result()
                except CancelledError:
                    # the watcher cancels every future once Stop is asked, one that had just
                    # finished included: that is the stop, not a failure
                    if job.cancel_requested.is_set():
                        break
                    raise
                done_futures.add(fut)
                frames = [dumps({"type": "point", **row}).decode() for row in rows]
                with job.lock:
                    job.rows.extend(rows)
                    job.units_done.update(work.unit_of(r) for r in rows)
                    job.updated_at = self._clock()
                for text in frames:
                    job.hub.publish(text)
                fut.release()
        finally:
            job.collected = True
        if job.cancel_requested.is_set():
            client.cancel(futures)
            return "stopped", (f"cancelled by the user after {len(job.units_done)} of "
                               f"{work.n_units} {'points' if work.kind == 'sweep' else 'samples'}")
        return "finished", None

    @staticmethod
    def _watch_cancel(job: GridJob, client: Any, futures: list[Any]) -> None:
        """Cancel outstanding tasks as soon as asked (the collector may be waiting on one)."""
        while not job.cancel_requested.wait(0.2):
            if job.collected:
                return
        try:
            client.cancel(futures)
        except Exception:
            log.exception("cancelling the tasks of %s failed", job.id[:8])

    # -- shutdown --------------------------------------------------------------------
    def shutdown(self, timeout: float = 10.0) -> None:
        """Cancel every job, wait for them, and close the cluster."""
        with self._lock:
            self._closing = True
            jobs = list(self._jobs.values())
        for job in jobs:
            job.cancel_requested.set()
        deadline = time.monotonic() + timeout
        for job in jobs:
            job.ended.wait(max(0.0, deadline - time.monotonic()))
        self.cluster.close()


def run_blocking(spec: dict[str, Any], progress: Callable[[str], None] | None = None,
                 cluster: Cluster | None = None) -> dict[str, Any]:
    """``pidlab run`` of a ``sweep`` or ``robustness`` spec: plan, run on Dask, the document.

    Uses ``cluster`` or one from the environment (an embedded local cluster, closed at the
    end, unless ``PIDLAB_DASK_SCHEDULER`` names one).
    """
    kind = spec.get("kind")
    body = {k: v for k, v in spec.items() if k != "kind"}
    work = sweep_work(sweep.plan(body)) if kind == "sweep" else \
        robustness_work(robustness.plan(body))
    own = cluster is None
    manager = GridManager(cluster or Cluster.from_env(), max_points_per_owner=work.n_units)
    try:
        job = manager.submit(work, owner="cli")
        last = -1
        while not job.ended.wait(0.5):
            done = len(job.units_done)
            if progress is not None and done != last:
                progress(f"{kind}: {done}/{work.n_units} done")
                last = done
        doc = job.document()
        if progress is not None:
            progress(f"{job.status}: {doc['done'] if kind == 'sweep' else len(job.units_done)}/"
                     f"{work.n_units}{'' if job.reason is None else ' - ' + job.reason}")
        return doc
    finally:
        if own:
            manager.shutdown()
