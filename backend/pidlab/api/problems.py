"""The API's refusals as exceptions: routes ``raise NotFound("...")``, ``errors`` renders them.

Every one answers ``{"detail": sentence}`` with its status (and headers, such as
``Retry-After``); the located 422 body ``{"detail": [...]}`` is rendered by
``pidlab.api.errors`` from validation and core errors.
"""

from __future__ import annotations

from pidlab.service.limits import retry_after_seconds


class ApiProblem(Exception):
    """A refusal with an HTTP status, a sentence and optional headers."""

    status = 400

    def __init__(self, detail: str, headers: dict[str, str] | None = None, *,
                 status: int | None = None) -> None:
        super().__init__(detail)
        self.detail = detail
        self.headers = dict(headers or {})
        if status is not None:
            self.status = status


class Unauthorized(ApiProblem):
    """401: the caller needs a code it did not send (or sent a wrong one)."""

    status = 401


class Forbidden(ApiProblem):
    """403: the caller is known but may not do this (not the owner)."""

    status = 403


class NotFound(ApiProblem):
    """404: no such resource."""

    status = 404


class Conflict(ApiProblem):
    """409: the resource's state does not allow this now."""

    status = 409


def retry_after_header(wait: float) -> dict[str, str]:
    """The ``Retry-After`` header for a wait of ``wait`` seconds (whole seconds, at least 1)."""
    return {"Retry-After": str(retry_after_seconds(wait))}
