"""Benchmark: a 52-episode catamaran session through a real ``pidlab serve`` vs a plain numpy loop.

Run: ``python bench/server.py [--repeats 7]``. Starts a server on a free loopback port with a
throw-away data dir, runs one session and waits for the server's background engine
warm-up to end (its CPU goes idle), then times ``POST /api/sessions {"plant": "catamaran"}`` until
a read reports it finished (median of ``--repeats``), four ways: one ``POST ?wait=30`` that
answers with the ended document (``Client.run``), then a ``GET ?wait=30`` after the POST
(``SessionHandle.result``), polling ``GET`` every 5 ms, and the session's WebSocket stream
up to its ``end`` frame. A read's clock stops when its
response has arrived: decoding the 55 kB document (about 1.4 ms of httpx's ``json()``) is the
client's work, not the server's. It times
``bench/learning.py``'s ``numpy_reference_session()`` (the same learning written as a plain
numpy loop) in the same run, and prints the ratio (goal: at least 20×). It also times the
same session run in-process by the core alone (``jobs.prepare_session`` with the gains
sampled for the stream, as the server prepares it → episodes → ``outcome()``: what the
server's worker does minus the service) and prints server / core (issue 8's goal: at most
2×). The server's sessions and the core's are timed in turn, one of each per round, so a
drift in the machine's speed shows in all of them alike. On Linux it also prints the CPU time
the server process spends per session beside the core's own, which a loaded machine
disturbs less than the wall-clock times. Nothing is asserted.
"""

from __future__ import annotations

import argparse
import importlib.util
import os
import signal
import socket
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from functools import partial
from pathlib import Path
from types import ModuleType

import httpx

REPO = Path(__file__).resolve().parents[1]


