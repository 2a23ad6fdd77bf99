"""Watching a session learn, measured: the page in a real Chromium, then 30 paced readers.

Starts a real ``pidlab serve`` and measures, in one run:

1. **Cold load to ready** of the page (a fresh Chromium profile per run; as
   bench/page_load.py, whose helpers this reuses).
2. **A default session at the Lab's default pace** (``lab``), on a warm server and a warm
   page: Start is clicked and the page is watched until the session's status is shown as
   ended. Printed: how many times the cost plot was redrawn with episodes on it (goal ≥ 20),
   how many distinct part-drawn states of an episode the outputs plot showed (step-level
   progress, sampled every animation frame), the time from the click on Start to the
   first step drawn (the page's ``pidlab:first-step`` mark; goal ≤ 300 ms), the longest task while streaming
   (PerformanceObserver ``longtask``; goal none over 50 ms) and the wall time of the whole
   session on screen. The baseline, same run, same page: the same session at ``instant``.
3. **30 paced readers at once**: 30 students (each its own identity) start a default session
   at the same moment and read its stream at the ``lab`` pace, while a separate process polls
   ``GET /api/health``. Printed: when the last session had finished computing (health says
   nothing running or queued) against when the last stream ended, the health p50/p99 while
   they streamed against an idle baseline (goal p99 < 250 ms), and whether every reader got
   every episode.

    python bench/page_stream.py [--runs 3] [--readers 30] [--chromium /usr/bin/chromium]

Nothing is asserted; loops are bounded.
"""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import importlib.util
import multiprocessing
import os
import statistics
import sys
import time
from pathlib import Path
from types import ModuleType
from typing import Any

import httpx
import orjson
from playwright.sync_api import sync_playwright
from websockets.asyncio.client import connect

HERE = Path(__file__).resolve().parent
LONGTASK_GOAL_MS = 50.0
FIRST_STEP_GOAL_MS = 300.0
COST_UPDATES_GOAL = 20
HEALTH_GOAL_MS = 250.0

OBSERVE = """
window.__longtasks = [];
try {
  new PerformanceObserver((list) => {
    for (const e of list.getEntries()) window.__longtasks.push([e.startTime, e.duration]);
  }).observe({ type: "longtask", buffered: true });
} catch (e) { window.__longtasks = null; }
"""


