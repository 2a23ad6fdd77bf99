"""Controllers, one module per type; :mod:`.base` says what a module provides.

The registry below is the only list of types: the contract's union of controller
objects and :func:`make_controller` are made from it, so a new type is its module plus
its name here.
"""

from __future__ import annotations

import importlib
from types import ModuleType
from typing import TYPE_CHECKING, Any

from pydantic import TypeAdapter

from pidlab.contract.messages import validate_as
from pidlab.contract.types import tagged_union
from pidlab.core.controllers.base import Controller, ControllerSpec, Gains, Saturation
from pidlab.core.controllers.lqr import lqr_gain
from pidlab.core.errors import PidlabError
from pidlab.core.plants.base import Plant

#: The registry: module names in this package.
MODULES = ("none", "pid", "lqr", "lqi", "lqg")

TYPES: dict[str, ModuleType] = {
    m.TYPE: m for m in (importlib.import_module(f"{__name__}.{name}") for name in MODULES)
}
CONTROLLER_TYPES = tuple(TYPES)


def _tag(kind: str) -> str:
    return f"{kind}-controller"


def _kind(value: Any) -> str | None:
    raw = value.get("type") if isinstance(value, dict) else getattr(value, "type", None)
    return _tag(raw) if isinstance(raw, str) and raw in TYPES else None


if TYPE_CHECKING:
    Spec = ControllerSpec
else:
    Spec = tagged_union(
        {_tag(kind): module.Spec for kind, module in TYPES.items()}, _kind,
        error_type="controller",
        message="type must be one of " + ", ".join(repr(k) for k in TYPES))

SPEC: TypeAdapter[ControllerSpec] = TypeAdapter(Spec)


def make_controller(plant: Plant, spec: ControllerSpec | dict[str, Any] | None) -> Controller:
    """The controller of a spec (a validated model, or a dict validated here); None is the
    plant's reference LQR. Errors are located relative to the controller object."""
    if spec is None:
        spec = plant.defaults()["lqr"]
    checked = validate_as(SPEC, spec)
    return TYPES[checked.type].build(plant, checked)


def checked_controller(plant: Plant, spec: ControllerSpec | dict[str, Any] | None,
                       field_name: str) -> Controller:
    """:func:`make_controller` with errors located under ``field_name``."""
    try:
        return make_controller(plant, spec)
    except PidlabError as err:
        raise err.at(field_name) from None


__all__ = ["CONTROLLER_TYPES", "SPEC", "TYPES", "Controller", "ControllerSpec", "Gains",
           "Saturation", "Spec", "checked_controller", "lqr_gain", "make_controller"]
