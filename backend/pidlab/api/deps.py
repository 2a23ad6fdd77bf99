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
    """Runs numerical work in worker threads, at most a few at a time.

    Core calls hold the GIL for much of their Python glue; letting dozens run at
    once (the default thread pool takes 40) starves the event loop, so they get a
    limiter of their own sized to the machine.
    """

    def __init__(self, tokens: int | None = None) -> None:
        self.limiter = anyio.CapacityLimiter(tokens or max(1, min(4, os.cpu_count() or 1)))

    async def __call__(self, fn: Callable[..., T], *args: Any, **kwargs: Any) -> T:
        return await anyio.to_thread.run_sync(partial(fn, *args, **kwargs), limiter=self.limiter)


def _core(conn: HTTPConnection) -> CoreRunner:
    core: CoreRunner = conn.app.state.core
    return core


def _store(conn: HTTPConnection) -> Store:
    store: Store = conn.app.state.store
    return store


def _manager(conn: HTTPConnection) -> SessionManager:
    manager: SessionManager = conn.app.state.manager
    return manager


def _credentials(conn: HTTPConnection) -> Credentials:
    credentials: Credentials = conn.app.state.credentials
    return credentials


def _identity(conn: HTTPConnection) -> Identity:
    identity: Identity = conn.scope[IDENTITY_SCOPE_KEY]
    return identity


StoreDep = Annotated[Store, Depends(_store)]
ManagerDep = Annotated[SessionManager, Depends(_manager)]
CredentialsDep = Annotated[Credentials, Depends(_credentials)]
IdentityDep = Annotated[Identity, Depends(_identity)]
CoreDep = Annotated[CoreRunner, Depends(_core)]
