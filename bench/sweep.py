"""Benchmark: a 1,000-point η × W_P sweep of the paper session, serial and on Dask.

Run: ``python bench/sweep.py [--eta 25 --wp 40]`` (the default grid is 25 × 40 = 1,000
points of examples/paper-learning.json: 52 episodes of paper-wave each, unless a point
diverges sooner). In one run it measures

1. a serial loop over the points in this process (``pidlab.core.sweep.run_points``) — the
   baseline;
2. the Dask path (``pidlab.service.grid``) on an embedded ``LocalCluster`` of 1 worker process,
   then of 2;
3. the same path on a ``dask scheduler`` and two ``dask worker`` processes started as
   separate programs (as on a real cluster, over TCP on 127.0.0.1).

Each Dask figure is from ``submit`` to the last row back, on a cluster already started and
warmed (start-up is printed separately: it is paid once per server, not per sweep). It
prints points per second, the speed-up over the serial loop and the parallel efficiency
(speed-up / workers), the CPU seconds the workers spent on the sweep (their idle CPU, measured
for a few seconds after it, taken out; against the serial loop's: on a machine shared with
other work, wall-clock efficiency measures the neighbours, CPU time pidlab's overhead), and
checks that every path returned the same rows. Goals on this
2-core machine: efficiency ≥ 80 % on 2 workers and the whole sweep < 10 s.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

REPO = Path(__file__).resolve().parents[1]
IDLE_PROBE_S = 5.0
sys.path.insert(0, str(REPO / "backend"))

from pidlab.core import jobs, sweep  # noqa: E402
from pidlab.service.cluster import Cluster, _warm, worker_env  # noqa: E402
from pidlab.service.grid import GridManager, sweep_work  # noqa: E402


def spec(n_eta: int, n_wp: int) -> dict[str, Any]:
    base = json.loads((REPO / "examples" / "paper-learning.json").read_text())
    base.pop("kind")
    return {"base": base, "axes": [{"path": "eta", "logspace": [0.1, 3.0, n_eta]},
                                   {"path": "weights.W_P.1", "logspace": [100.0, 50000.0, n_wp]}]}


def _cpu_seconds() -> float:
    """CPU time (user + system) of the calling process so far."""
    import resource

    usage = resource.getrusage(resource.RUSAGE_SELF)
    return usage.ru_utime + usage.ru_stime


def serial(plan: sweep.SweepPlan) -> tuple[float, float, list[dict[str, Any]]]:
    t0, c0 = time.perf_counter(), _cpu_seconds()
    rows = sweep.run_points(sweep.batch_specs(plan, range(plan.n_points)))
    return time.perf_counter() - t0, _cpu_seconds() - c0, rows


def on_dask(cluster: Cluster, plan: sweep.SweepPlan
            ) -> tuple[float, float, list[dict[str, Any]], int]:
    """Wall time, CPU seconds the workers spent, rows, tasks."""
    manager = GridManager(cluster, max_points_per_owner=plan.n_points)
    client = cluster.client()
    before = client.run(_cpu_seconds)
    t0 = time.perf_counter()
    job = manager.submit(sweep_work(plan), owner="bench")
    job.ended.wait()
    elapsed = time.perf_counter() - t0
    after = client.run(_cpu_seconds)
    assert job.status == "finished", job.reason
    cpu = sum(after[w] - before.get(w, 0.0) for w in after)
    # What the workers burn doing nothing (heartbeats, the event loop) over the same time:
    # not scheduling cost, and it grows with the wall clock a loaded machine stretches.
    time.sleep(IDLE_PROBE_S)
    idle = client.run(_cpu_seconds)
    idle_rate = sum(idle[w] - after[w] for w in idle) / IDLE_PROBE_S
    print(f"    (idle worker CPU {1e3 * idle_rate:.0f} ms/s: ≈ {idle_rate * elapsed:.2f} s of the "
          f"{cpu:.2f} s during the sweep)")
    return elapsed, cpu - idle_rate * elapsed, job.document()["rows"], job.n_tasks


def start_processes(n_workers: int, log_dir: Path) -> tuple[str, list[subprocess.Popen[bytes]]]:
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    env = {**os.environ, **worker_env()}
    log = (log_dir / "bench-dask.log").open("ab")
    procs = [subprocess.Popen([sys.executable, "-m", "dask", "scheduler", "--host", "127.0.0.1",
                               "--port", str(port), "--no-dashboard", "--no-show"],
                              env=env, stdout=log, stderr=subprocess.STDOUT)]
    address = f"tcp://127.0.0.1:{port}"
    time.sleep(1.0)
    for k in range(n_workers):
        procs.append(subprocess.Popen([sys.executable, "-m", "dask", "worker", address, "--nthreads",
                                       "1", "--no-nanny", "--no-dashboard", "--host", "127.0.0.1",
                                       "--name", f"bench-{k}"],
                                      env=env, stdout=log, stderr=subprocess.STDOUT))
    return address, procs


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--eta", type=int, default=25, help="η values (default 25)")
    parser.add_argument("--wp", type=int, default=40, help="W_P[1] values (default 40)")
    parser.add_argument("--log-dir", default="/tmp", help="where the scheduler/worker log goes")
    args = parser.parse_args()
    plan = sweep.plan(spec(args.eta, args.wp))
    n = plan.n_points
    print(f"sweep: {args.eta} η × {args.wp} W_P[1] = {n} points of the paper session "
          f"(machine: {os.cpu_count()} cores; load average {os.getloadavg()[0]:.1f})")
    jobs.warmup()
    t_serial, cpu_serial, reference = serial(plan)
    results: list[tuple[str, int, float, int]] = []
    cpus: dict[str, float] = {}

    def report(name: str, workers: int, elapsed: float, cpu: float, tasks: int) -> None:
        cpus[name] = cpu
        speedup = t_serial / elapsed
        print(f"  {name:<34} {elapsed:7.2f} s  {n / elapsed:7.1f} points/s  speed-up {speedup:4.2f}×"
              f"  efficiency {100 * speedup / workers:5.1f} %  worker CPU {cpu:6.2f} s "
              f"({100 * cpu_serial / cpu:5.1f} % of it is the serial work; {tasks} tasks)")
        results.append((name, workers, elapsed, tasks))

    print(f"  {'serial core loop (baseline)':<34} {t_serial:7.2f} s  {n / t_serial:7.1f} points/s"
          f"  CPU {cpu_serial:6.2f} s")
    for workers in (1, 2):
        cluster = Cluster(n_workers=workers)
        t0 = time.perf_counter()
        cluster.client()
        startup = time.perf_counter() - t0
        elapsed, cpu, rows, tasks = on_dask(cluster, plan)
        assert rows == reference, "the Dask rows differ from the serial ones"
        print(f"  (LocalCluster of {workers}: started and warmed in {startup:.1f} s)")
        report(f"LocalCluster, {workers} worker process{'es' if workers > 1 else ''}", workers,
               elapsed, cpu, tasks)
        cluster.close()
    address, procs = start_processes(2, Path(args.log_dir))
    try:
        cluster = Cluster(address)
        client = cluster.client()
        t0 = time.perf_counter()
        client.wait_for_workers(2, timeout=300)
        client.run(_warm)
        print(f"  (dask scheduler + 2 dask worker processes: up and warmed in "
              f"{time.perf_counter() - t0:.1f} s)")
        elapsed, cpu, rows, tasks = on_dask(cluster, plan)
        assert rows == reference, "the cluster's rows differ from the serial ones"
        report("dask-scheduler + 2 dask-worker", 2, elapsed, cpu, tasks)
        cluster.close()
    finally:
        for p in reversed(procs):
            p.kill()
            p.wait(30)
    one_name, one = next((name, e) for name, w, e, _ in results if w == 1)
    overhead = (one - t_serial) / t_serial
    print(f"Dask overhead on 1 worker vs the serial loop: {100 * overhead:+.1f} % wall clock, "
          f"{100 * (cpus[one_name] - cpu_serial) / cpus[one_name]:+.1f} % of the worker's CPU "
          "time beyond the serial loop's (goal < 10 %; on a loaded machine the wall clock "
          "measures the neighbours, the CPU time pidlab's scheduling)")
    two = [e for name, w, e, _ in results if w == 2]
    print(f"2 workers: efficiency {100 * t_serial / (2 * min(two)):.0f} % (goal ≥ 80 %), "
          f"whole sweep {min(two):.2f} s (goal < 10 s); rows identical on every path")
    print(f"serial CPU per point {1e3 * cpu_serial / n:.1f} ms: {n} points on 2 idle cores would "
          f"take {cpu_serial / 2:.1f} s; load average at the end {os.getloadavg()[0]:.1f}")


if __name__ == "__main__":
    main()
