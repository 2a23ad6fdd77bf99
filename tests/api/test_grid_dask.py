"""Sweeps on a real Dask cluster of separate processes: same rows as serial, no point lost."""

from __future__ import annotations

import gc
import json
from pathlib import Path
from typing import Any

import pytest

from pidlab.core import sweep
from pidlab.service.cluster import Cluster, batch_size
from pidlab.service.grid import GridManager, sweep_work

from .dask_support import DaskProcesses
from .support import deadline_loop

pytestmark = pytest.mark.slow
REPO = Path(__file__).resolve().parents[2]


def paper_spec(n_eta: int, n_w: int, episodes: int = 52) -> dict[str, Any]:
    base = json.loads((REPO / "examples" / "paper-learning.json").read_text())
    base.pop("kind")
    base["max_episodes"] = episodes
    return {"base": base, "axes": [{"path": "eta", "logspace": [0.2, 3.0, n_eta]},
                                   {"path": "weights.W_P.1", "logspace": [100, 50000, n_w]}]}


def serial_rows(plan: sweep.SweepPlan) -> list[dict[str, Any]]:
    return sweep.run_points(sweep.batch_specs(plan, range(plan.n_points)))


def test_killed_worker_loses_no_point(dask_cluster: DaskProcesses) -> None:
    extra = dask_cluster.workers[1]
    cluster = Cluster(dask_cluster.address)
    manager = GridManager(cluster)
    try:
        plan = sweep.plan(paper_spec(5, 6, episodes=20))
        job = manager.submit(sweep_work(plan), owner="test")
        client = cluster.client()
        victim = None
        for _ in deadline_loop(120, 0.01):
            workers = client.scheduler_info(n_workers=-1)["workers"]
            victim = next((addr for addr, w in workers.items() if w.get("name") == "w1"), None)
            processing = client.processing()
            if victim and processing.get(victim) and job.rows:
                break
            assert not job.ended.is_set(), "the sweep ended before a worker could be killed"
        else:
            raise AssertionError("the extra worker never got a task")
        done_before = len(job.units_done)
        extra.kill()
        extra.wait(30)
        assert job.ended.wait(180), "the sweep did not end"
        assert done_before < plan.n_points  # it really was killed mid-sweep
        assert job.status == "finished", job.reason
        rows = job.document()["rows"]
        assert [r["index"] for r in rows] == list(range(plan.n_points))
        assert rows == serial_rows(plan)  # bit for bit, whichever worker ran them
    finally:
        manager.shutdown()


def test_cancel_stops_outstanding_tasks(dask_cluster: DaskProcesses) -> None:
    cluster = Cluster(dask_cluster.address)
    manager = GridManager(cluster)
    try:
        plan = sweep.plan(paper_spec(10, 10))
        job = manager.submit(sweep_work(plan), owner="test")
        for _ in deadline_loop(120, 0.01):
            if job.rows:
                break
        assert manager.cancel(job.id)
        assert job.status == "stopped"
        assert 0 < len(job.rows) < plan.n_points
        client = cluster.client()
        key = job.id[:12]
        for _ in deadline_loop(30, 0.1):  # a task already running finishes; the rest never start
            queued = [k for keys in client.processing().values() for k in keys if key in str(k)]
            if not queued:
                break
        else:
            raise AssertionError(f"tasks still on the workers after cancel: {queued}")
        n_after = len(job.rows)
        assert n_after < plan.n_points
    finally:
        manager.shutdown()


def test_batches_keep_scheduling_overhead_small() -> None:
    # ~8 tasks per worker, at most 25 points (~0.25 s of work) per task
    assert batch_size(1000, 2) == 25
    assert batch_size(40, 2) == 3
    assert batch_size(1, 8) == 1
    assert sweep.grid_indices(7, 3) == [[0, 1, 2], [3, 4, 5], [6]]


def test_pidlab_run_sweep_uses_the_named_cluster(dask_cluster: DaskProcesses,
                                                 monkeypatch: pytest.MonkeyPatch) -> None:
    from pidlab.cli import run_spec

    monkeypatch.setenv("PIDLAB_DASK_SCHEDULER", dask_cluster.address)
    spec = {"kind": "sweep", **paper_spec(2, 2, episodes=5)}
    lines: list[str] = []
    doc = run_spec(spec, progress=lines.append)
    assert doc["status"] == "finished" and doc["done"] == 4
    assert doc["rows"] == serial_rows(sweep.plan(spec))
    assert lines and lines[-1].startswith("finished")


def _profiler_enabled() -> object:
    import dask

    return dask.config.get("distributed.worker.profile.enabled")


# The module's external scheduler (the dask_cluster fixture) may still hold Dask's default
# HTTP port: a second scheduler warns and moves off it, leaving its probe socket to the GC.
@pytest.mark.filterwarnings("ignore:Port 8787 is already in use:UserWarning")
@pytest.mark.filterwarnings("ignore::ResourceWarning")
@pytest.mark.filterwarnings("ignore::pytest.PytestUnraisableExceptionWarning")
def test_embedded_workers_run_without_dasks_profiler() -> None:
    # worker_env() turns off the 10 ms stack sampler the embedded cluster's dashboard-less
    # workers would otherwise pay for (bench/sweep.py measures the difference).
    cluster = Cluster(n_workers=1)
    try:
        assert list(cluster.client().run(_profiler_enabled).values()) == [False]
    finally:
        cluster.close()
        gc.collect()  # that socket's warning now, under this test's filters
