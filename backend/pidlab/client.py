"""A Python client of a pidlab server, for scripts and notebooks (httpx; sync and async).

    from pidlab.client import Client

    with Client("http://127.0.0.1:8000", access_code="...") as lab:
        probe = lab.probe({"plant": "catamaran"})
        first = lab.run({"plant": "catamaran"})   # a session run to its end: its document
        run = lab.session({"plant": "catamaran", "jacobian": probe["jacobian"]})
        for frame in run.stream():          # EpisodeFrame ... then one EndFrame
            print(frame.index, frame.cost) if isinstance(frame, EpisodeFrame) else None
        doc = run.result()                  # the session document
        table = lab.sweep({"base": {...}, "axes": [{"path": "eta", "values": [0.5, 1, 2]}]})

``sweep()`` and ``robustness()`` return a tidy table: a pandas ``DataFrame`` when pandas
is installed, else a list of dicts (one per row). A refused request raises
:class:`PidlabClientError`; for a 422 its ``locations`` are the ``loc`` paths of the
fields at fault, e.g. ``[("body", "axes", 1, "path")]``.
"""

from __future__ import annotations

import asyncio
import json
import time
from collections.abc import AsyncIterator, Iterator
from dataclasses import dataclass, field
from typing import Any

import httpx

from pidlab.contract.limits import MAX_READ_WAIT

ACCESS_HEADER = "X-Access-Code"
ACTIVE = ("queued", "running")

__all__ = ["AsyncClient", "Client", "EndFrame", "EpisodeFrame", "PidlabClientError",
           "PointFrame", "tidy"]


class PidlabClientError(Exception):
    """The server refused a request: ``status``, its ``detail`` and the fields at fault."""

    def __init__(self, status: int, detail: Any) -> None:
        self.status = status
        self.detail = detail
        self.locations: list[tuple[str | int, ...]] = []
        if isinstance(detail, list):
            self.locations = [tuple(d.get("loc", ())) for d in detail if isinstance(d, dict)]
            text = "; ".join(str(d.get("msg", d)) if isinstance(d, dict) else str(d) for d in detail)
        else:
            text = str(detail)
        super().__init__(f"{status}: {text}")


# -- frames --------------------------------------------------------------------------
@dataclass(frozen=True)
class EpisodeFrame:
    """One finished episode of a session (its trajectory decimated for display)."""

    index: int
    cost: float
    gains: dict[str, list[list[float]]]
    t: list[float] = field(repr=False)
    y: list[list[float]] = field(repr=False)
    u: list[list[float]] = field(repr=False)


@dataclass(frozen=True)
class PointFrame:
    """One finished sweep point or robustness run: the row, as in the result's ``rows``."""

    row: dict[str, Any]


@dataclass(frozen=True)
class EndFrame:
    """The last frame of a stream."""

    status: str
    reason: str | None
    extra: dict[str, Any] = field(default_factory=dict)


Frame = EpisodeFrame | PointFrame | EndFrame


def parse_frame(text: str | bytes) -> Frame:
    data = json.loads(text)
    kind = data.pop("type", None)
    if kind == "episode":
        return EpisodeFrame(int(data["index"]), float(data["cost"]), data["gains"], data.get("t", []),
                            data.get("y", []), data.get("u", []))
    if kind == "point":
        return PointFrame(data)
    if kind == "end":
        status, reason = data.pop("status"), data.pop("reason", None)
        return EndFrame(status, reason, data)
    raise ValueError(f"unknown frame type {kind!r}")


# -- tidy tables ---------------------------------------------------------------------
def _sweep_records(doc: dict[str, Any]) -> list[dict[str, Any]]:
    paths = [a["path"] for a in doc["axes"]]
    outputs, inputs = doc.get("outputs", []), doc.get("inputs", [])
    out = []
    for r in doc["rows"]:
        rec: dict[str, Any] = {"index": r["index"], **dict(zip(paths, r["coords"], strict=True))}
        for k in ("status", "episodes", "best_episode", "best_cost", "diverged_at", "stable",
                  "spectral_radius", "eta_max"):
            rec[k] = r.get(k)
        for name, v in zip(outputs, r.get("iae") or [None] * len(outputs), strict=True):
            rec[f"iae[{name}]"] = v
        for name, v in zip(inputs, r.get("max_abs_u") or [None] * len(inputs), strict=True):
            rec[f"max_abs_u[{name}]"] = v
        for g, mat in (r.get("gains") or {}).items():
            for i, row in enumerate(mat):
                for j, v in enumerate(row):
                    rec[f"{g}[{i}][{j}]"] = v
        out.append(rec)
    return out


