"""Build the real teaching-lab image with podman and run it as an instructor would.

No image registry is reachable from the test machines, so the image is built on a
local Debian base (``debootstrap --variant=minbase`` + ``podman import``, cached
between runs), with ``--runtime runc``, lowered ulimits, the machine's CA bundle as a
build secret, and host networking on a free loopback port.

What is checked, on the real image:

* it answers ``/api/health`` and its HEALTHCHECK passes;
* a learning session runs through the API to the end;
* the server runs as a non-root user, with a read-only root filesystem;
* the first session in a fresh container loads numba's build-time cache instead of
  compiling (``NUMBA_DEBUG_CACHE=1`` output in the container log);
* sessions survive a container restart with the same ``/data`` volume.

Without podman the test fails (CI installs it: scripts/test.sh). Timings are written
to ``artifacts/container_image.json``, the build log to
``artifacts/container_build.log``.

Environment knobs: ``PIDLAB_TEST_BASE_IMAGE`` (default the local Debian base),
``PIDLAB_TEST_IMAGE`` (tag to build), ``PIDLAB_TEST_KEEP_IMAGE=0`` to remove the
image afterwards (kept by default: podman's layer cache makes the next run fast).
"""

from __future__ import annotations

import json
import math
import os
import re
import shutil
import socket
import subprocess
import tempfile
import time
import uuid
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path

import httpx
import pytest

pytestmark = pytest.mark.container

REPO = Path(__file__).resolve().parents[2]
DOCKERFILE = REPO / "docker" / "Dockerfile"
IGNOREFILE = REPO / "docker" / "Dockerfile.dockerignore"
LOCAL_BASE = "localhost/pidlab-base:bookworm"
BASE_IMAGE = os.environ.get("PIDLAB_TEST_BASE_IMAGE", LOCAL_BASE)
IMAGE = os.environ.get("PIDLAB_TEST_IMAGE", "localhost/pidlab:test")
CA_BUNDLE = Path("/etc/ssl/certs/ca-certificates.crt")
PODMAN = ["podman", "--runtime", "runc"]
ULIMITS = ["--ulimit", "nofile=1024:1024", "--ulimit", "nproc=1024:1024"]
ARTIFACT = REPO / "artifacts" / "container_image.json"
BUILD_LOG = REPO / "artifacts" / "container_build.log"

BUILD_TIMEOUT = 1500.0  # cold build: apt python3 + pip wheels + numba warm-up
HEALTH_TIMEOUT = 90.0
SESSION_TIMEOUT = 180.0
TERMINAL = {"converged", "max_episodes", "stopped", "diverged", "failed"}

TIMINGS: dict[str, float | str] = {}


def _record(key: str, value: float | str) -> None:
    TIMINGS[key] = round(value, 2) if isinstance(value, float) else value
    ARTIFACT.parent.mkdir(parents=True, exist_ok=True)
    ARTIFACT.write_text(json.dumps(TIMINGS, indent=2) + "\n")


def _run(
    args: list[str], *, timeout: float = 120.0, check: bool = True, **kw: object
) -> subprocess.CompletedProcess[str]:
    """Run a command, capture its output, and fail the test with that output."""
    kw.setdefault("stdin", subprocess.DEVNULL)
    try:
        proc = subprocess.run(
            args,
            capture_output=True,
            text=True,
            timeout=timeout,
            **kw,  # type: ignore[arg-type]
        )
    except subprocess.TimeoutExpired as exc:
        pytest.fail(f"timed out after {timeout:.0f} s: {' '.join(args)}\n{_tail(exc.stdout)}")
    if check and proc.returncode != 0:
        pytest.fail(
            f"exit {proc.returncode}: {' '.join(args)}\n"
            f"--- stdout ---\n{_tail(proc.stdout)}\n--- stderr ---\n{_tail(proc.stderr)}"
        )
    return proc


def _tail(text: str | bytes | None, n: int = 60) -> str:
    if text is None:
        return ""
    if isinstance(text, bytes):
        text = text.decode(errors="replace")
    return "\n".join(text.splitlines()[-n:])


def _free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


# ---------------------------------------------------------------------------------
# podman, the base image, the image


