"""Helpers of the API tests: servers in a thread or a process, bounded waits."""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import httpx
import uvicorn

import pidlab
from pidlab.api.main import create_app
from pidlab.server import Server
from pidlab.service.settings import Settings

REPO = Path(__file__).resolve().parents[2]
ACTIVE = ("queued", "running")

#: A session that runs for a long time (many short episodes that never flatten out).
LONG_SESSION: dict[str, Any] = {
    "plant": "catamaran",
    "max_episodes": 1000,
    "tolerance": 1e-300,
    "patience": 1000,
    "eta": 1e-9,
    "jacobian": [[8.3e-5, 6.3e-5], [-2.9e-4, 3.69e-4]],
}


def deadline_loop(seconds: float, step: float = 0.01) -> Iterator[int]:
    """Yield until ``seconds`` have passed (a bounded wait, never an assertion on time)."""
    end = time.monotonic() + seconds
    i = 0
    while time.monotonic() < end:
        yield i
        i += 1
        time.sleep(step)


def wait_until_done(client: httpx.Client, session_id: str, seconds: float = 60.0) -> dict[str, Any]:
    """Poll ``GET /api/sessions/{id}`` until the session has ended; return its document."""
    doc: dict[str, Any] = {}
    for _ in deadline_loop(seconds, 0.02):
        doc = client.get(f"/api/sessions/{session_id}").json()
        if doc["status"] not in ACTIVE:
            return doc
    raise AssertionError(f"session still {doc.get('status')} after {seconds} s")


@dataclass
class LiveServer:
    """A pidlab app served by uvicorn on a loopback port."""

    url: str
    settings: Settings
    app: Any = None
    stopper: Any = None
    _clients: list[httpx.Client] = field(default_factory=list)

    def stop(self) -> None:
        """Shut this server down (its data dir is then free for another)."""
        self.close_clients()
        if self.stopper is not None:
            self.stopper()

    @property
    def ws(self) -> str:
        return "ws" + self.url[len("http"):]

    def client(self, **kwargs: Any) -> httpx.Client:
        """A new HTTP client: its own cookie jar, so its own identity."""
        c = httpx.Client(base_url=self.url, timeout=60.0, **kwargs)
        self._clients.append(c)
        return c

    def close_clients(self) -> None:
        for c in self._clients:
            c.close()
        self._clients.clear()


class ThreadServer:
    """uvicorn in a background thread of the test process."""

    def __init__(self, settings: Settings) -> None:
        self.settings = settings
        self.app = create_app(settings)
        config = uvicorn.Config(self.app, host="127.0.0.1", port=0, log_level="warning",
                                timeout_graceful_shutdown=10)
        self.server = Server(config)  # as pidlab serve's
        self.thread = threading.Thread(target=self.server.run, name="uvicorn", daemon=True)

    def start(self) -> LiveServer:
        self.thread.start()
        for _ in deadline_loop(30):
            if self.server.started:
                break
        else:
            raise RuntimeError("uvicorn did not start")
        port = self.server.servers[0].sockets[0].getsockname()[1]
        return LiveServer(f"http://127.0.0.1:{port}", self.settings, self.app, self.stop)

    def stop(self) -> None:
        self.server.should_exit = True
        if self.thread.is_alive():
            self.thread.join(60)


# -- real `pidlab serve` processes --------------------------------------------------
def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def pidlab_env(data_dir: Path, **extra: str) -> dict[str, str]:
    """Environment for a server subprocess that finds this checkout of pidlab."""
    backend = str(Path(pidlab.__file__).resolve().parents[1])
    path = os.environ.get("PYTHONPATH")
    env = {k: v for k, v in os.environ.items() if not k.startswith("PIDLAB_")}
    env.update({
        "PYTHONPATH": backend if not path else f"{backend}{os.pathsep}{path}",
        "PIDLAB_DATA_DIR": str(data_dir),
        "PIDLAB_RATE": "100000",
        "PYTHONUNBUFFERED": "1",
    })
    env.update(extra)
    return env


class ServerProcess:
    """``python -m pidlab serve --port N`` on a data dir, with start, stop and kill -9."""

    def __init__(self, data_dir: Path, log: Path, **env: str) -> None:
        self.data_dir = data_dir
        self.log_path = log
        self.env = pidlab_env(data_dir, **env)
        self.port = 0
        self.proc: subprocess.Popen[bytes] | None = None

    @property
    def url(self) -> str:
        return f"http://127.0.0.1:{self.port}"

    @property
    def ws(self) -> str:
        return f"ws://127.0.0.1:{self.port}"

    def start(self) -> ServerProcess:
        self.port = free_port()
        log = self.log_path.open("ab")
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "pidlab", "serve", "--port", str(self.port)],
            env=self.env, stdout=log, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL,
        )
        log.close()
        for _ in deadline_loop(60, 0.05):
            if self.proc.poll() is not None:
                raise RuntimeError(f"pidlab serve exited: {self.log_path.read_text()[-2000:]}")
            try:
                if httpx.get(f"{self.url}/api/health", timeout=1).status_code == 200:
                    return self
            except httpx.HTTPError:
                pass
        raise RuntimeError("pidlab serve did not answer /api/health")

    def terminate(self) -> int:
        """SIGTERM: a clean shutdown; returns the exit code."""
        assert self.proc is not None
        self.proc.send_signal(signal.SIGTERM)
        return self.proc.wait(60)

    def kill(self) -> None:
        """SIGKILL: the process dies mid-write, without any clean-up."""
        assert self.proc is not None
        self.proc.kill()
        self.proc.wait(60)

    def ensure_dead(self) -> None:
        if self.proc is not None and self.proc.poll() is None:
            self.proc.kill()
            self.proc.wait(60)