def _robustness_records(doc: dict[str, Any]) -> list[dict[str, Any]]:
    outputs, inputs = doc["outputs"], doc["inputs"]
    out = []
    for r in doc["rows"]:
        rec = {k: r.get(k) for k in ("controller", "scenario", "sample", "status", "stable",
                                     "spectral_radius", "disk_margin_input",
                                     "disk_margin_output")}
        for name, v in zip(outputs, r.get("iae") or [None] * len(outputs), strict=True):
            rec[f"iae[{name}]"] = v
        for name, v in zip(inputs, r.get("max_abs_u") or [None] * len(inputs), strict=True):
            rec[f"max_abs_u[{name}]"] = v
        if "delay" in r:
            rec["delay"] = r["delay"]
        for name, v in sorted((r.get("params") or {}).items()):
            rec[f"params[{name}]"] = v
        out.append(rec)
    return out


def tidy(doc: dict[str, Any]) -> Any:
    """A sweep or robustness document's rows as a table: a DataFrame if pandas is installed."""
    records = _sweep_records(doc) if doc.get("kind") == "sweep" else _robustness_records(doc)
    try:
        import pandas as pd
    except ImportError:
        return records
    return pd.DataFrame.from_records(records)


def _check(response: httpx.Response) -> Any:
    if response.status_code >= 400:
        try:
            detail = response.json().get("detail")
        except ValueError:
            detail = response.text
        raise PidlabClientError(response.status_code, detail)
    if response.status_code == 204 or not response.content:
        return None
    return response.json()


def _ws_url(base: str, path: str) -> str:
    return "ws" + base.rstrip("/")[len("http"):] + path


def _wait(path: str, left: float, timeout: float) -> dict[str, float]:
    """The query of a read in :meth:`result` with ``left`` seconds to go: a session's read
    waits on the server for its end (``?wait=``, well inside the client's own ``timeout``);
    a sweep's or a robustness study's is polled."""
    if not path.startswith("/api/sessions/") or left <= 0:
        return {}
    return {"wait": _seconds(left, timeout)}


def _seconds(left: float, timeout: float) -> float:
    """How long to ask the server to wait, ``left`` seconds to go: at most its limit, and
    half the client's read ``timeout``."""
    return round(max(0.0, min(left, MAX_READ_WAIT, timeout / 2)), 3)


def _headers(access_code: str | None) -> dict[str, str]:
    return {ACCESS_HEADER: access_code} if access_code else {}


# -- sync ----------------------------------------------------------------------------
class Client:
    """A synchronous client of one pidlab server (one identity: its cookie jar)."""

    def __init__(self, url: str, access_code: str | None = None, *, timeout: float = 60.0,
                 **httpx_kwargs: Any) -> None:
        self.url = url.rstrip("/")
        self.access_code = access_code
        self.timeout = timeout
        self.http = httpx.Client(base_url=self.url, timeout=timeout,
                                 headers=_headers(access_code), **httpx_kwargs)

    def __enter__(self) -> Client:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def close(self) -> None:
        self.http.close()

    # plain calls
    def get(self, path: str, **params: Any) -> Any:
        return _check(self.http.get(path, params=params or None))

    def post(self, path: str, body: Any = None, **params: Any) -> Any:
        return _check(self.http.post(path, json=body, params=params or None))

    def probe(self, body: dict[str, Any]) -> dict[str, Any]:
        """``POST /api/probes``: the Jacobian experiment (eq. 32)."""
        return dict(self.post("/api/probes", body))

    def simulate(self, body: dict[str, Any]) -> dict[str, Any]:
        """``POST /api/simulations``: one closed-loop run with metrics."""
        return dict(self.post("/api/simulations", body))

    def session(self, body: dict[str, Any]) -> SessionHandle:
        """Start a learning session; the handle streams its episodes and gives its document."""
        created = self.post("/api/sessions", body)
        return SessionHandle(self, created["id"])

    def run(self, body: dict[str, Any], *, timeout: float = 600.0) -> dict[str, Any]:
        """Run a learning session to its end: its document.

        One request when the session ends within the server's wait (``POST ?wait=``, at
        most 30 s); then, or from a server without it, :meth:`SessionHandle.result`.
        """
        end = time.monotonic() + timeout
        doc = dict(self.post("/api/sessions", body, wait=_seconds(timeout, self.timeout)))
        if doc["status"] not in ACTIVE:
            return doc
        return SessionHandle(self, doc["id"]).result(timeout=max(0.0, end - time.monotonic()))

    def sweep_job(self, spec: dict[str, Any]) -> GridHandle:
        created = self.post("/api/sweeps", {k: v for k, v in spec.items() if k != "kind"})
        return GridHandle(self, "sweeps", created["id"])

    def robustness_job(self, spec: dict[str, Any]) -> GridHandle:
        created = self.post("/api/robustness", {k: v for k, v in spec.items() if k != "kind"})
        return GridHandle(self, "robustness", created["id"])

    def sweep(self, spec: dict[str, Any], *, timeout: float = 600.0) -> Any:
        """Run a sweep to its end; its tidy table (one row per grid point)."""
        return tidy(self.sweep_job(spec).result(timeout=timeout))

    def robustness(self, spec: dict[str, Any], *, timeout: float = 600.0) -> Any:
        """Run a robustness study to its end; its tidy table (controller × scenario × sample)."""
        return tidy(self.robustness_job(spec).result(timeout=timeout))

    def _ws(self, path: str) -> Any:
        from websockets.sync.client import connect

        headers = dict(_headers(self.access_code))
        cookies = "; ".join(f"{k}={v}" for k, v in self.http.cookies.items())
        if cookies:
            headers["Cookie"] = cookies
        return connect(_ws_url(self.url, path), additional_headers=headers,
                       open_timeout=self.timeout, max_size=None)


