"""API test fixtures: real uvicorn servers, in a thread or as a ``pidlab serve`` process."""

from __future__ import annotations

from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import httpx
import pytest

from pidlab.service.settings import Settings

from .dask_support import dask_cluster  # noqa: F401  (one session-wide Dask cluster)
from .support import LiveServer, ServerProcess, ThreadServer


@pytest.fixture
def serve(tmp_path: Path) -> Iterator[Callable[..., LiveServer]]:
    """Start in-thread servers on ``tmp_path/data``; settings may be overridden."""
    started: list[tuple[ThreadServer, LiveServer]] = []

    def start(**overrides: Any) -> LiveServer:
        values: dict[str, Any] = {"data_dir": tmp_path / "data", "rate": 1e6}
        values.update(overrides)
        ts = ThreadServer(Settings(**values))
        live = ts.start()
        started.append((ts, live))
        return live

    yield start
    for ts, live in reversed(started):
        live.close_clients()
        ts.stop()


@pytest.fixture
def server(serve: Callable[..., LiveServer]) -> LiveServer:
    """A server with the default settings (no rate limit to speak of)."""
    return serve()


@pytest.fixture
def client(server: LiveServer) -> httpx.Client:
    """One caller (one identity) of ``server``."""
    return server.client()


@pytest.fixture
def pidlab_process(tmp_path: Path) -> Iterator[Callable[..., ServerProcess]]:
    """Factory of real server processes sharing ``tmp_path/data``."""
    procs: list[ServerProcess] = []

    def make(**env: str) -> ServerProcess:
        p = ServerProcess(tmp_path / "data", tmp_path / "server.log", **env)
        procs.append(p)
        return p

    yield make
    for p in procs:
        p.ensure_dead()
