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
    """Raise :class:`NonFiniteError` naming a non-finite number in ``obj``, whose JSON
    holds a ``null`` (from a None, the word in a string, or a number orjson wrote so).

    Only the containers whose own JSON holds a ``null`` are walked: orjson encodes a
    subtree some fifty times faster than Python walks it, so a session document with a
    few nulls among its 52 episodes is checked in a few encodings of its parts instead of
    a walk of every number (a 15 kB live document: 95 µs to encode, against 780 µs).
    """
    if isinstance(obj, float):
        if not math.isfinite(obj):
            raise NonFiniteError(f"non-finite number at {path or 'top level'}")
    elif isinstance(obj, np.ndarray):
        if obj.dtype.kind == "O":  # written as its list (``_default``): look at that
            _check(obj.tolist(), path)
        elif obj.dtype.kind in "fc" and not np.isfinite(obj).all():
            raise NonFiniteError(f"non-finite number in array at {path or 'top level'}")
    elif isinstance(obj, dict):
        for key, value in obj.items():
            _check_child(value, f"{path}.{key}")
    elif isinstance(obj, (list, tuple)):
        try:  # fast path: a flat list of numbers
            flat_ok = all(map(math.isfinite, obj))
        except TypeError:  # None, text, containers: look at each
            for i, value in enumerate(obj):
                _check_child(value, f"{path}[{i}]")
        else:
            if not flat_ok:
                raise NonFiniteError(f"non-finite number in list at {path or 'top level'}")
    elif isinstance(obj, np.floating) and not np.isfinite(obj):
        raise NonFiniteError(f"non-finite number at {path or 'top level'}")


def _check_child(value: Any, path: str) -> None:
    if value is None or isinstance(value, (str, int)):
        return  # (bool is an int)
    if isinstance(value, (dict, list, tuple)):
        try:
            nulls = orjson.dumps(value, default=_default, option=_OPTIONS).count(b"null")
        except TypeError:  # something unserialisable inside: walk it to find what
            nulls = -1
        # every None is one null and nothing else writes fewer: as many nulls as Nones
        # means none of them is a NaN or an infinity (a session's comparison with the
        # baseline: its Nones counted in 44 µs, against 450 µs to walk its numbers)
        if nulls == 0 or (nulls > 0 and _nones(value) == nulls):
            return
    _check(value, path)


_SCALARS = frozenset({float, int, bool, str})
_SCALARS_OR_NONE = _SCALARS | {type(None)}
#: The longest list of containers :func:`_nones` walks; a longer one (a document's 52
#: episodes, each a few small lists) is encoded faster than walked, and holds no None if
#: its JSON holds no null. A session's summary (its comparison's large arrays and short
#: lists) is counted in 42 µs, against 190 µs to encode its parts again.
_COUNT_FANOUT = 16


def _nones(obj: Any) -> int | None:
    """How many Nones ``obj`` holds as values (so how many nulls orjson writes for them);
    ``None`` when that cannot be told quickly: an object orjson encodes its own way, a
    numpy array of objects, a list of more than :data:`_COUNT_FANOUT` containers whose JSON
    holds a null."""
    kind = type(obj)
    if obj is None:
        return 1
    if kind in _SCALARS:
        return 0
    if kind is list or kind is tuple:
        kinds = set(map(type, obj))
        if kinds <= _SCALARS:
            return 0
        if kinds <= _SCALARS_OR_NONE:
            return obj.count(None)
        if len(obj) > _COUNT_FANOUT:  # encoded rather than walked: none if no null
            try:
                encoded = orjson.dumps(obj, default=_default, option=_OPTIONS)
            except TypeError:
                return None
            return None if b"null" in encoded else 0
        values: Any = obj
    elif kind is dict:
        values = obj.values()
    elif isinstance(obj, np.ndarray):
        return 0 if obj.dtype.kind in "biufc" else None
    elif isinstance(obj, (np.generic, float, int, str)):
        return 0
    else:
        return None
    total = 0
    for value in values:
        n = _nones(value)
        if n is None:
            return None
        total += n
    return total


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
    # ``null`` (a None, or the word in a string) has its Nones counted, when that is quick
    # (no long list of containers), and is walked, to tell which it is, when they do not
    # account for every null.
    if b"null" in text:
        nones = _nones(obj)
        if nones is None or nones != text.count(b"null"):  # (counting 55 kB takes 36 µs)
            _check(obj, "")
    return text


def loads(data: bytes | str) -> Any:
    """Parse JSON (orjson refuses NaN/Infinity literals)."""
    return orjson.loads(data)
