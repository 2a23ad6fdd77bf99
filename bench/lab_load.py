"""Load benchmark: a class streaming sessions at once while hostile clients attack the server.

Run: ``python bench/lab_load.py [--students 30] [--hostile 5] [--half-open 200]``. Starts a real
``pidlab serve`` on a free loopback port with an access code and an instructor code. Phase 1
(baseline, same run): ``GET /api/health`` polled on an idle server. Phase 2: every honest
student (its own cookie, so its own identity, all from one address as behind a lab's NAT)
enters the code, starts a default catamaran session at the same moment and streams it over
its own WebSocket until the ``end`` frame, while ``--hostile`` clients each play one attack
of issue 13, in turn:

* ``rotate``: a new identity for every request (no cookie, the class code in the header),
  each starting a heavy session (``--hostile-episodes``);
* ``replay``: ``--replay-clients`` WebSockets on a big finished session that never read;
* ``half-open``: ``--half-open`` connections that send part of a request and then nothing;
* ``guess``: wrong codes in the ``X-Access-Code`` header on ``GET /api/me``, as fast as it can;
* ``guess-instructor``: the same with the class code's cookie, guessing the instructor code.

Prints whether every honest session finished, the longest honest wait (POST → first episode
and POST → end), ``/api/health`` p50/p99 against the idle baseline (goal p99 < 250 ms), the
server's peak RSS against its idle RSS (goal < idle + 300 MB), and what each attack got.
Loopback only; every loop is bounded by ``--timeout``; hostile clients stop when the class
is done; nothing is asserted.
"""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import importlib.util
import itertools
import multiprocessing
import secrets
import statistics
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from types import ModuleType
from typing import Any

import httpx
import orjson
from websockets.asyncio.client import connect

HERE = Path(__file__).resolve().parent
COMPRESSION: str | None = "deflate"
CODE = "bench-class-code"
TEACHER = "bench-instructor-code"
ROLES = ("rotate", "replay", "half-open", "guess", "guess-instructor")


