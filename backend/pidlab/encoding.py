"""JSON encoding shared by the API, the WebSocket and the CLI: orjson, finite numbers only."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import orjson

_OPTIONS = orjson.OPT_SERIALIZE_NUMPY | orjson.OPT_NON_STR_KEYS


class NonFiniteError(ValueError):
    """A NaN or an infinity was about to leave the program."""


def _check(obj: Any, path: str) -> None:
    if isinstance(obj, float):
        if not math.isfinite(obj):
            raise NonFiniteError(f"non-finite number at {path or 'top level'}")
    elif isinstance(obj, np.ndarray):
        if obj.dtype.kind in "fc" and not np.isfinite(obj).all():
            raise NonFiniteError(f"non-finite number in array at {path or 'top level'}")
    elif isinstance(obj, dict):
        for key, value in obj.items():
            _check(value, f"{path}.{key}")
    elif isinstance(obj, (list, tuple)):
        if obj and isinstance(obj[0], (list, tuple)) and _numeric_ok(obj, path):
            return  # a matrix or a trajectory of numbers, all finite
        try:  # fast path: a flat list of numbers
            flat_ok = all(map(math.isfinite, obj))
        except TypeError:  # nested lists, strings, dicts: walk them
            for i, value in enumerate(obj):
                _check(value, f"{path}[{i}]")
        else:
            if not flat_ok:
                raise NonFiniteError(f"non-finite number in list at {path or 'top level'}")
    elif isinstance(obj, np.floating) and not np.isfinite(obj):
        raise NonFiniteError(f"non-finite number at {path or 'top level'}")


def _numeric_ok(obj: list[Any] | tuple[Any, ...], path: str) -> bool:
    """Check a list of flat lists of numbers (a matrix, a trajectory) a row at a time.

    ``True`` when every item of ``obj`` is a list of numbers, all finite; ``False`` when
    some item is anything else (the caller walks it). Walking a 300 × 2 list element by
    element costs ten times orjson's own encoding of it.
    """
    if len(obj) > 16:  # long (a trajectory): numpy converts it faster than rows are walked
        try:
            arr = np.asarray(obj)
        except (ValueError, TypeError):  # ragged
            return False
        if arr.dtype.kind not in "fiub" or arr.ndim != 2:  # None, text, objects, deeper
            return False
        ok = bool(np.isfinite(arr).all())
    else:
        if not all(isinstance(row, (list, tuple)) for row in obj):
            return False
        try:
            ok = all(all(map(math.isfinite, row)) for row in obj)
        except TypeError:  # deeper lists, None, strings
            return False
    if not ok:
        raise NonFiniteError(f"non-finite number in list at {path or 'top level'}")
    return True


def _default(obj: Any) -> Any:
    if isinstance(obj, np.ndarray):  # orjson serialises only C-contiguous arrays natively
        return obj.tolist()
    if isinstance(obj, np.generic):
        return obj.item()
    raise TypeError(f"cannot serialise {type(obj).__name__}")


def dumps(obj: Any, *, indent: bool = False) -> bytes:
    """Serialise ``obj`` to JSON bytes, refusing NaN and infinities anywhere.

    orjson alone would silently write ``null`` for them; pidlab's contract is that
    every number it returns is finite, so a non-finite value is a bug to surface.
    The bytes are exactly orjson's.
    """
    try:
        text = orjson.dumps(obj, default=_default,
                            option=_OPTIONS | (orjson.OPT_INDENT_2 if indent else 0))
    except TypeError:  # unserialisable: a non-finite number still takes precedence
        _check(obj, "")
        raise
    # orjson writes every NaN and infinity (Python, numpy scalar or array) as ``null``, so
    # output without ``null`` is all finite and needs no walk: an episode frame (~100 µs
    # of walking, more than orjson's own encoding) is checked for free. Output with a
    # ``null`` (a None, or the word in a string) is walked to tell which it is.
    if b"null" in text:
        _check(obj, "")
    return text


def loads(data: bytes | str) -> Any:
    """Parse JSON (orjson refuses NaN/Infinity literals)."""
    return orjson.loads(data)
