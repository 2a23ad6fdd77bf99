"""examples/paper_via_client.ipynb: valid nbformat 4, and its code runs against a real server."""

from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest

from .dask_support import DaskProcesses
from .support import LiveServer

pytestmark = pytest.mark.slow
NOTEBOOK = Path(__file__).resolve().parents[2] / "examples" / "paper_via_client.ipynb"


def test_notebook_is_valid_nbformat() -> None:
    nb = json.loads(NOTEBOOK.read_text())
    assert nb["nbformat"] == 4 and nb["nbformat_minor"] >= 4
    ids = [c["id"] for c in nb["cells"]]
    assert len(set(ids)) == len(ids)
    for cell in nb["cells"]:
        assert cell["cell_type"] in ("markdown", "code")
        assert isinstance(cell["source"], list) and all(isinstance(s, str) for s in cell["source"])
        if cell["cell_type"] == "code":
            assert cell["outputs"] == [] and cell["execution_count"] is None


def test_notebook_runs_against_a_real_server(serve: Callable[..., LiveServer],
                                             dask_cluster: DaskProcesses,
                                             monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("PIDLAB_DASK_SCHEDULER", dask_cluster.address)
    live = serve(access_code="nb-code")
    monkeypatch.setenv("PIDLAB_URL", live.url)
    monkeypatch.setenv("PIDLAB_ACCESS_CODE", "nb-code")
    nb = json.loads(NOTEBOOK.read_text())
    namespace: dict[str, Any] = {"__name__": "__notebook__"}
    for k, cell in enumerate(c for c in nb["cells"] if c["cell_type"] == "code"):
        exec(compile("".join(cell["source"]), f"{NOTEBOOK.name}[code cell {k}]", "exec"), namespace)
    assert namespace["doc"]["status"] == "max_episodes"
