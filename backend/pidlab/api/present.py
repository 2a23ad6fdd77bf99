"""Turning stored things into response documents: timestamps, owners, request bodies."""

from __future__ import annotations

from datetime import datetime, timezone
from typing import Any

from pydantic import BaseModel

from pidlab.encoding import dumps
from pidlab.service.identity import Credentials, Identity
from pidlab.service.sessions import SessionView
from pidlab.service.store import Store


def iso(timestamp: float) -> str:
    """UTC ISO 8601 with milliseconds, e.g. ``2024-05-01T12:00:00.123Z``."""
    moment = datetime.fromtimestamp(timestamp, tz=timezone.utc)
    return moment.isoformat(timespec="milliseconds").replace("+00:00", "Z")


def to_core(body: BaseModel) -> dict[str, Any]:
    """A validated request body as the plain dict the core takes (unset fields left out)."""
    data = body.model_dump(exclude_none=True)
    for holder in (data, data.get("probe") or {}):
        scenario = holder.get("scenario")
        if isinstance(scenario, dict):
            scenario.pop("name", None)  # informational: the default scenario carries its name
    return data


def plant_label(spec: Any) -> str:
    """The plant's id for listings: a catalog id, or ``state-space`` for a custom model."""
    if isinstance(spec, str):
        return spec
    if isinstance(spec, dict):
        if spec.get("type") in ("state-space", "transfer-function"):
            return str(spec["type"])
        return str(spec.get("id", "unknown"))
    return "unknown"


def owner_names(store: Store, credentials: Credentials, owners: list[str]) -> dict[str, str]:
    """Display name of each owner: the name it chose, else its short label."""
    names = store.names.many(owners)
    return {o: names.get(o) or credentials.label(o) for o in set(owners)}


def session_document(view: SessionView, viewer: Identity, owner: str) -> dict[str, Any]:
    """``GET /api/sessions/{id}``: the core's document plus the service's fields."""
    return {**view.document, **service_fields(view.owner, view.created_at, view.updated_at,
                                              view.queue_position, viewer, owner)}


def service_fields(owner_id: str, created_at: float, updated_at: float,
                   queue_position: int | None, viewer: Identity, owner: str) -> dict[str, Any]:
    """The fields the service adds to a session's core document, in the order they follow it."""
    return {
        "created_at": iso(created_at),
        "updated_at": iso(updated_at),
        "mine": owner_id == viewer.id,
        "owner": owner,
        "queue_position": queue_position,
    }


def joined(document: bytes, fields: dict[str, Any]) -> bytes:
    """``document`` (an encoded JSON object) with ``fields`` appended, as one JSON object:
    the bytes ``dumps({**doc, **fields})`` gives when no key of ``fields`` is in ``doc``."""
    if not fields:
        return document
    return document[:-1] + joined_tail(document, fields)


def joined_tail(document: bytes, fields: dict[str, Any]) -> bytes:
    """What :func:`joined` puts after ``document[:-1]`` (its closing brace, at least)."""
    if not fields:
        return document[-1:]
    return (b"," if document != b"{}" else b"") + dumps(fields)[1:]
