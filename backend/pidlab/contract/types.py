"""Field types of the contract: finite numbers, vectors, matrices and tagged unions.

Everything is a native pydantic type, so the JSON schema is generated and an error inside
a list is located at its index (``["jacobian", 1, 0]``). Unions are *tagged* by a function
of the value (never "try each member"), so an error names one member's field; the tags are
internal and :mod:`pidlab.contract.messages` takes them out of error locations.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import TYPE_CHECKING, Annotated, Any, TypeAlias, Union

from pydantic import BaseModel, ConfigDict, Discriminator, Field, Tag

from pidlab.contract.limits import MAX_NAME, MAX_SEED, MAX_SIGNALS, MAX_STATES

#: Every tag of every tagged union (left out of error locations).
UNION_TAGS: set[str] = set()


class ContractModel(BaseModel):
    """A request object: unknown fields and non-finite numbers are refused; once
    validated it is a value (frozen), which is what the core receives."""

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False, frozen=True)


def tagged_union(members: Mapping[str, Any], kind: Callable[[Any], str | None], *,
                 error_type: str, message: str) -> Any:
    """``Annotated[Union[...], Discriminator(kind)]`` of ``members`` (tag → type).

    ``kind(value)`` returns the tag of the member that must validate ``value``, or None,
    which is the error ``error_type`` with ``message``.
    """
    UNION_TAGS.update(members)
    options = tuple(Annotated[t, Tag(tag)] for tag, t in members.items())
    return Annotated[Union[options], Discriminator(  # noqa: UP007 (a runtime tuple of types)
        kind, custom_error_type=error_type, custom_error_message=message)]


def is_number(value: Any) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool)


def _vector_kind(value: Any) -> str | None:
    if is_number(value):
        return "one-number"
    return "list-of-numbers" if isinstance(value, list) else None


def _rows_kind(value: Any) -> str | None:
    if isinstance(value, list) and value and all(isinstance(r, list) for r in value):
        return "list-of-rows"
    return _vector_kind(value)


FiniteFloat = Annotated[float, Field(strict=True, allow_inf_nan=False)]
Seed = Annotated[int, Field(strict=True, ge=0, le=MAX_SEED)]
Name = Annotated[str, Field(min_length=1, max_length=MAX_NAME)]
Names = Annotated[list[Name], Field(max_length=MAX_SIGNALS)]


NonNegative = Annotated[float, Field(strict=True, allow_inf_nan=False, ge=0)]
Positive = Annotated[float, Field(strict=True, allow_inf_nan=False, gt=0)]


def Numbers(max_len: int, item: Any = FiniteFloat) -> Any:  # noqa: N802 (a type factory)
    """A list of at most ``max_len`` finite numbers (each an ``item``)."""
    return Annotated[list[item], Field(max_length=max_len)]


def Matrix(max_rows: int, max_cols: int) -> Any:  # noqa: N802
    """A list of at most ``max_rows`` rows of at most ``max_cols`` finite numbers."""
    rows = Numbers(max_cols)
    return Annotated[list[rows], Field(max_length=max_rows)]  # type: ignore[valid-type]


def Vector(max_len: int, what: str, item: Any = FiniteFloat) -> Any:  # noqa: N802
    """A list of finite numbers (``what``: one per input, ...) or one number for all."""
    return tagged_union(
        {"one-number": item, "list-of-numbers": Numbers(max_len, item)}, _vector_kind,
        error_type="vector", message=f"must be a list of numbers ({what}) or one number for all")


# pydantic validates the tagged unions; mypy sees the plain types they produce.
Vec = float | list[float]
Mat = list[list[float]]

if TYPE_CHECKING:
    InputVector: TypeAlias = Vec
    OutputVector: TypeAlias = Vec
    StateVector: TypeAlias = Vec
    NonNegativeOutputs: TypeAlias = Vec
    SignalMatrix: TypeAlias = Mat
    StateMatrix: TypeAlias = Mat
    InputMatrix: TypeAlias = Mat
    OutputMatrix: TypeAlias = Mat
    Weight: TypeAlias = Vec | Mat
else:
    InputVector = Vector(MAX_SIGNALS, "one per input")
    OutputVector = Vector(MAX_SIGNALS, "one per output")
    StateVector = Vector(MAX_STATES, "one per state")
    NonNegativeOutputs = Vector(MAX_SIGNALS, "one per output", NonNegative)
    SignalMatrix = Matrix(MAX_SIGNALS, MAX_SIGNALS)
    StateMatrix = Matrix(MAX_STATES, MAX_STATES)
    InputMatrix = Matrix(MAX_STATES, MAX_SIGNALS)
    OutputMatrix = Matrix(MAX_SIGNALS, MAX_STATES)
    #: A diagonal weight: one number, the diagonal, or the (diagonal) matrix.
    Weight = tagged_union(
        {"one-number": NonNegative, "list-of-numbers": Numbers(MAX_SIGNALS, NonNegative),
         "list-of-rows": Matrix(MAX_SIGNALS, MAX_SIGNALS)}, _rows_kind,
        error_type="weight",
        message="must be a list of numbers (the diagonal, one per output), a diagonal matrix, "
                "or one number for all")
