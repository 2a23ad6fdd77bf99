"""engine/display.py's compiled checks and copies against numpy computing the same thing."""

from __future__ import annotations

import numpy as np
import pytest

from pidlab.core.engine import display


def _cases() -> list[np.ndarray]:
    rng = np.random.default_rng(7)
    base = rng.normal(size=(5, 4)) * 1e3
    out = []
    for dtype in (np.float32, np.float64):
        a = base.astype(dtype)
        out += [a, a[:, ::2], np.zeros((0, 3), dtype)]  # C-ordered, strided view, empty
        for bad in (np.nan, np.inf, -np.inf):
            for where in ((0, 0), (4, 3), (2, 1)):
                b = a.copy()
                b[where] = bad
                out.append(b)
        frozen = a.copy()
        frozen[1, 1] = np.nan
        frozen.flags.writeable = False  # numpy's path, same answer
        out.append(frozen)
    return out


@pytest.mark.parametrize("a", _cases())
def test_all_finite_is_numpys_isfinite_all(a: np.ndarray) -> None:
    assert display.all_finite(a) is bool(np.isfinite(a).all())


@pytest.mark.parametrize("scale", [1.0, 1e37, 1e39])
@pytest.mark.parametrize("layout", ["c", "strided", "read-only"])
def test_single_precision_is_numpys_astype_and_says_whether_it_is_finite(scale: float,
                                                                         layout: str) -> None:
    """Bit for bit as ``astype(np.float32)``, past float32's range (3.4e38) included."""
    g = np.random.default_rng(1).normal(size=(3, 7, 2, 2)) * scale
    g[0, 0, 0, 0] = 1.0 + 2.0 ** -30  # rounds in single precision
    if layout == "strided":
        g = g[:, ::2]
    elif layout == "read-only":
        g.flags.writeable = False
    single, finite = display.single_precision(g)
    with np.errstate(over="ignore"):
        want = g.astype(np.float32)
    assert single.dtype == np.float32 and single.shape == g.shape
    assert single.tobytes() == want.tobytes()
    assert finite is bool(np.isfinite(want).all()) and finite is (scale < 1e38)
    g_nan = np.array(g)
    g_nan[2, -1, 1, 0] = np.nan
    assert display.single_precision(g_nan)[1] is False
