"""Input disturbances, one module per type; :mod:`.base` says what a module provides.

The registry below is the only list of types: the contract's union of disturbance
objects and the builder are made from it, so a new type is its module plus its name here.
"""

from __future__ import annotations

import importlib
from types import ModuleType
from typing import TYPE_CHECKING, Any

from pydantic import TypeAdapter

from pidlab.contract.types import tagged_union
from pidlab.core.disturbances.base import Disturbance, DisturbanceSpec
from pidlab.core.errors import PidlabError

#: The registry: module names in this package.
MODULES = ("none", "wave", "step", "irregular_sea")

TYPES: dict[str, ModuleType] = {
    m.TYPE: m for m in (importlib.import_module(f"{__name__}.{name}") for name in MODULES)
}


def _tag(kind: str) -> str:
    return f"{kind}-disturbance"


def _kind(value: Any) -> str | None:
    raw = value.get("type", "none") if isinstance(value, dict) else getattr(value, "type", None)
    return _tag(raw) if isinstance(raw, str) and raw in TYPES else None


if TYPE_CHECKING:
    Spec = DisturbanceSpec
else:
    Spec = tagged_union(
        {_tag(kind): module.Spec for kind, module in TYPES.items()}, _kind,
        error_type="disturbance",
        message="type must be one of " + ", ".join(repr(k) for k in TYPES))

SPEC = TypeAdapter(Spec)


def build(spec: DisturbanceSpec, default: DisturbanceSpec, p: int) -> Disturbance:
    """The disturbance of a validated spec; ``default`` is the plant's (its fields fill the
    spec's gaps when it has the same type). Errors are located under ``disturbance``."""
    try:
        return TYPES[spec.type].build(spec, default if default.type == spec.type else None, p)
    except PidlabError as err:
        raise err.at("disturbance") from None


__all__ = ["SPEC", "TYPES", "Disturbance", "DisturbanceSpec", "Spec", "build"]
