"""Shared route dependencies as ``Annotated`` aliases: settings, store, sessions, caller."""

from __future__ import annotations

from typing import Annotated

from fastapi import Depends
from starlette.requests import HTTPConnection

from pidlab.api.middleware import IDENTITY_SCOPE_KEY
from pidlab.service.identity import Credentials, Identity
from pidlab.service.sessions import SessionManager
from pidlab.service.settings import Settings
from pidlab.service.store import Store


def _settings(conn: HTTPConnection) -> Settings:
    settings: Settings = conn.app.state.settings
    return settings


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


SettingsDep = Annotated[Settings, Depends(_settings)]
StoreDep = Annotated[Store, Depends(_store)]
ManagerDep = Annotated[SessionManager, Depends(_manager)]
CredentialsDep = Annotated[Credentials, Depends(_credentials)]
IdentityDep = Annotated[Identity, Depends(_identity)]
