"""``/api/sweeps`` and ``/api/robustness``: grid jobs on the Dask cluster, progress, export.

``POST`` validates the whole job (a bad axis is a 422 naming it) and answers 202 with its id;
the points run on the cluster (``pidlab.service.grid``). ``GET`` is the document so far
(status, rows), ``POST .../stop`` cancels and keeps what ran, ``DELETE`` cancels and forgets,
``GET .../export`` downloads the table (CSV; Parquet when pyarrow is installed; JSON), and
``WS .../stream`` sends one ``{"type": "point", ...}`` frame per finished point and then
``{"type": "end", ...}``. Running jobs are in memory; a finished one is also kept in the
SQLite store, so it outlives a restart.
"""

from __future__ import annotations

import asyncio
import contextlib
import csv
import io
from dataclasses import dataclass
from typing import Annotated, Any, Literal

from fastapi import APIRouter, FastAPI, Path, Query, WebSocket
from pydantic import BaseModel
from starlette.concurrency import run_in_threadpool
from starlette.requests import Request
from starlette.responses import Response
from starlette.websockets import WebSocketDisconnect

from pidlab.api.deps import CoreDep, IdentityDep
from pidlab.api.middleware import IDENTITY_SCOPE_KEY
from pidlab.api.present import iso
from pidlab.api.problems import Conflict, Forbidden, NotFound
from pidlab.api.responses import JSONResponse, RawJSONResponse, download
from pidlab.api.routes.stream import (
    CLOSE_FORBIDDEN_ORIGIN,
    CLOSE_NOT_FOUND,
    CLOSE_UNAUTHORIZED,
    origin_allowed,
)
from pidlab.contract.grid import RobustnessRequest, SweepRequest
from pidlab.core import robustness, sweep
from pidlab.encoding import dumps
from pidlab.service.cluster import Cluster
from pidlab.service.grid import GridJob, GridManager, StoredJob, robustness_work, sweep_work
from pidlab.service.hub import SubscriberDropped
from pidlab.service.identity import Identity
from pidlab.service.settings import Settings

router = APIRouter(tags=["sweeps"])

#: Frames a stream reader may lag behind (a point frame is ~1 kB).
STREAM_SLACK = 20_000


class GridProblem(BaseModel):
    """A refusal that is not about one field."""

    detail: str


class JobCreated(BaseModel):
    id: str
    status: str
    n_units: int


# -- wiring --------------------------------------------------------------------------
def install(app: FastAPI) -> None:
    """Create the job manager (the cluster starts on the first job) and add the routes."""
    app.state.grid = GridManager(Cluster.from_env(), store=app.state.store.grid)
    app.include_router(router)


def shutdown(app: FastAPI) -> None:
    """Cancel the jobs and close the cluster (called from the app's lifespan)."""
    grid: GridManager | None = getattr(app.state, "grid", None)
    if grid is not None:
        grid.shutdown()


def _grid(app: Any) -> GridManager:
    grid: GridManager = app.state.grid
    return grid


def _body(model: BaseModel) -> dict[str, Any]:
    return model.model_dump(exclude_none=True, exclude={"kind"})


_ERRORS: dict[int | str, dict[str, Any]] = {404: {"model": GridProblem}, 403: {"model": GridProblem}}
_KIND_NAME = {"sweep": "sweep", "robustness": "robustness study"}


def _document(job: GridJob | StoredJob, identity: Identity) -> bytes:
    doc = job.document()
    doc.update(created_at=iso(job.created_at), updated_at=iso(job.updated_at),
               mine=job.owner == identity.id, n_tasks=job.n_tasks, batch=job.batch)
    return dumps(doc)


async def _create(request: Request, kind: str, body: dict[str, Any], identity: Identity,
                  core: CoreDep) -> Response:
    grid = _grid(request.app)

    def prepare() -> GridJob:
        work = sweep_work(sweep.plan(body)) if kind == "sweep" else \
            robustness_work(robustness.plan(body))
        return grid.submit(work, owner=identity.id)

    job = await core(prepare)
    return JSONResponse({"id": job.id, "status": "queued", "n_units": job.work.n_units},
                        status_code=202)


async def _find(request: Request, kind: str, job_id: str) -> GridJob | StoredJob | None:
    return await run_in_threadpool(_grid(request.app).find, job_id, kind)


async def _get(request: Request, kind: str, job_id: str, identity: Identity) -> Response:
    job = await _find(request, kind, job_id)
    if job is None:
        raise NotFound(f"no {_KIND_NAME[kind]} with this id")
    return RawJSONResponse(await run_in_threadpool(_document, job, identity))


async def _stop(request: Request, kind: str, job_id: str, identity: Identity, forget: bool) -> Response:
    grid = _grid(request.app)
    job = await _find(request, kind, job_id)
    if job is None:
        raise NotFound(f"no {_KIND_NAME[kind]} with this id")
    if job.owner != identity.id and not identity.instructor:
        raise Forbidden(f"only the person who started this {_KIND_NAME[kind]} (or an "
                        "instructor) may stop or delete it")
    if forget:
        await run_in_threadpool(grid.delete, job_id)
        return Response(status_code=204)
    if isinstance(job, GridJob):
        await run_in_threadpool(grid.cancel, job_id)
    return RawJSONResponse(await run_in_threadpool(_document, job, identity))