def load_learning_bench() -> ModuleType:
    """``bench/learning.py`` (not a package), for its numpy reference loop."""
    spec = importlib.util.spec_from_file_location("pidlab_bench_learning", REPO / "bench" / "learning.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


@dataclass
class Server:
    """A running ``pidlab serve`` process."""

    proc: subprocess.Popen[bytes]
    port: int

    @property
    def url(self) -> str:
        return f"http://127.0.0.1:{self.port}"

    @property
    def ws(self) -> str:
        return f"ws://127.0.0.1:{self.port}"


@contextmanager
def running_server(**env: str) -> Iterator[Server]:
    """Start ``python -m pidlab serve`` on loopback with a temporary data dir; stop it after."""
    with tempfile.TemporaryDirectory(prefix="pidlab-bench-") as data:
        port = free_port()
        path = os.environ.get("PYTHONPATH")
        backend = str(REPO / "backend")
        full_env = {
            **{k: v for k, v in os.environ.items() if not k.startswith("PIDLAB_")},
            "PYTHONPATH": backend if not path else f"{backend}{os.pathsep}{path}",
            "PIDLAB_DATA_DIR": data,
            **env,
        }
        proc = subprocess.Popen(
            [sys.executable, "-m", "pidlab", "serve", "--port", str(port), "--log-level", "warning"],
            env=full_env, stdin=subprocess.DEVNULL,
        )
        server = Server(proc, port)
        try:
            deadline = time.monotonic() + 60
            while time.monotonic() < deadline:
                if proc.poll() is not None:
                    raise RuntimeError("pidlab serve exited during start-up")
                try:
                    if httpx.get(f"{server.url}/api/health", timeout=1).status_code == 200:
                        break
                except httpx.HTTPError:
                    time.sleep(0.05)
            else:
                raise RuntimeError("pidlab serve did not answer within 60 s")
            yield server
        finally:
            proc.send_signal(signal.SIGTERM)
            try:
                proc.wait(30)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()


def wait_idle(pid: int, timeout: float = 60.0, window: float = 0.5) -> None:
    """Wait until process ``pid`` uses under 5 % of a core over ``window`` seconds.

    A server loads (or compiles) the engine for every plant in a background thread after
    it answers; sessions timed while that runs share the machine with it.
    """
    deadline = time.monotonic() + timeout
    last = process_cpu(pid)
    while last is not None and time.monotonic() < deadline:
        time.sleep(window)
        now = process_cpu(pid)
        if now is None or now - last < 0.05 * window:
            return
        last = now


def time_session(client: httpx.Client, body: dict[str, object]) -> float:
    """Seconds from POST until GET reports the session ended."""
    start = time.perf_counter()
    session_id = client.post("/api/sessions", json=body).json()["id"]
    deadline = start + 120
    while time.perf_counter() < deadline:
        response = client.get(f"/api/sessions/{session_id}")
        arrived = time.perf_counter()  # the client's own JSON decoding is not the server's
        if response.json()["status"] not in ("queued", "running"):
            return arrived - start
        time.sleep(0.005)
    raise RuntimeError("session did not finish within 120 s")


def time_session_waiting(client: httpx.Client, body: dict[str, object]) -> float:
    """Seconds from POST until a read that waits for the end (``GET …?wait=30``, as
    :meth:`pidlab.client.SessionHandle.result` reads) reports the session ended."""
    start = time.perf_counter()
    session_id = client.post("/api/sessions", json=body).json()["id"]
    deadline = start + 120
    while time.perf_counter() < deadline:
        response = client.get(f"/api/sessions/{session_id}", params={"wait": 30})
        arrived = time.perf_counter()
        if response.json()["status"] not in ("queued", "running"):
            return arrived - start
    raise RuntimeError("session did not finish within 120 s")


def time_session_started_waiting(client: httpx.Client, body: dict[str, object]) -> float:
    """Seconds from a POST that waits for the end (``POST …?wait=30``) to its answer."""
    start = time.perf_counter()
    response = client.post("/api/sessions", json=body, params={"wait": 30})
    arrived = time.perf_counter()
    if response.json()["status"] in ("queued", "running"):
        raise RuntimeError("session did not finish within its wait")
    return arrived - start


def time_session_stream(client: httpx.Client, ws_base: str, body: dict[str, object]) -> float:
    """Seconds from POST until the session's stream delivers its ``end`` frame (no polling)."""
    from websockets.sync.client import connect

    start = time.perf_counter()
    session_id = client.post("/api/sessions", json=body).json()["id"]
    with connect(f"{ws_base}/api/sessions/{session_id}/stream", open_timeout=60) as ws:
        for message in ws:
            if '"type":"end"' in str(message):
                return time.perf_counter() - start
    raise RuntimeError("the stream closed without an end frame")


def process_cpu(pid: int) -> float | None:
    """CPU seconds (user + system) process ``pid`` has used so far; ``None`` off Linux."""
    try:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    except OSError:
        return None
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def time_core_session(body: dict[str, object]) -> float:
    """Seconds the core alone takes for the session, in this process (no server)."""
    if str(REPO / "backend") not in sys.path:
        sys.path.insert(0, str(REPO / "backend"))
    from pidlab.core import jobs

    start = time.perf_counter()
    run = jobs.prepare_session(dict(body), sample_gains=True)  # as the server prepares it
    for _ in run:
        pass
    run.outcome()
    run.best_trajectory()
    return time.perf_counter() - start


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=7)
    parser.add_argument("--max-episodes", type=int, default=None,
                        help="a longer (or shorter) session than the default 52 episodes, to "
                             "tell the service's cost per session from its cost per episode")
    args = parser.parse_args()
    body: dict[str, object] = {"plant": "catamaran"}
    if args.max_episodes is not None:
        body["max_episodes"] = args.max_episodes
    learning = load_learning_bench()
    with running_server(PIDLAB_RATE="1000") as server, httpx.Client(base_url=server.url) as client:
        ways: dict[str, Callable[[], float]] = {
            "one POST that waits (Client.run)": partial(time_session_started_waiting, client, body),
            "POST, then a GET that waits": partial(time_session_waiting, client, body),
            "POST, then a GET every 5 ms": partial(time_session, client, body),
            "POST, then the stream's end frame": partial(time_session_stream, client, server.ws,
                                                         body),
        }
        times: dict[str, list[float]] = {way: [] for way in ways}
        cpu: dict[str, float | None] = dict.fromkeys(ways, 0.0)
        core_times: list[float] = []
        own_cpu = 0.0
        warm = time_session(client, body)  # first one: kernel load, probe, caches
        time_core_session(body)  # warm-up: kernel load in this process
        wait_idle(server.proc.pid)  # the server's engine warm-up for the other plants
        # interleaved, one of each per round: this machine's speed drifts (a session's core
        # time doubles for minutes at a stretch), so each ratio compares the same stretches
        for _ in range(args.repeats):
            for way, timed in ways.items():
                before = process_cpu(server.proc.pid)
                times[way].append(timed())
                after = process_cpu(server.proc.pid)
                used = cpu[way]
                if used is None or before is None or after is None:
                    cpu[way] = None  # not Linux
                else:
                    cpu[way] = used + after - before
            own_start = time.process_time()
            core_times.append(time_core_session(body))
            own_cpu += time.process_time() - own_start
    own_cpu /= args.repeats
    t_core = statistics.median(core_times)
    print(f"first session through the server (warm-up): {warm * 1e3:8.1f} ms")
    print(f"core alone, in-process (median of {args.repeats}):   {t_core * 1e3:8.1f} ms, "
          f"CPU {own_cpu * 1e3:.1f} ms")
    print(f"server session, POST → finished (median of {args.repeats}), server / core "
          "(goal <= 2x), and the server process's CPU per session:")
    for way, values in times.items():
        t = statistics.median(values)
        used = cpu[way]
        cpu_text = "" if used is None else f"   CPU {used / args.repeats * 1e3:5.1f} ms"
        print(f"  {way:36s} {t * 1e3:7.1f} ms  {t / t_core:5.2f}x{cpu_text}")
    if args.max_episodes is None:  # the numpy loop is the default 52-episode session
        numpy_times = []
        for _ in range(max(3, args.repeats // 2)):
            start = time.perf_counter()
            learning.numpy_reference_session()
            numpy_times.append(time.perf_counter() - start)
        t_numpy = statistics.median(numpy_times)
        t_server = statistics.median(times["POST, then a GET every 5 ms"])
        print(f"plain numpy loop, 52 episodes (median of {len(numpy_times)}): "
              f"{t_numpy * 1e3:8.1f} ms")
        print(f"ratio numpy / server (polled): {t_numpy / t_server:.1f}x (goal >= 20x)")


if __name__ == "__main__":
    main()
