"""The finite-only JSON encoder: NaN and infinity are refused wherever they hide."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from pidlab.encoding import NonFiniteError, dumps, loads

BAD = [float("nan"), float("inf"), -float("inf")]


@pytest.mark.parametrize("bad", BAD, ids=["nan", "inf", "-inf"])
@pytest.mark.parametrize(
    "wrap",
    [
        lambda x: x,
        lambda x: [1.0, x],
        lambda x: [[1.0, 2.0], [3.0, x]],
        lambda x: {"a": {"b": [0, {"c": x}]}},
        lambda x: (1.0, x),
        lambda x: ["text", x],
        lambda x: np.array([1.0, x]),
        lambda x: np.array([[1.0, 2.0], [x, 3.0]])[:, ::-1],
        lambda x: {"trace": {"y": np.array([[0.0, x]])}},
        lambda x: [np.array([1.0, 2.0]), np.array([x, 0.0])],
        lambda x: np.float64(x),
        lambda x: [np.float32(x)],
        lambda x: {"v": np.float32(x)},
        lambda x: np.array([1.0, x], dtype=np.float32),
        lambda x: [[0.0, 1.0]] * 40 + [[x, 1.0]],
        lambda x: [[0.0, None]] * 40 + [[x, 1.0]],
        lambda x: [[[0.0, 1.0]]] * 40 + [[[1.0, x]]],
        lambda x: [[0.0, 1.0], {1: x}],
        lambda x: [[0.0, 1.0]] * 40 + [{1: x}],
        lambda x: [["text", 1.0]] * 40 + [["text", x]],
    ],
    ids=["scalar", "list", "nested-list", "nested-dict", "tuple", "mixed-list", "array",
         "non-contiguous-array", "array-in-dict", "list-of-arrays", "np.float64", "np.float32-in-list",
         "np.float32-in-dict", "float32-array", "long-trajectory", "long-rows-with-none",
         "long-3d-list", "row-then-int-keyed-dict", "long-rows-then-dict", "long-rows-of-text"],
)
def test_non_finite_is_refused(wrap, bad):
    with pytest.raises(NonFiniteError):
        dumps(wrap(bad))


def test_nulls_and_text_inside_long_rows_are_not_refused():
    rows = [[0.0, None]] * 40 + [["text", 1.0], [2, 3]]
    assert loads(dumps({"rows": rows, "m": [[1, 2], [3, 4]]})) == {"rows": rows, "m": [[1, 2], [3, 4]]}


def test_non_finite_error_is_a_value_error_naming_the_place():
    with pytest.raises(ValueError, match=r"\.a\.b"):
        dumps({"a": {"b": [1.0, float("nan")]}})


@pytest.mark.parametrize(
    "array",
    [
        np.arange(12.0).reshape(3, 4)[:, ::2],
        np.arange(12.0).reshape(3, 4).T,
        np.arange(10.0)[::3],
        np.asfortranarray(np.arange(6.0).reshape(2, 3)),
        np.arange(6, dtype=np.int64).reshape(3, 2)[::-1],
    ],
    ids=["column-slice", "transpose", "strided", "fortran", "reversed-int"],
)
def test_non_contiguous_arrays_serialise_as_their_values(array):
    assert json.loads(dumps({"a": array})) == {"a": array.tolist()}


def test_numpy_scalars_and_plain_values():
    doc = {"f": np.float64(1.5), "f32": np.float32(0.25), "i": np.int64(3), "b": True, "n": None,
           "s": "x", "big": 1e300, "tiny": 5e-324, 1: "non-string key"}
    assert json.loads(dumps(doc)) == {"f": 1.5, "f32": 0.25, "i": 3, "b": True, "n": None, "s": "x",
                                      "big": 1e300, "tiny": 5e-324, "1": "non-string key"}


def test_floats_round_trip_exactly():
    values = [math.pi, 1 / 3, 2.0**-1074, 1.7976931348623157e308, -0.0, 8.3e-5]
    assert loads(dumps(values)) == values
    arr = np.random.default_rng(0).standard_normal((5, 3))
    np.testing.assert_array_equal(np.array(loads(dumps(arr))), arr)


def test_indent_is_still_the_same_json():
    doc = {"a": [1.0, 2.0], "b": {"c": np.array([3.0])}}
    assert json.loads(dumps(doc, indent=True)) == json.loads(dumps(doc))
    assert b"\n" in dumps(doc, indent=True)


@pytest.mark.parametrize("text", ["NaN", "[Infinity]", '{"a": -Infinity}'])
def test_loads_refuses_non_finite_literals(text):
    with pytest.raises(ValueError):
        loads(text)


def test_a_non_finite_number_beside_nulls_is_found_and_named():
    """Only the parts whose JSON holds a null are walked; the NaN is still found there."""
    trajectory = {"t": list(np.linspace(0, 1, 400)), "y": [[0.5, 0.25]] * 400}
    doc = {"reason": None, "episodes": [{"index": i, "cost": 1.0} for i in range(52)],
           "comparison": {"pid": {"trajectory": trajectory, "settling_time": [None, math.nan]},
                          "baseline": {"trajectory": trajectory, "settling_time": [None, 1.0]}}}
    with pytest.raises(NonFiniteError, match=r"^non-finite number at \.comparison\.pid"
                                             r"\.settling_time\[1\]$"):
        dumps(doc)
    doc["comparison"]["pid"]["settling_time"] = [None, "null", 2.0]
    assert loads(dumps(doc)) == json.loads(json.dumps(doc))


def test_an_unserialisable_value_is_a_type_error_unless_a_non_finite_number_is_there_too():
    with pytest.raises(TypeError):
        dumps({"a": [None, object()], "b": 1.0})
    with pytest.raises(NonFiniteError):
        dumps({"a": [None, object()], "b": [math.inf]})


@pytest.mark.parametrize("bad", BAD, ids=["nan", "inf", "-inf"])
@pytest.mark.parametrize("wrap", [
    lambda x: {"reason": None, "c": {"st": None, "v": x}},
    lambda x: {"reason": None, "c": [[None, 1.0], [2.0, x]]},
    lambda x: {"reason": None, "c": {None: 1.0, "v": x}},  # a None key writes a "null" too
    lambda x: {"reason": None, "c": ["null", None, x]},  # and so does the word
    lambda x: {"reason": None, "c": [None, np.array([None, x], dtype=object)]},
    lambda x: {"reason": None, "c": [None, np.array([1.0, x])]},
    lambda x: {"reason": None, "c": [None, {"d": [np.float64(x)]}]},
    lambda x: {"reason": None, "c": (None, [1.0, x], None)},
    lambda x: {"reason": None, "episodes": [{"cost": 1.0}] * 40, "c": x},
    lambda x: {"reason": None, "episodes": [{"cost": 1.0}] * 40 + [{"cost": x}]},
    lambda x: {"reason": None, "episodes": [{"cost": None}] * 40 + [{"cost": x}]},
], ids=["dict", "rows", "none-key", "word", "object-array", "array", "np-scalar", "tuple",
        "beside-long-list", "in-long-list", "in-long-list-of-nones"])
def test_a_non_finite_number_among_as_many_nulls_as_nones_elsewhere_is_found(wrap, bad):
    """A part whose nulls are all Nones is let through uncounted; one null too many (a
    NaN or an infinity, written as null) has it walked, and the number is found."""
    with pytest.raises(NonFiniteError):
        dumps(wrap(bad))


def test_a_part_whose_nulls_are_all_nones_encodes_as_orjson_does():
    doc = {"reason": None, "c": {"st": [None, 1.0], "rows": [[None, 2.0]] * 30, "n": None,
                                 "a": np.array([1.0, 2.0]), "w": ["text", None]}}
    assert loads(dumps(doc)) == json.loads(json.dumps(
        {**doc, "c": {**doc["c"], "a": [1.0, 2.0]}}))


@pytest.mark.parametrize("bad", BAD, ids=["nan", "inf", "-inf"])
@pytest.mark.parametrize("wrap", [
    lambda x: [None, x],
    lambda x: {"reason": None, "cost": x},
    lambda x: {None: x},  # its key writes a "null", its value another
    lambda x: ["null", x, None],
    lambda x: (None, np.array([x])),
], ids=["list", "dict", "none-key", "word", "tuple-array"])
def test_a_document_with_one_null_more_than_its_nones_is_walked(wrap, bad):
    """The whole document's nulls are counted against its Nones first: one more (the
    NaN or infinity, written as null) and the number is still found."""
    with pytest.raises(NonFiniteError):
        dumps(wrap(bad))


@pytest.mark.parametrize("bad", BAD, ids=["nan", "inf", "-inf"])
def test_a_summary_counted_whole_still_has_its_non_finite_number_found_and_named(bad):
    """A session summary (short lists, large arrays: no long list of containers) has its
    Nones counted as a whole; one null more than them, and the number is found where it is."""
    side = {"trajectory": {"t": np.linspace(0, 1, 300), "y": np.ones((300, 2))},
            "settling_time": [None, 1.5], "eigenvalues": [[0.5, 0.1]] * 8}
    summary = {"reason": None, "comparison": {"pid": side, "baseline": {**side}}}
    assert loads(dumps(summary))["comparison"]["pid"]["settling_time"] == [None, 1.5]
    summary["comparison"]["baseline"] = {**side, "settling_time": [None, bad]}
    with pytest.raises(NonFiniteError, match=r"^non-finite number at \.comparison\.baseline"
                                             r"\.settling_time\[1\]$"):
        dumps(summary)
