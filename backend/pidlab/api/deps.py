"""Shared route dependencies as ``Annotated`` aliases: settings, store, sessions, caller."""

from __future__ import annotations

import os
from collections.abc import Callable
from functools import partial
from typing import Annotated, Any, TypeVar

import anyio.to_thread
from fastapi import Depends
from starlette.requests import HTTPConnection

from pidlab.api.middleware import IDENTITY_SCOPE_KEY
from pidlab.service.identity import Credentials, Identity
from pidlab.service.sessions import SessionManager
from pidlab.service.store import Store

T = TypeVar("T")


class CoreRunner:
    """Runs core calls in worker threads: computations on a few places, cheap reads apart.

    Core computations hold the GIL for much of their Python glue; letting dozens run at
    once (the default thread pool takes 40) starves the event loop, so they share a
    limiter sized to the machine (:meth:`__call__`). Cheap reads (the plant catalog, a
    plant's document) have their own limiter (:meth:`read`), so a queue of heavy
    simulations never delays a classmate's page load.
    """

    def __init__(self, tokens: int | None = None, read_tokens: int = 8) -> None:
        self.limiter = anyio.CapacityLimiter(tokens or max(1, min(4, os.cpu_count() or 1)))
        self.read_limiter = anyio.CapacityLimiter(read_tokens)

    async def __call__(self, fn: Callable[..., T], *args: Any, **kwargs: Any) -> T:
        """A computation (a simulation, a probe, preparing a session)."""
        return await anyio.to_thread.run_sync(partial(fn, *args, **kwargs), limiter=self.limiter)

    async def read(self, fn: Callable[..., T], *args: Any, **kwargs: Any) -> T:
        """A cheap read: never queued behind computations."""
        return await anyio.to_thread.run_sync(partial(fn, *args, **kwargs),
                                              limiter=self.read_limiter)


# Coroutines, not functions: FastAPI runs a plain function dependency in a worker thread,
# so a route taking four of them paid four thread hops to read four attributes.
async def _core(conn: HTTPConnection) -> CoreRunner:
    core: CoreRunner = conn.app.state.core
    return core


async def _store(conn: HTTPConnection) -> Store:
    store: Store = conn.app.state.store
    return store


async def _manager(conn: HTTPConnection) -> SessionManager:
    manager: SessionManager = conn.app.state.manager
    return manager


async def _credentials(conn: HTTPConnection) -> Credentials:
    credentials: Credentials = conn.app.state.credentials
    return credentials


async def _identity(conn: HTTPConnection) -> Identity:
    identity: Identity = conn.scope[IDENTITY_SCOPE_KEY]
    return identity


StoreDep = Annotated[Store, Depends(_store)]
ManagerDep = Annotated[SessionManager, Depends(_manager)]
CredentialsDep = Annotated[Credentials, Depends(_credentials)]
IdentityDep = Annotated[Identity, Depends(_identity)]
CoreDep = Annotated[CoreRunner, Depends(_core)]