@pytest.fixture(scope="module")
def podman() -> None:
    missing = [tool for tool in ("podman", "runc") if shutil.which(tool) is None]
    if missing:
        pytest.fail(
            f"{' and '.join(missing)} not installed: the container test needs podman "
            "with runc (apt-get install -y podman runc debootstrap; scripts/test.sh "
            "installs them in CI)",
            pytrace=False,
        )


def _ensure_local_base() -> None:
    if _run([*PODMAN, "image", "exists", BASE_IMAGE], check=False).returncode == 0:
        return
    if BASE_IMAGE != LOCAL_BASE:
        pytest.fail(f"PIDLAB_TEST_BASE_IMAGE={BASE_IMAGE} is not in podman's store", pytrace=False)
    if shutil.which("debootstrap") is None:
        pytest.fail(
            f"{LOCAL_BASE} is missing and debootstrap is not installed to make it "
            "(apt-get install -y debootstrap)",
            pytrace=False,
        )
    if os.geteuid() != 0:
        pytest.fail(f"making {LOCAL_BASE} with debootstrap needs root", pytrace=False)
    start = time.monotonic()
    with tempfile.TemporaryDirectory(prefix="pidlab-rootfs-") as tmp:
        rootfs = Path(tmp) / "rootfs"
        _run(["debootstrap", "--variant=minbase", "bookworm", str(rootfs)], timeout=900)
        tar = subprocess.Popen(
            ["tar", "-C", str(rootfs), "-c", "."],
            stdout=subprocess.PIPE,
            stdin=subprocess.DEVNULL,
        )
        try:
            _run([*PODMAN, "import", "-", BASE_IMAGE], stdin=tar.stdout, timeout=600)
        finally:
            assert tar.stdout is not None
            tar.stdout.close()
            tar.wait(timeout=60)
    _record("base_image_seconds", time.monotonic() - start)


@pytest.fixture(scope="module")
def image(podman: None) -> Iterator[str]:
    _ensure_local_base()
    build = [
        *PODMAN,
        "build",
        "--format",
        "docker",  # the OCI format would drop HEALTHCHECK
        *ULIMITS,
        "--build-arg",
        f"BASE_IMAGE={BASE_IMAGE}",
        "--ignorefile",
        str(IGNOREFILE),
        "-t",
        IMAGE,
        "-f",
        str(DOCKERFILE),
    ]
    if CA_BUNDLE.is_file():
        build += ["--secret", f"id=ca,src={CA_BUNDLE}"]
    BUILD_LOG.parent.mkdir(parents=True, exist_ok=True)
    start = time.monotonic()
    proc = _run([*build, str(REPO)], timeout=BUILD_TIMEOUT, cwd=REPO, check=False)
    _record("build_seconds", time.monotonic() - start)
    BUILD_LOG.write_text(proc.stdout + proc.stderr)
    if proc.returncode != 0:
        pytest.fail(
            f"podman build failed (exit {proc.returncode}), full log in {BUILD_LOG}:\n"
            f"{_tail(proc.stdout + proc.stderr)}"
        )
    cached = proc.stdout.count("Using cache")
    _record("build_steps_from_cache", str(cached))
    yield IMAGE
    if os.environ.get("PIDLAB_TEST_KEEP_IMAGE", "1") == "0":
        _run([*PODMAN, "rmi", "-f", IMAGE], check=False)


# ---------------------------------------------------------------------------------
# containers


@dataclass
class Container:
    name: str
    port: int

    def logs(self) -> str:
        proc = _run([*PODMAN, "logs", self.name], check=False)
        return proc.stdout + proc.stderr

    def exec(self, *cmd: str, check: bool = True) -> subprocess.CompletedProcess[str]:
        return _run([*PODMAN, "exec", self.name, *cmd], check=check)

    def inspect(self) -> dict:
        return json.loads(_run([*PODMAN, "inspect", self.name]).stdout)[0]

    def running(self) -> bool:
        proc = _run([*PODMAN, "inspect", "-f", "{{.State.Running}}", self.name], check=False)
        return proc.stdout.strip() == "true"

    def remove(self) -> None:
        _run([*PODMAN, "stop", "-t", "20", self.name], check=False, timeout=60)
        _run([*PODMAN, "rm", "-f", self.name], check=False, timeout=60)