def table(job: GridJob | StoredJob) -> tuple[list[str], list[list[Any]]]:
    """The job's rows as a flat table (columns, rows), ordered by point."""
    doc = job.document()
    rows = doc["rows"]
    if job.kind == "sweep":
        return sweep.table_of(doc)
    outputs, inputs = doc["outputs"], doc["inputs"]
    cols = ["controller", "scenario", "sample", "status", "stable", "spectral_radius",
            "disk_margin_input", "disk_margin_output",
            *(f"iae[{o}]" for o in outputs), *(f"max_abs_u[{u}]" for u in inputs)]
    request = doc["request"]["uncertainty"]
    if request.get("delay"):
        cols.append("delay")
    names = sorted(request.get("params") or {})
    cols += [f"params[{n}]" for n in names]
    flat = []
    for r in rows:
        iae = r["iae"] or [None] * len(outputs)
        mau = r["max_abs_u"] or [None] * len(inputs)
        drawn = r.get("params") or {}
        flat.append([r["controller"], r["scenario"], r["sample"], r["status"], r["stable"],
                     r["spectral_radius"], r.get("disk_margin_input"), r.get("disk_margin_output"),
                     *iae, *mau, *([r.get("delay")] if request.get("delay") else []),
                     *(drawn.get(n) for n in names)])
    return cols, flat


def _csv(cols: list[str], rows: list[list[Any]]) -> str:
    out = io.StringIO()
    writer = csv.writer(out, lineterminator="\n")
    writer.writerow(cols)
    for row in rows:
        writer.writerow(["" if v is None else repr(v) if isinstance(v, float) else v for v in row])
    return out.getvalue()


def _parquet(cols: list[str], rows: list[list[Any]]) -> bytes:
    import pyarrow as pa
    import pyarrow.parquet as pq

    data = {c: [r[i] for r in rows] for i, c in enumerate(cols)}
    sink = io.BytesIO()
    pq.write_table(pa.table(data), sink)
    return sink.getvalue()


def _has_pyarrow() -> bool:
    try:
        import pyarrow.parquet  # noqa: F401
    except ImportError:
        return False
    return True


async def _export(request: Request, kind: str, job_id: str, identity: Identity, fmt: str) -> Response:
    job = await _find(request, kind, job_id)
    if job is None:
        raise NotFound(f"no {_KIND_NAME[kind]} with this id")
    stem = f"pidlab-{kind}-{job_id[:8]}"
    if fmt == "json":
        return download(await run_in_threadpool(_document, job, identity), f"{stem}.json",
                        "application/json")
    if fmt == "parquet" and not _has_pyarrow():
        raise Conflict("Parquet export needs pyarrow installed on the server; use format=csv")
    cols, rows = await run_in_threadpool(table, job)
    if fmt == "parquet":
        return download(await run_in_threadpool(_parquet, cols, rows), f"{stem}.parquet",
                        "application/vnd.apache.parquet")
    return download(_csv(cols, rows), f"{stem}.csv", "text/csv; charset=utf-8")


async def _stream(websocket: WebSocket, kind: str, job_id: str) -> None:
    settings: Settings = websocket.app.state.settings
    if not origin_allowed(websocket.headers, settings):
        await websocket.close(code=CLOSE_FORBIDDEN_ORIGIN, reason="cross-site origin refused")
        return
    identity: Identity = websocket.scope[IDENTITY_SCOPE_KEY]
    await websocket.accept()
    if not identity.authorized:
        await websocket.close(code=CLOSE_UNAUTHORIZED, reason="this server needs the access code")
        return
    job = await run_in_threadpool(_grid(websocket.app).find, job_id, kind)
    if job is None:
        await websocket.close(code=CLOSE_NOT_FOUND, reason=f"no {_KIND_NAME[kind]} with this id")
        return
    if isinstance(job, StoredJob):  # finished before the restart: its rows, then the end
        await _replay(websocket, job)
        return
    _, backlog, sub = job.hub.subscribe(STREAM_SLACK)

    async def gone() -> None:
        while (await websocket.receive())["type"] != "websocket.disconnect":
            pass

    watcher = asyncio.ensure_future(gone())
    try:
        for frame in backlog:
            await websocket.send_text(frame.live)
            await asyncio.sleep(0)
        while True:
            getter = asyncio.ensure_future(sub.next())
            done, _ = await asyncio.wait({getter, watcher}, return_when=asyncio.FIRST_COMPLETED)
            if getter not in done:
                getter.cancel()
                return
            text, is_end = getter.result()
            await websocket.send_text(text)
            await asyncio.sleep(0)
            if is_end:
                await websocket.close()
                return
    except (WebSocketDisconnect, RuntimeError):
        pass
    except SubscriberDropped:
        with contextlib.suppress(OSError, RuntimeError, WebSocketDisconnect):  # already gone
            await websocket.close(code=1013, reason="too slow: reconnect, or read GET instead")
    finally:
        job.hub.unsubscribe(sub)
        watcher.cancel()
        with contextlib.suppress(BaseException):  # deliberate: how the cancelled helper ended
            await watcher


