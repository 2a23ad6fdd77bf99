"""Load benchmark: a class of 30 students starting and streaming sessions at once.

Run: ``python bench/lab_load.py [--students 30]``. Starts a real ``pidlab serve`` on a free
loopback port; each student (its own cookie, so its own identity) starts a default catamaran
session at the same moment and streams it over its own WebSocket until the ``end`` frame.
Meanwhile ``GET /api/health`` is polled and its latency recorded. Prints p50/p99 health
latency (goal: p99 < 250 ms), the wall time until every session ended, and the server
process's peak RSS (VmHWM). Loopback only; every loop is bounded; nothing is asserted.
"""

from __future__ import annotations

import argparse
import asyncio
import importlib.util
import statistics
import sys
import time
from pathlib import Path
from types import ModuleType
from typing import Any

import httpx
import orjson
from websockets.asyncio.client import connect

HERE = Path(__file__).resolve().parent
COMPRESSION: str | None = "deflate"


def _server_module() -> ModuleType:
    spec = importlib.util.spec_from_file_location("pidlab_bench_server", HERE / "server.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # dataclasses look their module up there
    spec.loader.exec_module(module)
    return module


def peak_rss_mib(pid: int) -> float:
    """VmHWM of a process, in MiB (Linux)."""
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmHWM:"):
            return int(line.split()[1]) / 1024
    return float("nan")


async def student(base: str, ws_base: str, start: asyncio.Event, timeout: float
                  ) -> dict[str, Any]:
    """One student: own identity, start a session, stream it to the end."""
    async with httpx.AsyncClient(base_url=base, timeout=timeout) as client:
        await client.get("/api/me")  # gets the identity cookie, as the page would
        await start.wait()
        t0 = time.perf_counter()
        r = await client.post("/api/sessions", json={"plant": "catamaran"})
        if r.status_code != 201:
            return {"ok": False, "status": r.status_code, "detail": r.text[:200]}
        session_id = r.json()["id"]
        cookie = "; ".join(f"{k}={v}" for k, v in client.cookies.items())
        episodes, end = 0, None
        async with connect(f"{ws_base}/api/sessions/{session_id}/stream",
                           additional_headers={"Cookie": cookie}, open_timeout=timeout,
                           max_size=None, compression=COMPRESSION) as ws:
            async for message in ws:
                frame = orjson.loads(message)
                if frame["type"] == "episode":
                    episodes += 1
                else:
                    end = frame
                    break
        return {"ok": end is not None, "episodes": episodes, "end": end,
                "seconds": time.perf_counter() - t0}


async def poll_health(base: str, stop: asyncio.Event, interval: float, latencies: list[float],
                      max_polls: int) -> None:
    async with httpx.AsyncClient(base_url=base, timeout=10) as client:
        for _ in range(max_polls):
            if stop.is_set():
                return
            t0 = time.perf_counter()
            r = await client.get("/api/health")
            if r.status_code == 200:
                latencies.append(time.perf_counter() - t0)
            await asyncio.sleep(interval)


async def run_class(base: str, ws_base: str, n: int, timeout: float
                    ) -> tuple[list[dict[str, Any]], list[float], float]:
    start, stop = asyncio.Event(), asyncio.Event()
    latencies: list[float] = []
    poller = asyncio.create_task(poll_health(base, stop, 0.02, latencies, max_polls=20_000))
    tasks = [asyncio.create_task(student(base, ws_base, start, timeout)) for _ in range(n)]
    await asyncio.sleep(0.5)  # everyone has its cookie
    t0 = time.perf_counter()
    start.set()
    results = await asyncio.wait_for(asyncio.gather(*tasks), timeout)
    wall = time.perf_counter() - t0
    stop.set()
    await poller
    return results, latencies, wall


def percentile(values: list[float], q: float) -> float:
    ordered = sorted(values)
    return ordered[min(len(ordered) - 1, int(round(q * (len(ordered) - 1))))]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--students", type=int, default=30)
    parser.add_argument("--timeout", type=float, default=300.0)
    parser.add_argument("--no-compression", action="store_true",
                        help="clients do not offer permessage-deflate (browsers do)")
    args = parser.parse_args()
    global COMPRESSION
    COMPRESSION = None if args.no_compression else "deflate"
    server_mod = _server_module()
    with server_mod.running_server() as server:
        baseline_rss = peak_rss_mib(server.proc.pid)
        results, latencies, wall = asyncio.run(
            run_class(server.url, server.ws, args.students, args.timeout))
        rss = peak_rss_mib(server.proc.pid)
    ok = [r for r in results if r["ok"]]
    print(f"students: {args.students}; sessions streamed to their end: {len(ok)}")
    if len(ok) != len(results):
        print("failures:", [r for r in results if not r["ok"]][:3])
    if ok:
        print(f"episodes per stream: {sorted({r['episodes'] for r in ok})}; end statuses: "
              f"{sorted({r['end']['status'] for r in ok})}")
        seconds = [r["seconds"] for r in ok]
        print(f"per-student time POST → end frame: median {statistics.median(seconds):.2f} s, "
              f"max {max(seconds):.2f} s")
    print(f"wall time until every session ended: {wall:.2f} s")
    if latencies:
        p50, p99 = percentile(latencies, 0.5) * 1e3, percentile(latencies, 0.99) * 1e3
        print(f"/api/health latency over {len(latencies)} polls: p50 {p50:.1f} ms, "
              f"p99 {p99:.1f} ms (goal p99 < 250 ms)")
    print(f"server peak RSS (VmHWM): {rss:.0f} MiB (after start-up: {baseline_rss:.0f} MiB)")


if __name__ == "__main__":
    main()