@dataclass
class Lab:
    """One volume, a port, and the containers started on them (all removed at the end)."""

    image: str
    volume: str
    port: int
    tag: str
    started: list[Container] = field(default_factory=list)

    @property
    def url(self) -> str:
        return f"http://127.0.0.1:{self.port}"

    def start(self) -> tuple[Container, float]:
        """Start a container on the volume and wait until it is healthy."""
        ctr = Container(f"{self.tag}-{len(self.started) + 1}", self.port)
        self.started.append(ctr)
        start = time.monotonic()
        _run(
            [
                *PODMAN,
                "run",
                "--detach",
                "--name",
                ctr.name,
                *ULIMITS,
                "--network=host",
                "--read-only",
                "--tmpfs",
                "/tmp",
                "--volume",
                f"{self.volume}:/data",
                # host networking: keep the test server on loopback
                "--env",
                "PIDLAB_HOST=127.0.0.1",
                "--env",
                f"PIDLAB_PORT={self.port}",
                "--env",
                "NUMBA_DEBUG_CACHE=1",
                self.image,
            ]
        )
        deadline = start + HEALTH_TIMEOUT
        last = "no answer yet"
        while time.monotonic() < deadline:
            if not ctr.running():
                pytest.fail(f"container {ctr.name} exited before healthy:\n{_tail(ctr.logs())}")
            try:
                r = httpx.get(f"{self.url}/api/health", timeout=2.0)
                if r.status_code == 200 and r.json().get("status") == "ok":
                    return ctr, time.monotonic() - start
                last = f"{r.status_code} {r.text[:200]}"
            except httpx.TransportError as exc:
                last = repr(exc)
            time.sleep(0.25)
        pytest.fail(f"{ctr.name} not healthy after {HEALTH_TIMEOUT:.0f} s ({last}):\n{_tail(ctr.logs())}")


@pytest.fixture(scope="module")
def lab(image: str) -> Iterator[Lab]:
    tag = f"pidlab-test-{uuid.uuid4().hex[:8]}"
    volume = f"{tag}-data"
    _run([*PODMAN, "volume", "create", volume])
    lab = Lab(image=image, volume=volume, port=_free_port(), tag=tag)
    try:
        yield lab
    finally:
        for ctr in lab.started:
            ctr.remove()
        _run([*PODMAN, "volume", "rm", "-f", volume], check=False)


@pytest.fixture(scope="module")
def first(lab: Lab) -> Container:
    ctr, seconds = lab.start()
    _record("start_to_healthy_seconds", seconds)
    return ctr


@pytest.fixture(scope="module")
def client(lab: Lab) -> Iterator[httpx.Client]:
    # One cookie jar for the whole module: the pidlab_id cookie makes us the
    # owner of the session, before and after the restart.
    with httpx.Client(base_url=lab.url, timeout=30.0) as c:
        yield c


def _wait_finished(client: httpx.Client, sid: str) -> dict:
    deadline = time.monotonic() + SESSION_TIMEOUT
    doc: dict = {}
    while time.monotonic() < deadline:
        r = client.get(f"/api/sessions/{sid}")
        assert r.status_code == 200, r.text
        doc = r.json()
        if doc["status"] in TERMINAL:
            return doc
        time.sleep(0.2)
    pytest.fail(f"session {sid} not finished after {SESSION_TIMEOUT:.0f} s: {doc.get('status')}")


@pytest.fixture(scope="module")
def session(first: Container, client: httpx.Client) -> dict:
    """A learning session run through the API in the first, fresh container."""
    start = time.monotonic()
    r = client.post("/api/sessions", json={"plant": "catamaran", "max_episodes": 5})
    assert r.status_code == 201, r.text
    created = r.json()
    assert created["status"] in {"queued", "running", *TERMINAL}
    doc = _wait_finished(client, created["id"])
    _record("first_session_seconds", time.monotonic() - start)
    return doc


# ---------------------------------------------------------------------------------
# the checks


def _project_version() -> str:
    # the one version source (pyproject.toml reads it through hatch's dynamic version)
    text = (REPO / "backend" / "pidlab" / "__init__.py").read_text()
    m = re.search(r'^__version__\s*=\s*"([^"]+)"', text, re.M)
    assert m, "no __version__ in backend/pidlab/__init__.py"
    return m.group(1)