class _Handle:
    path: str
    client: Client

    def stream(self) -> Iterator[Frame]:
        """Frames so far, then each as it comes, ending with an :class:`EndFrame`."""
        from websockets.exceptions import ConnectionClosed

        with self.client._ws(f"{self.path}/stream") as ws:
            while True:
                try:
                    text = ws.recv()
                except ConnectionClosed as exc:
                    if exc.rcvd is not None and exc.rcvd.code >= 4000:
                        raise PidlabClientError(exc.rcvd.code - 4000, exc.rcvd.reason) from None
                    return
                frame = parse_frame(text)
                yield frame
                if isinstance(frame, EndFrame):
                    return

    def document(self) -> dict[str, Any]:
        return dict(self.client.get(self.path))

    def result(self, *, timeout: float = 600.0, poll: float = 0.2) -> dict[str, Any]:
        """The document once it has ended.

        A session's reads wait on the server for its end, so this returns as soon as it
        ends; a read that answers sooner than ``poll`` seconds (a server without ``wait``,
        or a grid job) is followed by a pause, so the server is asked at most every ``poll``
        seconds.
        """
        end = time.monotonic() + timeout
        while True:
            asked = time.monotonic()
            doc = dict(self.client.get(self.path, **_wait(self.path, end - asked,
                                                           self.client.timeout)))
            if doc["status"] not in ACTIVE:
                return doc
            now = time.monotonic()
            if now > end:
                raise TimeoutError(f"{self.path} still {doc['status']} after {timeout} s")
            time.sleep(max(0.0, min(poll - (now - asked), end - now)))

    def stop(self) -> dict[str, Any]:
        return dict(self.client.post(f"{self.path}/stop"))

    def delete(self) -> None:
        _check(self.client.http.delete(self.path))


class SessionHandle(_Handle):
    """A learning session on the server."""

    def __init__(self, client: Client, session_id: str) -> None:
        self.client, self.id = client, session_id
        self.path = f"/api/sessions/{session_id}"


class GridHandle(_Handle):
    """A sweep or robustness job on the server."""

    def __init__(self, client: Client, kind: str, job_id: str) -> None:
        self.client, self.id, self.kind = client, job_id, kind
        self.path = f"/api/{kind}/{job_id}"

    def table(self, *, timeout: float = 600.0) -> Any:
        return tidy(self.result(timeout=timeout))

    def export(self, format: str = "csv") -> bytes:
        response = self.client.http.get(f"{self.path}/export", params={"format": format})
        if response.status_code >= 400:
            _check(response)
        return response.content


