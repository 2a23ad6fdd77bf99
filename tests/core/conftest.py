"""Shared fixtures of the core tests: the repository root and the benchmark's numpy reference."""

from __future__ import annotations

import importlib.util
import os
from pathlib import Path
from types import ModuleType

import pytest

REPO = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="session")
def repo() -> Path:
    return REPO


@pytest.fixture(scope="session")
def cli_env() -> dict[str, str]:
    """Environment for ``python -m pidlab`` in a subprocess, finding the package in backend/."""
    path = os.environ.get("PYTHONPATH")
    backend = str(REPO / "backend")
    return {**os.environ, "PYTHONPATH": backend if not path else f"{backend}{os.pathsep}{path}"}


def load_bench() -> ModuleType:
    """bench/learning.py loaded from its file (it is not a package)."""
    spec = importlib.util.spec_from_file_location("pidlab_bench_learning", REPO / "bench" / "learning.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.fixture
def bench() -> ModuleType:
    """A fresh copy per test, so a test may change its module-level weights safely."""
    return load_bench()