def _server_module() -> ModuleType:
    spec = importlib.util.spec_from_file_location("pidlab_bench_server", HERE / "server.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # dataclasses look their module up there
    spec.loader.exec_module(module)
    return module


def _proc_status(pid: int, key: str) -> float:
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith(key):
            return int(line.split()[1]) / 1024
    return float("nan")


def peak_rss_mib(pid: int) -> float:
    """VmHWM of a process, in MiB (Linux)."""
    return _proc_status(pid, "VmHWM:")


def rss_mib(pid: int) -> float:
    """VmRSS of a process, in MiB (Linux)."""
    return _proc_status(pid, "VmRSS:")


def _cookie_header(client: httpx.AsyncClient) -> str:
    return "; ".join(f"{k}={v}" for k, v in client.cookies.items())


async def student(base: str, ws_base: str, start: asyncio.Event, timeout: float
                  ) -> dict[str, Any]:
    """One honest student: own identity, the code, start a session, stream it to the end."""
    async with httpx.AsyncClient(base_url=base, timeout=timeout) as client:
        r = await client.post("/api/access", json={"code": CODE})  # as the page's gate does
        if r.status_code != 204:
            return {"ok": False, "status": r.status_code, "detail": r.text[:200]}
        await client.get("/api/me")
        await start.wait()
        t0 = time.perf_counter()
        r = await client.post("/api/sessions", json={"plant": "catamaran"})
        if r.status_code != 201:
            return {"ok": False, "status": r.status_code, "detail": r.text[:200]}
        session_id = r.json()["id"]
        episodes, end, first = 0, None, None
        async with connect(f"{ws_base}/api/sessions/{session_id}/stream",
                           additional_headers={"Cookie": _cookie_header(client)},
                           open_timeout=timeout, max_size=None, compression=COMPRESSION) as ws:
            async for message in ws:
                frame = orjson.loads(message)
                if frame["type"] == "episode":
                    episodes += 1
                    if first is None:
                        first = time.perf_counter() - t0
                else:
                    end = frame
                    break
        return {"ok": end is not None, "episodes": episodes, "end": end,
                "first": first if first is not None else float("nan"),
                "seconds": time.perf_counter() - t0}


def _poll_process(base: str, interval: float, max_polls: int, stop: Any, out: Any) -> None:
    """Poll ``GET /api/health`` until ``stop`` is set; send the latencies (s) to ``out``."""
    latencies: list[float] = []
    with httpx.Client(base_url=base, timeout=30) as client:
        for _ in range(max_polls):
            if stop.is_set():
                break
            t0 = time.perf_counter()
            with contextlib.suppress(httpx.HTTPError):
                r = client.get("/api/health")
                if r.status_code == 200:
                    latencies.append(time.perf_counter() - t0)
            time.sleep(interval)
    out.send(latencies)
    out.close()


async def poll_health(base: str, stop: asyncio.Event, interval: float, latencies: list[float],
                      max_polls: int) -> None:
    """``/api/health`` latencies as a separate client sees them.

    The poller is a process of its own, as a classmate's browser is another machine: polled
    from this process's event loop, the figure would include the wait for this loop, which
    the 100 students and the attackers keep busy (seen: p99 dominated by the bench itself).
    """
    ctx = multiprocessing.get_context("spawn")
    done = ctx.Event()
    receiver, sender = ctx.Pipe(duplex=False)
    proc = ctx.Process(target=_poll_process, args=(base, interval, max_polls, done, sender),
                       daemon=True)
    proc.start()
    sender.close()
    try:
        await stop.wait()
    finally:
        done.set()
        got = await asyncio.to_thread(receiver.recv)
        latencies.extend(got)
        await asyncio.to_thread(proc.join, 30)


# -- hostile clients -------------------------------------------------------------------
@dataclass
class Tally:
    """What one attack did and what the server answered."""

    role: str
    counts: dict[str, int] = field(default_factory=dict)
    peak: int = 0

    def add(self, key: str, n: int = 1) -> None:
        self.counts[key] = self.counts.get(key, 0) + n


async def rotate(base: str, stop: asyncio.Event, tally: Tally, episodes: int) -> None:
    """A new identity per request (no cookie jar), each starting a heavy session."""
    body = {"plant": "catamaran", "max_episodes": episodes, "tolerance": 1e-300,
            "patience": episodes, "eta": 1e-9,
            "jacobian": [[8.3e-5, 6.3e-5], [-2.9e-4, 3.69e-4]]}
    while not stop.is_set():
        async with httpx.AsyncClient(base_url=base, timeout=30,
                                     headers={"X-Access-Code": CODE}) as c:
            with contextlib.suppress(httpx.HTTPError):
                r = await c.post("/api/sessions", json=body)
                tally.add(str(r.status_code))
                if r.status_code == 429:
                    await asyncio.sleep(0.05)


async def replay(ws_base: str, session_id: str, stop: asyncio.Event, tally: Tally,
                 clients: int) -> None:
    """``clients`` WebSockets on a big session that never read; reconnect when dropped."""
    open_now = 0

    async def one() -> None:
        nonlocal open_now
        while not stop.is_set():
            try:
                async with connect(f"{ws_base}/api/sessions/{session_id}/stream",
                                   additional_headers={"X-Access-Code": CODE},
                                   max_size=None, max_queue=1, compression=None,
                                   open_timeout=30) as ws:
                    tally.add("connected")
                    open_now += 1
                    tally.peak = max(tally.peak, open_now)
                    try:
                        while not stop.is_set() and ws.state.name == "OPEN":
                            await asyncio.sleep(0.2)  # never recv(): the server's sends back up
                    finally:
                        open_now -= 1
                    tally.add("closed by server" if not stop.is_set() else "held to the end")
            except Exception as exc:  # refused, reset: count and retry
                tally.add(f"refused ({type(exc).__name__})")
                await asyncio.sleep(0.2)

    await asyncio.gather(*(one() for _ in range(clients)))


async def half_open(port: int, stop: asyncio.Event, tally: Tally, n: int) -> None:
    """``n`` connections that send the start of a request and then wait."""
    open_now = 0

    async def one(i: int) -> None:
        nonlocal open_now
        await asyncio.sleep(i * 0.002)
        while not stop.is_set():
            try:
                reader, writer = await asyncio.wait_for(
                    asyncio.open_connection("127.0.0.1", port), 10)
            except (OSError, asyncio.TimeoutError):
                tally.add("connect failed")
                await asyncio.sleep(0.5)
                continue
            try:
                writer.write(b"POST /api/sessions HTTP/1.1\r\nHost: 127.0.0.1\r\nX-Slow: ")
                await writer.drain()
                tally.add("opened")
                open_now += 1
                tally.peak = max(tally.peak, open_now)
                try:
                    while not stop.is_set():  # returns b"" once the server gives up on us
                        with contextlib.suppress(asyncio.TimeoutError):
                            if not await asyncio.wait_for(reader.read(1024), 0.5):
                                tally.add("closed by server")
                                break
                finally:
                    open_now -= 1
            except OSError:
                tally.add("reset")
            finally:
                writer.close()
                with contextlib.suppress(Exception):
                    await writer.wait_closed()

    await asyncio.gather(*(one(i) for i in range(n)))


async def guess(base: str, stop: asyncio.Event, tally: Tally, instructor: bool) -> None:
    """Wrong codes in the header as fast as one client can; ``instructor``: as a student."""
    async with httpx.AsyncClient(base_url=base, timeout=30) as c:
        if instructor:
            await c.post("/api/access", json={"code": CODE})
        while not stop.is_set():
            code = f"guess-{secrets.token_hex(4)}"
            with contextlib.suppress(httpx.HTTPError):
                r = await c.get("/api/me", headers={"X-Access-Code": code})
                tally.add(str(r.status_code))
                if r.status_code == 200:
                    me = r.json()
                    if me["instructor"] or (not instructor and me["authorized"]):
                        tally.add("FOUND A CODE")


async def big_session(base: str, episodes: int, timeout: float) -> str:
    """A finished session of ``episodes`` episodes, for the replay storm."""
    async with httpx.AsyncClient(base_url=base, timeout=30,
                                 headers={"X-Access-Code": CODE}) as c:
        r = await c.post("/api/sessions", json={
            "plant": "catamaran", "max_episodes": episodes, "tolerance": 1e-300,
            "patience": episodes, "eta": 1e-9,
            "jacobian": [[8.3e-5, 6.3e-5], [-2.9e-4, 3.69e-4]]})
        r.raise_for_status()
        sid = str(r.json()["id"])
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if (await c.get(f"/api/sessions/{sid}")).json()["status"] not in ("queued", "running"):
                return sid
            await asyncio.sleep(0.2)
    raise RuntimeError("the replay session did not finish")


@dataclass
class Run:
    results: list[dict[str, Any]]
    idle: list[float]
    loaded: list[float]
    wall: float
    tallies: list[Tally]
    idle_rss: float = float("nan")
    peak_rss: float = float("nan")


async def run_class(server: Any, args: argparse.Namespace) -> Run:
    base, ws_base = server.url, server.ws
    idle: list[float] = []
    calm = asyncio.Event()
    poller = asyncio.create_task(poll_health(base, calm, 0.02, idle, max_polls=150))
    await asyncio.sleep(3.0)  # baseline: health on the idle server, same run
    calm.set()
    await poller
    roles = list(itertools.islice(itertools.cycle(ROLES), args.hostile))
    replay_id = await big_session(base, args.replay_episodes, args.timeout) \
        if "replay" in roles else ""
    idle_rss = rss_mib(server.proc.pid)
    start, stop = asyncio.Event(), asyncio.Event()
    loaded: list[float] = []
    poller = asyncio.create_task(poll_health(base, stop, 0.02, loaded, max_polls=50_000))
    tasks = [asyncio.create_task(student(base, ws_base, start, args.timeout))
             for _ in range(args.students)]
    await asyncio.sleep(1.0)  # every student has entered the code
    tallies = [Tally(role) for role in roles]
    attacks = []
    for tally in tallies:
        if tally.role == "rotate":
            attacks.append(rotate(base, stop, tally, args.hostile_episodes))
        elif tally.role == "replay":
            attacks.append(replay(ws_base, replay_id, stop, tally, args.replay_clients))
        elif tally.role == "half-open":
            attacks.append(half_open(server.port, stop, tally, args.half_open))
        else:
            attacks.append(guess(base, stop, tally, tally.role == "guess-instructor"))
    hostile = [asyncio.create_task(a) for a in attacks]
    await asyncio.sleep(1.0 if hostile else 0.0)  # the attacks are under way
    t0 = time.perf_counter()
    start.set()
    done, pending = await asyncio.wait(tasks, timeout=args.timeout)
    wall = time.perf_counter() - t0
    stop.set()
    for t in pending:
        t.cancel()
    results = [t.result() if t in done and not t.exception() else
               {"ok": False, "detail": "did not finish within --timeout" if t in pending
                else repr(t.exception())} for t in tasks]
    with contextlib.suppress(asyncio.TimeoutError):
        await asyncio.wait_for(asyncio.gather(*hostile, return_exceptions=True), 30)
    await poller
    return Run(results, idle, loaded, wall, tallies, idle_rss=idle_rss,
               peak_rss=peak_rss_mib(server.proc.pid))


def percentile(values: list[float], q: float) -> float:
    ordered = sorted(values)
    return ordered[min(len(ordered) - 1, int(round(q * (len(ordered) - 1))))]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--students", type=int, default=30, help="honest students (issue: 100)")
    parser.add_argument("--hostile", type=int, default=5,
                        help=f"hostile clients, playing in turn: {', '.join(ROLES)}")
    parser.add_argument("--half-open", type=int, default=200,
                        help="half-open connections of the half-open client (issue: 1000)")
    parser.add_argument("--replay-clients", type=int, default=30)
    parser.add_argument("--replay-episodes", type=int, default=1000,
                        help="episodes of the session the replay storm reads")
    parser.add_argument("--hostile-episodes", type=int, default=1000,
                        help="episodes of each session the identity rotator starts")
    parser.add_argument("--timeout", type=float, default=300.0)
    parser.add_argument("--no-compression", action="store_true",
                        help="clients do not offer permessage-deflate (browsers do)")
    args = parser.parse_args()
    global COMPRESSION
    COMPRESSION = None if args.no_compression else "deflate"
    server_mod = _server_module()
    with server_mod.running_server(PIDLAB_ACCESS_CODE=CODE,
                                   PIDLAB_INSTRUCTOR_CODE=TEACHER) as server:
        run = asyncio.run(run_class(server, args))
    results = run.results
    ok = [r for r in results if r["ok"]]
    print(f"students: {args.students}; sessions streamed to their end: {len(ok)}"
          f"{' (every one)' if len(ok) == len(results) else ''}")
    if len(ok) != len(results):
        print("failures:", [r for r in results if not r["ok"]][:3])
    if ok:
        print(f"episodes per stream: {sorted({r['episodes'] for r in ok})}; end statuses: "
              f"{sorted({r['end']['status'] for r in ok})}")
        seconds = [r["seconds"] for r in ok]
        firsts = [r["first"] for r in ok if r["first"] == r["first"]]
        print(f"honest wait POST → end frame: median {statistics.median(seconds):.2f} s, "
              f"longest {max(seconds):.2f} s")
        if firsts:
            print(f"honest wait POST → first episode: median {statistics.median(firsts):.2f} s,"
                  f" longest {max(firsts):.2f} s")
    print(f"wall time until every honest session ended: {run.wall:.2f} s")
    if run.idle and run.loaded:
        i99 = percentile(run.idle, 0.99) * 1e3
        p50, p99 = percentile(run.loaded, 0.5) * 1e3, percentile(run.loaded, 0.99) * 1e3
        print(f"/api/health idle (baseline, {len(run.idle)} polls): p50 "
              f"{percentile(run.idle, 0.5) * 1e3:.1f} ms, p99 {i99:.1f} ms")
        print(f"/api/health under load ({len(run.loaded)} polls): p50 {p50:.1f} ms, "
              f"p99 {p99:.1f} ms = {p99 / i99:.1f}x idle (goal p99 < 250 ms)")
    print(f"server RSS: idle {run.idle_rss:.0f} MiB, peak (VmHWM) {run.peak_rss:.0f} MiB = "
          f"idle + {run.peak_rss - run.idle_rss:.0f} MiB (goal < idle + 300 MB)")
    for tally in run.tallies:
        extra = f", at most {tally.peak} open at once" if tally.peak else ""
        print(f"hostile {tally.role}: {dict(sorted(tally.counts.items()))}{extra}")


if __name__ == "__main__":
    main()