def test_image_metadata(image: str) -> None:
    info = json.loads(_run([*PODMAN, "image", "inspect", image]).stdout)[0]
    config = info["Config"]
    env = dict(item.split("=", 1) for item in config.get("Env", []))
    assert env["PIDLAB_HOST"] == "0.0.0.0"
    assert env["PIDLAB_PORT"] == "8000"
    assert env["PIDLAB_DATA_DIR"] == "/data"
    assert "/data" in (config.get("Volumes") or {})
    assert "8000/tcp" in (config.get("ExposedPorts") or {})
    user = config.get("User", "")
    assert user and user.split(":")[0] not in {"0", "root"}, user
    health = info.get("Healthcheck") or config.get("Healthcheck")
    assert health and "/api/health" in " ".join(health["Test"]), health


def test_health(first: Container, lab: Lab, client: httpx.Client) -> None:
    r = client.get("/api/health")
    assert r.status_code == 200
    body = r.json()
    assert body["status"] == "ok"
    assert body["version"] == _project_version()
    # The image's own HEALTHCHECK command, run by podman inside the container.
    proc = _run([*PODMAN, "healthcheck", "run", first.name], check=False)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    # The dashboard is served too.
    page = client.get("/")
    assert page.status_code == 200 and "html" in page.headers["content-type"]


def test_learning_session(session: dict) -> None:
    assert session["status"] in {"converged", "max_episodes"}, session
    episodes = session["episodes"]
    assert 1 <= len(episodes) <= 5
    assert [e["index"] for e in episodes] == sorted(e["index"] for e in episodes)
    for e in episodes:
        assert math.isfinite(e["cost"])
        assert len(e["gains"]["Kp"]) == 2 and len(e["gains"]["Kp"][0]) == 2
    assert session["comparison"] is not None
    assert set(session["comparison"]) >= {"pid", "baseline"}


def test_runs_as_non_root(first: Container) -> None:
    assert first.exec("id", "-u").stdout.strip() != "0"
    # The server process itself (pid 1 execs into it), not only `podman exec`.
    status = first.exec("cat", "/proc/1/status").stdout
    uids = re.search(r"^Uid:\s+(.*)$", status, re.M)
    assert uids, status
    assert all(u != "0" for u in uids.group(1).split()), uids.group(0)
    assert "pidlab" in first.exec("cat", "/proc/1/cmdline").stdout


def test_read_only_root_and_writable_data(first: Container, session: dict) -> None:
    assert first.inspect()["HostConfig"]["ReadonlyRootfs"] is True
    denied = first.exec("sh", "-c", "touch /opt/pidlab/probe-write", check=False)
    assert denied.returncode != 0
    files = first.exec("sh", "-c", "ls -A /data").stdout.split()
    assert [f for f in files if f != ".cache"], f"nothing stored in /data: {files}"
    assert ".cache" not in files, "the caches fell back to /data: /tmp was not writable"


def test_first_session_uses_build_time_cache(first: Container, session: dict) -> None:
    log = first.logs()
    loaded = log.count("[cache] data loaded from")
    saved = re.findall(r"\[cache\] data saved to .*", log)
    _record("numba_cache_entries_loaded", str(loaded))
    assert loaded > 0, f"numba loaded nothing from its cache:\n{_tail(log)}"
    assert not saved, "numba compiled in the container instead of using the warm cache:\n" + (
        "\n".join(saved[:10])
    )


def test_sessions_survive_restart(lab: Lab, first: Container, session: dict, client: httpx.Client) -> None:
    sid = session["id"]
    first.remove()
    second, seconds = lab.start()
    _record("restart_to_healthy_seconds", seconds)
    everyone = client.get("/api/sessions", params={"all": "1"})
    assert everyone.status_code == 200, everyone.text
    assert sid in [s["id"] for s in everyone.json()]
    mine = client.get("/api/sessions")
    assert mine.status_code == 200, mine.text
    assert sid in [s["id"] for s in mine.json()], "the session lost its owner across the restart"
    again = client.get(f"/api/sessions/{sid}")
    assert again.status_code == 200, again.text
    doc = again.json()
    assert doc["status"] == session["status"]
    assert len(doc["episodes"]) == len(session["episodes"])
    assert doc["gains"] == session["gains"]
