"""Browser-test fixtures: a real ``pidlab serve`` on a free port and Debian's Chromium via Playwright."""

from __future__ import annotations

import contextlib
import os
import socket
import subprocess
import sys
import time
import urllib.error
import urllib.request
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from urllib.parse import urlsplit

import pytest

playwright_sync = pytest.importorskip("playwright.sync_api")

ROOT = Path(__file__).resolve().parents[2]
ARTIFACTS = ROOT / "artifacts"
CHROMIUM = os.environ.get("PIDLAB_CHROMIUM", "/usr/bin/chromium")
CHROMIUM_ARGS = [
    "--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
    "--disable-background-networking", "--disable-component-update", "--disable-sync",
]
LOCAL_HOSTS = {"127.0.0.1", "localhost"}
STARTUP_TIMEOUT_S = 90.0  # the first start may compile the numba engine


def _free_port() -> int:
    with contextlib.closing(socket.socket(socket.AF_INET, socket.SOCK_STREAM)) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


@dataclass
class Server:
    """A running ``pidlab serve`` process and its base URL."""

    url: str
    proc: subprocess.Popen[bytes]
    log: Path


def _start_server(data_dir: Path, extra_env: dict[str, str] | None = None) -> Server:
    port = _free_port()
    env = dict(os.environ)
    env["PIDLAB_DATA_DIR"] = str(data_dir)
    # Generous limits: a test clicks fast, and several tests share one identity-free server.
    env.setdefault("PIDLAB_RATE", "200")
    env.setdefault("PIDLAB_MAX_PER_USER", "10")
    # Works from a checkout without installing: the package lives in backend/.
    env["PYTHONPATH"] = os.pathsep.join(filter(None, [str(ROOT / "backend"), env.get("PYTHONPATH")]))
    env.update(extra_env or {})
    log = data_dir / "server.log"
    with log.open("wb") as out:  # the child keeps its own copy of the descriptor
        proc = subprocess.Popen(
            [sys.executable, "-m", "pidlab", "serve", "--port", str(port)],
            cwd=data_dir, env=env, stdout=out, stderr=subprocess.STDOUT,
        )
    url = f"http://127.0.0.1:{port}"
    deadline = time.monotonic() + STARTUP_TIMEOUT_S
    while True:
        if proc.poll() is not None:
            raise RuntimeError(f"pidlab serve exited with {proc.returncode}:\n{log.read_text()[-3000:]}")
        try:
            with urllib.request.urlopen(f"{url}/api/health", timeout=2) as res:
                if res.status == 200:
                    break
        except (urllib.error.URLError, ConnectionError, TimeoutError):
            pass
        if time.monotonic() > deadline:
            proc.kill()
            raise RuntimeError(f"pidlab serve did not answer /api/health:\n{log.read_text()[-3000:]}")
        time.sleep(0.1)
    return Server(url=url, proc=proc, log=log)


def _stop_server(server: Server) -> None:
    server.proc.terminate()
    try:
        server.proc.wait(timeout=10)
    except subprocess.TimeoutExpired:
        server.proc.kill()
        server.proc.wait(timeout=5)


@pytest.fixture(scope="session")
def server(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Server]:
    """One open server (no access code) for most tests."""
    srv = _start_server(tmp_path_factory.mktemp("pidlab-data"))
    yield srv
    _stop_server(srv)


@pytest.fixture(scope="session")
def start_server(tmp_path_factory: pytest.TempPathFactory) -> Iterator[object]:
    """Start extra servers (e.g. with an access code); all are stopped at the end."""
    started: list[Server] = []

    def start(extra_env: dict[str, str]) -> Server:
        srv = _start_server(tmp_path_factory.mktemp("pidlab-data"), extra_env)
        started.append(srv)
        return srv

    yield start
    for srv in started:
        _stop_server(srv)


@pytest.fixture(scope="session")
def browser() -> Iterator[object]:
    if not Path(CHROMIUM).exists():
        pytest.fail(f"no Chromium at {CHROMIUM}: scripts/test.sh installs it "
                    "(apt-get install chromium); browser tests are not optional")
    with playwright_sync.sync_playwright() as pw:
        b = pw.chromium.launch(executable_path=CHROMIUM, args=CHROMIUM_ARGS)
        yield b
        b.close()


@dataclass
class Recorder:
    """Everything a page did that a test may want to assert on."""

    console_errors: list[str] = field(default_factory=list)
    page_errors: list[str] = field(default_factory=list)
    request_urls: list[str] = field(default_factory=list)
    ws_frames: list[str] = field(default_factory=list)

    def foreign_requests(self) -> list[str]:
        out = []
        for url in self.request_urls:
            parts = urlsplit(url)
            if parts.scheme in ("data", "blob", "about"):
                continue
            if parts.hostname not in LOCAL_HOSTS:
                out.append(url)
        return out


def new_page(browser: object, base_url: str, *, width: int = 1440, height: int = 900,
             color_scheme: str = "light") -> tuple[object, object, Recorder]:
    """A fresh context (its own cookies = its own identity) and page with recorders attached."""
    ctx = browser.new_context(  # type: ignore[attr-defined]
        viewport={"width": width, "height": height}, color_scheme=color_scheme,
        base_url=base_url, accept_downloads=True,
    )
    ctx.set_default_timeout(15_000)
    page = ctx.new_page()
    rec = Recorder()
    page.on("console", lambda m: rec.console_errors.append(m.text) if m.type == "error" else None)
    page.on("pageerror", lambda e: rec.page_errors.append(str(e)))
    page.on("request", lambda r: rec.request_urls.append(r.url))

    def on_ws(ws: object) -> None:
        rec.request_urls.append(ws.url)  # type: ignore[attr-defined]
        ws.on("framereceived", lambda payload: rec.ws_frames.append(  # type: ignore[attr-defined]
            payload if isinstance(payload, str) else payload.decode()))

    page.on("websocket", on_ws)
    return ctx, page, rec


@pytest.fixture
def lab(browser: object, server: Server) -> Iterator[tuple[object, Recorder]]:
    """The dashboard loaded at 1440×900 in a fresh identity, ready to use."""
    ctx, page, rec = new_page(browser, server.url)
    open_lab(page, rec)
    yield page, rec
    ctx.close()


def wait_ready(page: object, timeout_ms: float = 20_000) -> None:
    """Wait until the page has loaded the plants and filled its forms, and Plotly (async) is in."""
    page.wait_for_selector("html[data-ready=true]", state="attached", timeout=timeout_ms)  # type: ignore[attr-defined]
    page.wait_for_selector("html[data-plotly=true]", state="attached", timeout=timeout_ms)  # type: ignore[attr-defined]


def open_lab(page: object, rec: Recorder, timeout_ms: float = 20_000) -> None:
    """Load the page and wait until its forms are filled; say why when they are not."""
    page.goto("/")  # type: ignore[attr-defined]
    try:
        wait_ready(page, timeout_ms)
    except playwright_sync.Error as exc:
        state = page.evaluate(  # type: ignore[attr-defined]
            "() => ({ready: document.readyState, plotly: !!window.Plotly, app: !!window.pidlab,"
            " banner: document.querySelector('[data-banner]')?.textContent})")
        raise AssertionError(
            f"page not ready: {state}; console errors {rec.console_errors}; "
            f"page errors {rec.page_errors}; requests {rec.request_urls[-8:]}") from exc


@pytest.fixture(scope="session")
def artifacts() -> Path:
    ARTIFACTS.mkdir(exist_ok=True)
    return ARTIFACTS
