"""The same bad spec gets the same located messages from ``pidlab run`` and from the API.

Both validate with the contract's models and word errors with its one mapper; this runs
the real CLI in a subprocess and a real uvicorn server, and compares what each says.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path
from typing import Any

import httpx
import pytest

from pidlab.contract.messages import path

pytestmark = pytest.mark.slow  # a CLI process per case

REPO = Path(__file__).resolve().parents[2]
J = [[8.3e-05, 6.3e-05], [-2.9e-04, 3.69e-04]]

#: (kind, body, the locations the API must report, in order)
CASES: list[tuple[str, dict[str, Any], list[list[Any]]]] = [
    ("session", {"plant": "catamaran", "eta": -1, "jacobian": [[1, 2], ["x", 4]],
                 "scenario": {"x0": [0, 0, True, 0]}, "weights": {"W_Q": 1}},
     [["body", "scenario", "x0", 2], ["body", "weights", "W_Q"], ["body", "eta"],
      ["body", "jacobian", 1, 0]]),
    ("simulation", {"plant": "catamaran", "controller": {"type": "pid", "Kp": [[1, 2], [3]]}},
     [["body", "controller", "Kp", 1]]),
    ("simulation", {"plant": "catamaran", "scenario": {"disturbance": {"type": "gust"}}},
     [["body", "scenario", "disturbance"]]),
    ("probe", {"plant": "catamaran", "delta_u": [20, 0], "u0": [10, 10]},
     [["body", "delta_u", 1]]),
    ("probe", {"plant": {"type": "state-space", "A": [[0, 1], [0, 0]], "B": [[0], [1]],
                         "C": [[1, 0]], "D": [[0.5]], "dt": 0.1}},
     [["body", "plant", "D", 0, 0]]),
    ("session", {"plant": "catamaran", "jacobian": "exact"}, [["body", "jacobian"]]),
    ("session", {"plant": "catamaran", "jacobian": J,
                 "baseline": {"type": "lqr", "Q": [[9e307, 0, 0, 0], [0, 9e307, 0, 0],
                                                   [0, 0, 9e307, 0], [0, 0, 0, 9e307]]}},
     [["body", "baseline", "Q"]]),
    ("simulation", {"plant": {"id": "quadruple-tank", "params": {"operating_point": "P0"}}},
     [["body", "plant", "params", "operating_point"]]),
]

ROUTES = {"probe": "/api/probes", "simulation": "/api/simulations", "session": "/api/sessions"}


def run_cli(spec: dict[str, Any], tmp_path: Path) -> subprocess.CompletedProcess[bytes]:
    file = tmp_path / "spec.json"
    file.write_text(json.dumps(spec))
    backend = str(REPO / "backend")
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(
        p for p in (backend, os.environ.get("PYTHONPATH")) if p)}
    return subprocess.run([sys.executable, "-m", "pidlab", "run", str(file)], env=env,
                          capture_output=True, timeout=120, check=False)


@pytest.mark.parametrize(("kind", "body", "locs"), CASES,
                         ids=[f"{k}-{i}" for i, (k, _, _) in enumerate(CASES)])
def test_cli_and_api_say_the_same(client: httpx.Client, tmp_path: Path, kind: str,
                                  body: dict[str, Any], locs: list[list[Any]]) -> None:
    r = client.post(ROUTES[kind], json=body)
    assert r.status_code == 422, r.text
    detail = r.json()["detail"]
    assert [e["loc"] for e in detail] == locs
    for e in detail:
        assert e["msg"].startswith(path(e["loc"][1:]))  # the message names the field
        assert " at 0x" not in e["msg"] and "<function" not in e["msg"]

    proc = run_cli({"kind": kind, **body}, tmp_path)
    assert proc.returncode == 2, proc.stderr.decode()
    assert proc.stdout == b""
    lines = proc.stderr.decode().splitlines()
    assert lines == [f"pidlab run: {e['msg']}" for e in detail]