# -- async ---------------------------------------------------------------------------
class AsyncClient:
    """The same calls as :class:`Client`, awaitable (``async with AsyncClient(url) as lab``)."""

    def __init__(self, url: str, access_code: str | None = None, *, timeout: float = 60.0,
                 **httpx_kwargs: Any) -> None:
        self.url = url.rstrip("/")
        self.access_code = access_code
        self.timeout = timeout
        self.http = httpx.AsyncClient(base_url=self.url, timeout=timeout,
                                      headers=_headers(access_code), **httpx_kwargs)

    async def __aenter__(self) -> AsyncClient:
        return self

    async def __aexit__(self, *exc: object) -> None:
        await self.aclose()

    async def aclose(self) -> None:
        await self.http.aclose()

    async def get(self, path: str, **params: Any) -> Any:
        return _check(await self.http.get(path, params=params or None))

    async def post(self, path: str, body: Any = None, **params: Any) -> Any:
        return _check(await self.http.post(path, json=body, params=params or None))

    async def probe(self, body: dict[str, Any]) -> dict[str, Any]:
        return dict(await self.post("/api/probes", body))

    async def simulate(self, body: dict[str, Any]) -> dict[str, Any]:
        return dict(await self.post("/api/simulations", body))

    async def session(self, body: dict[str, Any]) -> AsyncHandle:
        created = await self.post("/api/sessions", body)
        return AsyncHandle(self, f"/api/sessions/{created['id']}", created["id"])

    async def run(self, body: dict[str, Any], *, timeout: float = 600.0) -> dict[str, Any]:
        """Run a learning session to its end: its document (as :meth:`Client.run`)."""
        end = time.monotonic() + timeout
        doc = dict(await self.post("/api/sessions", body,
                                   wait=_seconds(timeout, self.timeout)))
        if doc["status"] not in ACTIVE:
            return doc
        handle = AsyncHandle(self, f"/api/sessions/{doc['id']}", doc["id"])
        return await handle.result(timeout=max(0.0, end - time.monotonic()))

    async def sweep_job(self, spec: dict[str, Any]) -> AsyncHandle:
        created = await self.post("/api/sweeps", {k: v for k, v in spec.items() if k != "kind"})
        return AsyncHandle(self, f"/api/sweeps/{created['id']}", created["id"])

    async def robustness_job(self, spec: dict[str, Any]) -> AsyncHandle:
        created = await self.post("/api/robustness", {k: v for k, v in spec.items() if k != "kind"})
        return AsyncHandle(self, f"/api/robustness/{created['id']}", created["id"])

    async def sweep(self, spec: dict[str, Any], *, timeout: float = 600.0) -> Any:
        return tidy(await (await self.sweep_job(spec)).result(timeout=timeout))

    async def robustness(self, spec: dict[str, Any], *, timeout: float = 600.0) -> Any:
        return tidy(await (await self.robustness_job(spec)).result(timeout=timeout))


class AsyncHandle:
    """A session, sweep or robustness job, awaitable."""

    def __init__(self, client: AsyncClient, path: str, job_id: str) -> None:
        self.client, self.path, self.id = client, path, job_id

    async def stream(self) -> AsyncIterator[Frame]:
        from websockets.asyncio.client import connect
        from websockets.exceptions import ConnectionClosed

        headers = dict(_headers(self.client.access_code))
        cookies = "; ".join(f"{k}={v}" for k, v in self.client.http.cookies.items())
        if cookies:
            headers["Cookie"] = cookies
        async with connect(_ws_url(self.client.url, f"{self.path}/stream"),
                           additional_headers=headers, open_timeout=self.client.timeout,
                           max_size=None) as ws:
            while True:
                try:
                    text = await ws.recv()
                except ConnectionClosed as exc:
                    if exc.rcvd is not None and exc.rcvd.code >= 4000:
                        raise PidlabClientError(exc.rcvd.code - 4000, exc.rcvd.reason) from None
                    return
                frame = parse_frame(text)
                yield frame
                if isinstance(frame, EndFrame):
                    return

    async def document(self) -> dict[str, Any]:
        return dict(await self.client.get(self.path))

    async def result(self, *, timeout: float = 600.0, poll: float = 0.2) -> dict[str, Any]:
        """The document once it has ended (as :meth:`SessionHandle.result`)."""
        end = time.monotonic() + timeout
        while True:
            asked = time.monotonic()
            doc = dict(await self.client.get(self.path, **_wait(self.path, end - asked,
                                                                 self.client.timeout)))
            if doc["status"] not in ACTIVE:
                return doc
            now = time.monotonic()
            if now > end:
                raise TimeoutError(f"{self.path} still {doc['status']} after {timeout} s")
            await asyncio.sleep(max(0.0, min(poll - (now - asked), end - now)))

    async def stop(self) -> dict[str, Any]:
        return dict(await self.client.post(f"{self.path}/stop"))

    async def delete(self) -> None:
        _check(await self.client.http.delete(self.path))
