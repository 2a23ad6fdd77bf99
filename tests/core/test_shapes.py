"""Shape checks against the plant on values the contract typed (core.shapes)."""

from __future__ import annotations

import pytest
from numpy.testing import assert_allclose

from pidlab.core.errors import DimensionError
from pidlab.core.shapes import matrix, vector


@pytest.mark.parametrize(
    ("value", "shape", "expected"),
    [
        ([[1, 2], [3, 4]], (2, 2), [[1.0, 2.0], [3.0, 4.0]]),
        ([[1, 2, 3]], (None, 3), [[1.0, 2.0, 3.0]]),
        ([[1.0], [2.0]], (2, None), [[1.0], [2.0]]),
    ],
)
def test_matrix_accepts(value, shape, expected):
    out = matrix(value, "M", shape)
    assert out.dtype == float
    assert_allclose(out, expected, rtol=0, atol=0)


@pytest.mark.parametrize(
    ("value", "shape", "loc"),
    [
        ([[1, 2], [3]], (None, None), ("M", 1)),  # ragged: the short row is named
        ([[1, 2]], (2, 2), ("M",)),
        ([[1, 2], [3, 4]], (2, 3), ("M", 0)),
        ([], (None, None), ("M",)),
        ([[]], (None, None), ("M", 0)),
    ],
)
def test_matrix_rejects_at_the_row(value, shape, loc):
    with pytest.raises(DimensionError) as info:
        matrix(value, "M", shape)
    assert info.value.loc == loc
    assert "M must be" in info.value.msg


def test_vector():
    assert_allclose(vector(2.5, "v", 3), [2.5, 2.5, 2.5], rtol=0, atol=0)
    assert_allclose(vector([1, 2], "v", 2), [1.0, 2.0], rtol=0, atol=0)
    with pytest.raises(DimensionError, match="must have 3 entries \\(one per state\\), got 2"):
        vector([1, 2], "v", 3, "one per state")