async def _replay(websocket: WebSocket, job: StoredJob) -> None:
    doc = job.document()
    try:
        for row in doc["rows"]:
            await websocket.send_text(dumps({"type": "point", **row}).decode())
        await websocket.send_text(dumps({
            "type": "end", "status": doc["status"], "reason": doc["reason"],
            "done": doc.get("done_units", len(doc["rows"])), "n_units": doc.get("n_units")}).decode())
        await websocket.close()
    except (WebSocketDisconnect, RuntimeError, OSError):
        pass


# -- routes --------------------------------------------------------------------------
Fmt = Annotated[Literal["csv", "parquet", "json"], Query(description="parquet needs pyarrow")]
_EXPORT: dict[int | str, dict[str, Any]] = {200: {"description": "the table as an attachment",
                 "content": {"text/csv": {}, "application/vnd.apache.parquet": {},
                             "application/json": {}}},
           404: {"model": GridProblem}, 409: {"model": GridProblem}}


@dataclass(frozen=True)
class _GridRoutes:
    """What the sweep and the robustness route sets differ in."""

    kind: str  # "sweep" or "robustness": the job kind and the route names
    path: str  # "/api/sweeps"
    id_name: str  # the path parameter: "sweep_id"
    request: type[BaseModel]
    docs: dict[str, str]  # the description of each route, by action


def _grid_routes(r: _GridRoutes) -> None:
    """Create, read, stop, delete, export and stream one kind of grid job."""
    job_id = Annotated[str, Path(alias=r.id_name)]
    item = f"{r.path}/{{{r.id_name}}}"

    async def create(body: Any, request: Request, identity: IdentityDep,
                     core: CoreDep) -> Response:
        return await _create(request, r.kind, _body(body), identity, core)

    async def get(item_id: str, request: Request, identity: IdentityDep) -> Response:
        return await _get(request, r.kind, item_id, identity)

    async def stop(item_id: str, request: Request, identity: IdentityDep) -> Response:
        return await _stop(request, r.kind, item_id, identity, forget=False)

    async def delete(item_id: str, request: Request, identity: IdentityDep) -> Response:
        return await _stop(request, r.kind, item_id, identity, forget=True)

    async def export(item_id: str, request: Request, identity: IdentityDep,
                     format: Fmt = "csv") -> Response:
        return await _export(request, r.kind, item_id, identity, format)

    async def stream(websocket: WebSocket, item_id: str) -> None:
        await _stream(websocket, r.kind, item_id)

    # FastAPI reads the body's model and the path parameter's name from the signature.
    create.__annotations__["body"] = r.request
    for endpoint in (get, stop, delete, export, stream):
        endpoint.__annotations__["item_id"] = job_id
    d = r.docs
    router.add_api_route(r.path, create, methods=["POST"], status_code=202,
                         response_model=JobCreated, responses={429: {"model": GridProblem}},
                         name=f"create_{r.kind}", description=d["create"])
    router.add_api_route(item, get, methods=["GET"], responses={404: {"model": GridProblem}},
                         name=f"get_{r.kind}", description=d["get"])
    router.add_api_route(f"{item}/stop", stop, methods=["POST"], responses=_ERRORS,
                         name=f"stop_{r.kind}", description=d["stop"])
    router.add_api_route(item, delete, methods=["DELETE"], status_code=204,
                         response_class=Response, responses=_ERRORS,
                         name=f"delete_{r.kind}", description=d["delete"])
    router.add_api_route(f"{item}/export", export, methods=["GET"], response_class=Response,
                         responses=_EXPORT, name=f"export_{r.kind}", description=d["export"])
    router.add_api_websocket_route(f"{item}/stream", stream, name=f"stream_{r.kind}")


_grid_routes(_GridRoutes("sweep", "/api/sweeps", "sweep_id", SweepRequest, {
    "create": "Start a sweep: one learning session per grid point, on the cluster.",
    "get": "The sweep so far: status, points done, one row per finished point.",
    "stop": "Cancel the outstanding points; the finished ones are kept.",
    "delete": "Cancel the sweep and forget it.",
    "export": "The table: one row per point, one column per axis, metric, channel and gain "
              "entry.",
}))
_grid_routes(_GridRoutes("robustness", "/api/robustness", "study_id", RobustnessRequest, {
    "create": "Start a robustness Monte Carlo on the cluster.",
    "get": "The study so far: rows per (controller, scenario, sample) and per-controller "
           "summaries.",
    "stop": "Cancel the outstanding samples; the finished ones are kept.",
    "delete": "Cancel the study and forget it.",
    "export": "The table: one row per controller, scenario and sample.",
}))
