"""Shape checks against the plant, on values the contract already typed.

The contract guarantees lists of finite numbers of bounded size; only the plant knows how
long they must be. Errors are located at the field, or at the row that has the wrong
length (``("Kp", 1)``), relative to the object being built.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from pidlab.core.errors import DimensionError

Vec = float | Sequence[float]
Mat = Sequence[Sequence[float]]


def vector(value: Vec, name: str, length: int, what: str = "") -> np.ndarray:
    """``value`` as a (length,) float array; one number is broadcast."""
    if isinstance(value, (int, float)):
        return np.full(length, float(value))
    if len(value) != length:
        per = f" ({what})" if what else ""
        raise DimensionError(f"{name} must have {length} entries{per}, got {len(value)}", (name,))
    return np.array(value, dtype=float)


def matrix(value: Mat, name: str, shape: tuple[int | None, int | None]) -> np.ndarray:
    """``value`` (a list of rows) as a float array of ``shape`` (None: any size)."""
    rows, cols = shape
    want = f"{'any' if rows is None else rows}×{'any' if cols is None else cols}"
    if (rows is not None and len(value) != rows) or len(value) == 0:
        raise DimensionError(f"{name} must be {want}, got {len(value)} rows", (name,))
    width = len(value[0]) if cols is None else cols
    for i, row in enumerate(value):
        if len(row) != width or len(row) == 0:
            raise DimensionError(f"{name} must be {want}: row {i} has {len(row)} entries, "
                                 f"not {width}", (name, i))
    return np.array(value, dtype=float).reshape(len(value), width)
