"""Wiring only: create the app, add middleware, include routers, mount the front end last."""

from __future__ import annotations

import gc
import logging
import os
import threading
from collections.abc import AsyncIterator
from contextlib import asynccontextmanager
from os import PathLike
from pathlib import Path
from typing import Any

from fastapi import FastAPI
from starlette.concurrency import run_in_threadpool
from starlette.datastructures import Headers
from starlette.responses import FileResponse, Response
from starlette.staticfiles import StaticFiles
from starlette.types import Scope

import pidlab
from pidlab.api import errors, gzipped
from pidlab.api.assets import Asset
from pidlab.api.deps import CoreRunner
from pidlab.api.middleware import Gate, GateMiddleware
from pidlab.api.responses import JSONResponse
from pidlab.api.routes import (
    access,
    analysis,
    boundary,
    classroom,
    convergence,
    health,
    plants,
    presets,
    probes,
    sessions,
    simulations,
    stream,
    sweeps,
    vendor,
)
from pidlab.core import jobs
from pidlab.service.datadir import DataDirLock
from pidlab.service.hub import Draining, StreamLimit
from pidlab.service.identity import Credentials
from pidlab.service.sessions import SessionManager
from pidlab.service.settings import Settings
from pidlab.service.store import Store

log = logging.getLogger("pidlab")


def frontend_dir() -> Path | None:
    """The static front end: inside the installed wheel, else ``<repo>/frontend``."""
    packaged = Path(pidlab.__file__).resolve().parent / "frontend"
    if packaged.is_dir():
        return packaged
    repo = Path(__file__).resolve().parents[3] / "frontend"
    return repo if repo.is_dir() else None


#: Front-end files up to this size are kept in memory (:class:`FrontendFiles`).
MAX_KEPT_FILE = 1 << 20


class FrontendFiles(StaticFiles):
    """Static files that browsers revalidate (ETag) on every load, kept in memory as they are
    and gzipped (:class:`~pidlab.api.assets.Asset`; an edited file is read again)."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self._assets: dict[str, Asset] = {}

    def file_response(self, full_path: PathLike[str] | str, stat_result: os.stat_result,
                      scope: Scope, status_code: int = 200) -> Response:
        response = super().file_response(full_path, stat_result, scope, status_code)
        response.headers["Cache-Control"] = "no-cache"
        if (not isinstance(response, FileResponse) or scope["method"] != "GET"
                or stat_result.st_size > MAX_KEPT_FILE):
            return response  # a 304, a HEAD, or too big to keep
        path = os.fspath(full_path)
        asset = self._assets.get(path) or self._assets.setdefault(path, Asset(Path(path)))
        asset.load(stat_result)
        body, how = asset.body(Headers(scope=scope).get("accept-encoding", ""))
        headers = {k: v for k, v in response.headers.items() if k != "content-length"}
        return Response(body, status_code=response.status_code, headers={**headers, **how})


def _warm_up(freeze: bool) -> None:
    try:
        jobs.warmup()
    except Exception:  # deliberate barrier: a failed warm-up only costs the first user some seconds
        log.exception("engine warm-up failed")
    if freeze:
        # What is loaded by now (modules, numba's compiled engine, the app) lives as long
        # as the server: moved out of the cyclic collector's sight, its full collections
        # no longer walk it. A server had stopped every thread (event loop included) for
        # 122 ms about once in 60 catamaran sessions, walking some 256 000 such objects;
        # after this, none came in 60 sessions.
        gc.collect()
        gc.freeze()


def create_app(settings: Settings | None = None, *, freeze: bool = False) -> FastAPI:
    """The pidlab application; ``settings`` default to the ``PIDLAB_*`` environment.

    ``freeze``: once the engine is warm, keep what is loaded out of the garbage
    collector's full collections (``gc.freeze``): for a server process of its own, which
    ``pidlab serve`` is; not for an app inside a process that goes on to do other things.
    """
    settings = settings or Settings.from_env()
    lock = DataDirLock(settings.data_dir).acquire()  # raises DataDirLocked: one server per dir
    try:
        store = Store(settings.database_path, max_results_per_owner=settings.max_saved,
                      max_result_bytes_per_owner=settings.max_saved_bytes)
        manager = SessionManager(store, settings)
        manager.on_document_kept = sessions.prepare_ended
    except BaseException:
        lock.release()
        raise
    credentials = Credentials(store.secret(), settings.access_code, settings.instructor_code,
                              access_max_age=settings.access_max_age,
                              instructor_max_age=settings.instructor_max_age)
    gate = Gate(settings, credentials)
    if credentials.access_required and not credentials.instructor_enabled:
        log.warning("no instructor code is set, so nobody is instructor; set "
                    "PIDLAB_INSTRUCTOR_CODE (different from the access code) to enable it")
    elif settings.access_code is not None and settings.access_code == settings.instructor_code:
        log.warning("the instructor code is the access code: every student is an instructor")

    @asynccontextmanager
    async def lifespan(app: FastAPI) -> AsyncIterator[None]:
        threading.Thread(target=_warm_up, args=(freeze,), name="pidlab-warmup",
                         daemon=True).start()
        yield
        await run_in_threadpool(manager.shutdown)
        await run_in_threadpool(sweeps.shutdown, app)
        store.close()
        lock.release()

    app = FastAPI(
        title="pidlab",
        version=pidlab.__version__,
        summary="Learn multivariable PID gains from a Jacobian experiment, compare with LQR.",
        default_response_class=JSONResponse,
        lifespan=lifespan,
        docs_url="/docs",
        redoc_url=None,
    )
    app.state.settings = settings
    app.state.store = store
    app.state.manager = manager
    app.state.credentials = credentials
    app.state.gate = gate
    app.state.core = CoreRunner()
    app.state.streams = StreamLimit(settings.max_streams)
    app.state.address_streams = StreamLimit(settings.max_address_streams)
    app.state.draining = Draining()  # started by pidlab.server.Server as it shuts down
    errors.install(app)
    app.add_middleware(GateMiddleware, gate=gate)
    # level 1: a finished session's 55 KB document packs to 19.2 KB in 0.1 ms (ISA-L;
    # zlib's level 6: 18.4 KB in 1.8 ms); on a lab's network the CPU is the scarcer of the
    # two. Ended session documents come compressed already (pidlab.api.gzipped), as it would.
    app.add_middleware(gzipped.GZipMiddleware, minimum_size=gzipped.MINIMUM_SIZE,
                       compresslevel=gzipped.LEVEL)
    for module in (health, plants, probes, simulations, boundary, convergence, sessions, stream,
                   access, analysis, vendor, presets, classroom):
        app.include_router(module.router)
    sweeps.install(app)  # sweeps and robustness on the Dask cluster

    @app.api_route("/api/{path:path}", methods=["GET", "POST", "PUT", "PATCH", "DELETE"],
                   include_in_schema=False)
    async def no_such_route(path: str) -> Response:
        return errors.problem(404, f"no API route /api/{path}")

    static = frontend_dir()
    if static is not None:
        app.mount("/", FrontendFiles(directory=static, html=True), name="frontend")
    else:
        log.warning("no front end found; serving the API only")
    return app