def _load(name: str) -> ModuleType:
    spec = importlib.util.spec_from_file_location(f"pidlab_bench_{name}", HERE / f"{name}.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module
    spec.loader.exec_module(module)
    return module


def watch_session(page: Any, pace: str, timeout_s: float = 120.0) -> dict[str, Any]:
    """Click Start with ``pace`` chosen; watch until the status shows the end."""
    page.get_by_label("Pace").select_option(pace)
    page.evaluate("""() => {
      performance.clearMarks('pidlab:first-step');
      window.__longtasks && (window.__longtasks.length = 0);
      window.__partial = 0;
      const el = document.querySelector('[data-plot=outputs]');
      // each animation frame: is a part-drawn episode on the outputs plot, and a new one?
      let seen = null;
      const sample = () => {
        const d = el.data || [];
        const cur = d.find(t => /^episode \\d+$/.test(t.name) && t.line && t.line.color !== '#9aa3af'
                            && t.x.length > 0 && t.x.length < 300);
        const key = cur ? `${cur.name}:${cur.x.length}` : null;
        if (key && key !== seen) window.__partial += 1;
        seen = key;
        if (!window.__sampleStop) requestAnimationFrame(sample);
      };
      window.__sampleStop = false;
      requestAnimationFrame(sample);
      document.querySelector('[data-start]').addEventListener('click',
        () => { window.__t0 = performance.now(); }, { capture: true, once: true });
    }""")
    t0 = time.perf_counter()
    page.get_by_role("button", name="Start learning").click()
    page.wait_for_function(
        "() => ['converged', 'max_episodes', 'diverged', 'stopped', 'failed']"
        ".includes(document.querySelector('[data-status]').textContent)"
        " && document.querySelector('[data-comparison] table')",
        timeout=timeout_s * 1000)
    wall = time.perf_counter() - t0
    page.wait_for_timeout(400)  # the last batched redraws
    got = page.evaluate("""() => {
      window.__sampleStop = true;
      const first = performance.getEntriesByName('pidlab:first-step')[0];
      // the page keeps the last 500 draw times: count those since Start (a length difference
      // stops counting once the list is full)
      const since = (times) => times.filter((t) => t >= window.__t0).length;
      return {
        first_step_ms: first ? first.startTime - window.__t0 : null,
        cost_updates: since(window.pidlab.drawTimes),
        traj_updates: since(window.pidlab.trajDrawTimes),
        partial_draws: window.__partial,
        longtasks: window.__longtasks && window.__longtasks.map(([t, d]) => [t - window.__t0, d]),
        episodes: document.querySelector('[data-plot=cost]').data[0].x.length,
      };
    }""")
    got["wall_s"] = wall
    return got


def page_benchmark(chromium: str, url: str, runs: int) -> None:
    page_load = _load("page_load")
    cold = [page_load.cold_load(chromium, url + "/", lambda p: None, page_load.PAGE_READY)
            for _ in range(runs)]
    with sync_playwright() as pw:
        browser = pw.chromium.launch(executable_path=chromium, args=page_load.ARGS)
        ctx = browser.new_context(viewport={"width": 1440, "height": 900})
        ctx.add_init_script(OBSERVE)
        page = ctx.new_page()
        page.goto(url + "/")
        page.wait_for_selector("html[data-ready=true]", state="attached", timeout=30_000)
        page.wait_for_selector("html[data-plotly=true]", state="attached", timeout=30_000)
        watch_session(page, "instant")  # warm the server's engine and the page's plots
        results: dict[str, list[dict[str, Any]]] = {"lab": [], "instant": []}
        for _ in range(runs):
            for pace in ("lab", "instant"):
                results[pace].append(watch_session(page, pace))
        browser.close()

    def med(pace: str, key: str) -> float:
        vals = [r[key] for r in results[pace] if r[key] is not None]
        return statistics.median(vals) if vals else float("nan")

    def longest(pace: str) -> list[float]:
        return [max((d for _, d in (r["longtasks"] or [])), default=0.0) for r in results[pace]]

    print(f"page: cold first load to ready, {runs} runs: median {statistics.median(cold):.0f} ms "
          f"(range {min(cold):.0f}–{max(cold):.0f}; goal ≤ 1000 ms)")
    for pace in ("lab", "instant"):
        lt = longest(pace)
        over = [sum(1 for _, d in (r["longtasks"] or []) if d > LONGTASK_GOAL_MS)
                for r in results[pace]]
        print(f"page: default session at pace={pace}, {runs} runs (medians): "
              f"{med(pace, 'wall_s'):.1f} s on screen, {med(pace, 'episodes'):.0f} episodes, "
              f"cost plot redrawn {med(pace, 'cost_updates'):.0f}×, outputs redrawn "
              f"{med(pace, 'traj_updates'):.0f}× ({med(pace, 'partial_draws'):.0f} with a "
              f"part-drawn episode), first step drawn {med(pace, 'first_step_ms'):.0f} ms after "
              f"Start, longest task {statistics.median(lt):.0f} ms (max {max(lt):.0f}), tasks "
              f"> 50 ms per session: {over}")
    worst = sorted((d, t) for r in results["lab"] for t, d in (r["longtasks"] or []))[-5:]
    print("page: longest tasks at pace=lab (ms, at ms after Start): "
          + ", ".join(f"{d:.0f} at {t:.0f}" for d, t in reversed(worst)))
    ratio = med("lab", "wall_s") / med("instant", "wall_s")
    lt_lab, lt_inst = statistics.median(longest("lab")), statistics.median(longest("instant"))
    print(f"page: lab / instant: wall time {ratio:.1f}×, longest task "
          f"{lt_lab / lt_inst if lt_inst else float('nan'):.2f}×")
    verdicts = [
        ("cost plot updates ≥ 20", med("lab", "cost_updates") >= COST_UPDATES_GOAL),
        ("step-level progress drawn", med("lab", "partial_draws") > 0),
        ("first step ≤ 300 ms", med("lab", "first_step_ms") <= FIRST_STEP_GOAL_MS),
        ("no long task > 50 ms", max(longest("lab")) <= LONGTASK_GOAL_MS),
        ("cold load ≤ 1000 ms", statistics.median(cold) <= 1000.0),
    ]
    print("page goals: " + "; ".join(f"{name}: {'meets' if ok else 'MISSES'}"
                                     for name, ok in verdicts))


# -- 30 paced readers -------------------------------------------------------------------
def _poll_process(base: str, interval: float, stop: Any, out: Any) -> None:
    """Poll ``/api/health`` until ``stop``; send (t, latency s, running + queued) samples."""
    samples: list[tuple[float, float, int]] = []
    with httpx.Client(base_url=base, timeout=30) as client:
        for _ in range(100_000):
            if stop.is_set():
                break
            t0 = time.perf_counter()
            with contextlib.suppress(httpx.HTTPError):
                r = client.get("/api/health")
                if r.status_code == 200:
                    doc = r.json()
                    samples.append((time.time(), time.perf_counter() - t0,
                                    int(doc["running"]) + int(doc["queued"])))
            time.sleep(interval)
    out.send(samples)
    out.close()


class Poller:
    def __init__(self, base: str, interval: float = 0.05) -> None:
        ctx = multiprocessing.get_context("spawn")
        self.stop = ctx.Event()
        self.receiver, sender = ctx.Pipe(duplex=False)
        self.proc = ctx.Process(target=_poll_process, args=(base, interval, self.stop, sender),
                                daemon=True)
        self.proc.start()
        sender.close()

    def finish(self) -> list[tuple[float, float, int]]:
        self.stop.set()
        samples: list[tuple[float, float, int]] = self.receiver.recv()
        self.proc.join(30)
        return samples


def _pct(values: list[float], q: float) -> float:
    if not values:
        return float("nan")
    ordered = sorted(values)
    return ordered[min(len(ordered) - 1, round(q * (len(ordered) - 1)))]


async def reader(base: str, ws_base: str, body: dict[str, Any], pace: str, go: asyncio.Event,
                 timeout: float) -> dict[str, Any]:
    async with httpx.AsyncClient(base_url=base, timeout=timeout) as client:
        await client.get("/api/health")  # an identity of its own (the cookie)
        cookie = "; ".join(f"{k}={v}" for k, v in client.cookies.items())
        await go.wait()
        r = await client.post("/api/sessions", json=body)
        if r.status_code != 201:
            return {"ok": False, "status": r.status_code, "episodes": 0}
        sid = r.json()["id"]
        episodes = steps = 0
        async with connect(f"{ws_base}/api/sessions/{sid}/stream?pace={pace}",
                           additional_headers={"Cookie": cookie}, open_timeout=timeout,
                           max_size=None) as ws:
            async for message in ws:
                frame = orjson.loads(message)
                if frame["type"] == "episode":
                    episodes += 1
                elif frame["type"] == "step":
                    steps += 1
                elif frame["type"] == "end":
                    return {"ok": True, "episodes": episodes, "steps": steps,
                            "n": frame["n_episodes"], "ended": time.time()}
        return {"ok": False, "episodes": episodes}


async def readers_benchmark(base: str, n: int, pace: str, timeout: float) -> None:
    ws_base = "ws" + base[len("http"):]
    body = {"plant": "catamaran"}
    idle_poller = Poller(base)
    await asyncio.sleep(3.0)
    idle = [lat for _, lat, _ in idle_poller.finish()]
    poller = Poller(base)
    await asyncio.sleep(0.5)
    go = asyncio.Event()
    tasks = [asyncio.create_task(reader(base, ws_base, body, pace, go, timeout)) for _ in range(n)]
    await asyncio.sleep(1.0)  # everyone has an identity
    t_go = time.time()
    go.set()
    results = await asyncio.wait_for(asyncio.gather(*tasks), timeout)
    samples = poller.finish()
    ok = [r for r in results if r.get("ok")]
    complete = sum(1 for r in ok if r["episodes"] == r["n"])
    last_end = max((r["ended"] for r in ok), default=float("nan")) - t_go
    busy = [t for t, _, active in samples if active > 0 and t >= t_go]
    computed = (max(busy) - t_go) if busy else 0.0
    during = [lat for t, lat, _ in samples if t_go <= t <= t_go + last_end]
    after_compute = [lat for t, lat, active in samples
                     if t_go + computed < t <= t_go + last_end and active == 0]
    computing = [lat for t, lat, _ in samples if t_go <= t <= t_go + computed]
    p99, p99_idle = _pct(during, 0.99) * 1e3, _pct(idle, 0.99) * 1e3
    print(f"readers: {n} students, each its own default session read at pace={pace}: "
          f"{len(ok)}/{n} streams ended, {complete}/{n} got every episode "
          f"(median {statistics.median([r['steps'] for r in ok]) if ok else 0:.0f} step frames)")
    print(f"readers: every session had finished computing {computed:.1f} s after the start; "
          f"the last stream ended after {last_end:.1f} s; for the "
          f"{max(0.0, last_end - computed):.1f} s between, health saw running + queued = 0 in "
          f"{len(after_compute)} polls (pacing held no compute place)")
    print(f"readers: /api/health while streaming: p50 {_pct(during, 0.5) * 1e3:.1f} ms, "
          f"p99 {p99:.1f} ms over {len(during)} polls; idle baseline p50 "
          f"{_pct(idle, 0.5) * 1e3:.1f} ms, p99 {p99_idle:.1f} ms; p99 ratio "
          f"{p99 / p99_idle if p99_idle else float('nan'):.1f}×; goal p99 < 250 ms: "
          f"{'meets' if p99 < HEALTH_GOAL_MS else 'MISSES'}")
    print(f"readers: /api/health p99 while the sessions computed {_pct(computing, 0.99) * 1e3:.1f} ms "
          f"({len(computing)} polls); after, while only pacing went on, "
          f"{_pct(after_compute, 0.99) * 1e3:.1f} ms ({len(after_compute)} polls)")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--runs", type=int, default=3)
    ap.add_argument("--readers", type=int, default=30)
    ap.add_argument("--pace", default="lab")
    ap.add_argument("--timeout", type=float, default=300.0)
    ap.add_argument("--skip-page", action="store_true")
    ap.add_argument("--skip-readers", action="store_true")
    ap.add_argument("--chromium", default=os.environ.get("PIDLAB_CHROMIUM", "/usr/bin/chromium"))
    args = ap.parse_args()
    os.environ.setdefault("PIDLAB_RATE", "100000")
    page_load = _load("page_load")
    load0 = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    print(f"{os.cpu_count()} CPUs, load average {load0:.1f} at the start")
    with page_load.serve() as url:
        if not args.skip_page:
            page_benchmark(args.chromium, url, args.runs)
        if not args.skip_readers:
            asyncio.run(readers_benchmark(url, args.readers, args.pace, args.timeout))
    load1 = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    print(f"load average {load1:.1f} at the end")


if __name__ == "__main__":
    main()
