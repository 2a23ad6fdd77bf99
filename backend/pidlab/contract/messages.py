"""Validation errors in the project's words, for the API's 422 bodies and ``pidlab run``.

One mapper keyed by pydantic's error type turns each error into ``{"loc", "msg", "type"}``:
the location without the internal union tags, a message that starts with the field's
path (``jacobian[1][0]: must be a finite number``) and never echoes the submitted value
(it may be NaN, which JSON cannot carry, or large).
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from typing import Any, TypeVar

from pydantic import BaseModel, TypeAdapter, ValidationError

from pidlab.contract.types import UNION_TAGS
from pidlab.core.errors import Loc, ParameterError, PidlabError

#: Friendly wording by pydantic error type; ``{name}`` fields come from the error's context.
FRIENDLY: dict[str, str] = {
    "missing": "is required",
    "extra_forbidden": "is not a field of this object; check its spelling",
    "finite_number": "must be a finite number",
    "float_type": "must be a finite number",  # also an integer too large for a float
    "float_parsing": "must be a number",
    "int_type": "must be an integer",
    "int_from_float": "must be a whole number",
    "int_parsing": "must be an integer",
    "bool_type": "must be true or false",
    "bool_parsing": "must be true or false",
    "string_type": "must be a text",
    "string_too_short": "must not be empty",
    "string_too_long": "may be at most {max_length} characters",
    "list_type": "must be a list",
    "too_long": "may have at most {max_length} entries, got {actual_length}",
    "too_short": "must have at least {min_length} entries",
    "dict_type": "must be an object",
    "model_type": "must be an object",
    "model_attributes_type": "must be an object",
    "greater_than": "must be greater than {gt}",
    "greater_than_equal": "must be at least {ge}",
    "less_than": "must be less than {lt}",
    "less_than_equal": "must be at most {le}",
    "literal_error": "must be {expected}",
    "enum": "must be {expected}",
}

_ModelT = TypeVar("_ModelT", bound=BaseModel)
_T = TypeVar("_T")


def path(loc: Iterable[str | int]) -> str:
    """``("scenario", "x0", 2)`` → ``scenario.x0[2]``."""
    out = ""
    for part in loc:
        if isinstance(part, int):
            out += f"[{part}]"
        else:
            out += ("." if out else "") + str(part)
    return out


def located(loc: Loc, msg: str) -> str:
    """``msg`` prefixed by the field's path, unless it already starts with it."""
    field = path(loc)
    return msg if not field or msg.startswith(field) else f"{field}: {msg}"


def _wording(kind: str, msg: str, ctx: Mapping[str, Any]) -> str:
    if kind == "greater_than" and ctx.get("gt") == 0:
        return "must be positive"
    if kind == "greater_than_equal" and ctx.get("ge") == 0:
        return "must not be negative"
    template = FRIENDLY.get(kind)
    if template is None:
        return msg
    shown = {k: f"{v:g}" if isinstance(v, float) else v for k, v in ctx.items()}
    try:
        return template.format(**shown)
    except (KeyError, IndexError, ValueError):
        return msg


def describe(err: Mapping[str, Any]) -> dict[str, Any]:
    """One pydantic error as ``{"loc", "msg", "type"}``: the location without union tags,
    the project's wording, no path in the message yet (see :func:`render`)."""
    loc = [p for p in err.get("loc", ()) if p not in UNION_TAGS]
    kind = str(err.get("type", "value_error"))
    ctx = err.get("ctx") or {}
    msg = str(err.get("msg", "is not valid"))
    if kind == "json_invalid":
        detail = ctx.get("error")
        msg = f"the request body is not valid JSON: {detail}" if detail else msg
    else:
        msg = _wording(kind, msg, ctx)
    return {"loc": loc, "msg": msg, "type": kind}


def render(error: Mapping[str, Any], root: tuple[str, ...] = ()) -> dict[str, Any]:
    """A described error as shown: ``root`` (``("body",)`` for the API) put in front of its
    location, and its message prefixed by the field's path (``x0[2]: must be ...``)."""
    loc = list(error["loc"])
    msg = str(error["msg"])
    if not loc and error["type"] in ("model_attributes_type", "model_type", "dict_type",
                                     "missing"):
        msg = "the body must be a JSON object, sent with Content-Type: application/json"
    where = path(loc)
    return {"loc": [*root, *loc], "msg": f"{where}: {msg}" if where else msg,
            "type": error["type"]}


def request_error(err: Mapping[str, Any]) -> dict[str, Any]:
    """A FastAPI request-validation error (located under body, query or path) as shown."""
    described = describe(err)
    loc = described["loc"]
    if described["type"] == "json_invalid":
        loc = loc[:1]
    root = tuple(loc[:1]) if loc[:1] and loc[0] in ("body", "query", "path") else ()
    return render({**described, "loc": loc[len(root):]}, root)


class InvalidRequest(ParameterError):
    """A body the contract refuses; ``errors`` holds every error as :func:`describe` gives it
    (locations relative to the body). ``msg``/``loc`` are the first one's."""

    def __init__(self, errors: list[dict[str, Any]]) -> None:
        first = render(errors[0]) if errors else {"loc": [], "msg": "is not valid"}
        super().__init__(str(first["msg"]), tuple(first["loc"]))
        self.errors = errors

    def at(self, *prefix: str | int) -> PidlabError:
        self.errors = [{**e, "loc": [*prefix, *e["loc"]]} for e in self.errors]
        self.loc = tuple(prefix) + self.loc
        self.msg = render(self.errors[0])["msg"] if self.errors else self.msg
        self.args = (self.msg,)
        return self


def errors_of(exc: PidlabError, root: tuple[str, ...] = ()) -> list[dict[str, Any]]:
    """The shown ``{"loc", "msg", "type"}`` list of any core or contract refusal."""
    if isinstance(exc, InvalidRequest):
        return [render(e, root) for e in exc.errors]
    return [{"loc": [*root, *exc.loc], "msg": located(exc.loc, exc.msg), "type": "value_error"}]


def _refusal(exc: ValidationError) -> InvalidRequest:
    return InvalidRequest([describe(e) for e in exc.errors(include_url=False)])


def validate(model: type[_ModelT], data: Any) -> _ModelT:
    """``model.model_validate(data)``, refusing with :class:`InvalidRequest`; a model
    instance passes through."""
    if isinstance(data, model):
        return data
    try:
        return model.model_validate(data)
    except ValidationError as exc:
        raise _refusal(exc) from None


def validate_as(adapter: TypeAdapter[_T], data: Any) -> _T:
    """``adapter.validate_python(data)``, refusing with :class:`InvalidRequest`; an already
    validated model passes through."""
    if isinstance(data, BaseModel):
        return data  # type: ignore[return-value]
    try:
        return adapter.validate_python(data)
    except ValidationError as exc:
        raise _refusal(exc) from None
