"""The plant interface's array checks (as_matrix, as_vector) and the plant catalog's resolution."""

from __future__ import annotations

import numpy as np
import pytest
from numpy.testing import assert_allclose

from pidlab.core.errors import DimensionError, ParameterError, UnknownPlantError
from pidlab.core.plants.base import as_matrix, as_vector
from pidlab.core.plants.catalog import plant_ids, resolve


@pytest.mark.parametrize(
    ("value", "shape", "expected"),
    [
        ([[1, 2], [3, 4]], (2, 2), [[1.0, 2.0], [3.0, 4.0]]),
        ([[1, 2, 3]], (None, 3), [[1.0, 2.0, 3.0]]),
        ([1, 2, 3], (1, 3), [[1.0, 2.0, 3.0]]),  # a single row may be given flat
        (np.eye(2), (2, None), [[1.0, 0.0], [0.0, 1.0]]),
    ],
)
def test_as_matrix_accepts(value, shape, expected):
    out = as_matrix(value, "M", shape)
    assert out.dtype == float
    assert_allclose(out, expected, rtol=0, atol=0)


@pytest.mark.parametrize(
    ("value", "shape", "error"),
    [
        ([[1, 2], [3]], (None, None), DimensionError),  # ragged
        ([1, 2], (2, 2), DimensionError),
        ([[[1.0]]], (None, None), DimensionError),
        ([[1, 2]], (2, 2), DimensionError),
        ([[1, 2], [3, 4]], (2, 3), DimensionError),
        ([[1.0, float("nan")]], (1, 2), ParameterError),
        ("abc", (None, None), DimensionError),
    ],
)
def test_as_matrix_rejects(value, shape, error):
    with pytest.raises(error) as info:
        as_matrix(value, "M", shape)
    assert info.value.loc == ("M",)


def test_as_vector():
    assert_allclose(as_vector(2.5, "v", 3), [2.5, 2.5, 2.5], rtol=0, atol=0)
    assert_allclose(as_vector([1, 2], "v", 2), [1.0, 2.0], rtol=0, atol=0)
    with pytest.raises(DimensionError, match="must have 3 entries \\(one per state\\), got 2"):
        as_vector([1, 2], "v", 3, "one per state")
    with pytest.raises(DimensionError):
        as_vector([[1, 2]], "v", 2)
    with pytest.raises(ParameterError):
        as_vector([1.0, float("inf")], "v", 2)


def test_resolve():
    assert plant_ids() == ["catamaran", "quadruple-tank"]
    assert resolve("catamaran").id == "catamaran"
    assert resolve({"id": "quadruple-tank"}).params == {"operating_point": "P-"}
    assert resolve({"id": "quadruple-tank", "params": {"operating_point": "P+"}}).params == \
        {"operating_point": "P+"}
    with pytest.raises(UnknownPlantError):
        resolve("submarine")
    with pytest.raises(ParameterError):
        resolve({"name": "catamaran"})
    with pytest.raises(ParameterError) as info:
        resolve({"id": 3})
    assert info.value.loc == ("id",)
