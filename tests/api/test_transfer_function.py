"""The transfer-function plant's refusals through a real server and through ``pidlab run``:
a 422 naming the field, and the CLI's message word for word."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import httpx
import pytest

from pidlab.contract.messages import path

from .test_contract_parity import run_cli

pytestmark = pytest.mark.slow  # a CLI process per case

TF: dict[str, Any] = {"type": "transfer-function", "num": [[[1.0], [2.0]]],
                      "den": [[[5.0, 1.0], [3.0, 1.0]]], "delay": [[2.0, 1.0]],
                      "time_unit": "min", "dt": 1.0}

CASES: list[tuple[dict[str, Any], list[Any], str]] = [
    ({"delay": [[-1.0, 1.0]]}, ["body", "plant", "delay", 0, 0], "must not be negative"),
    ({"delay": [[2.5, 1.0]]}, ["body", "plant", "delay", 0, 0], "nearest dt"),
    ({"num": [[[1.0, 0.0, 0.0], [2.0]]]}, ["body", "plant", "num", 0, 0], "improper"),
    ({"num": [[[1.0], [0.0]]]}, ["body", "plant", "num", 0, 1], "all zeros"),
    ({"delay": [[51.0, 1.0]]}, ["body", "plant", "delay", 0, 0], "at most"),
    ({"time_unit": "h"}, ["body", "plant", "time_unit"], ""),
]


@pytest.mark.parametrize(("change", "loc", "words"), CASES,
                         ids=[str(c[1][3:]) for c in CASES])
def test_refusals_through_the_api_and_the_cli(client: httpx.Client, tmp_path: Path,
                                              change: dict[str, Any], loc: list[Any],
                                              words: str) -> None:
    body = {"plant": {**TF, **change}}
    r = client.post("/api/simulations", json=body)
    assert r.status_code == 422, r.text
    detail = r.json()["detail"]
    assert [e["loc"] for e in detail] == [loc]
    assert detail[0]["msg"].startswith(path(loc[1:]))
    assert words in detail[0]["msg"]
    proc = run_cli({"kind": "simulation", **body}, tmp_path)
    assert proc.returncode == 2, proc.stderr.decode()
    assert proc.stderr.decode().splitlines() == [f"pidlab run: {detail[0]['msg']}"]


def test_non_finite_delay_is_refused(client: httpx.Client) -> None:
    raw = ('{"plant": {"type": "transfer-function", "num": [[[1]]], "den": [[[2, 1]]], '
           '"delay": [[NaN]], "dt": 1}}')
    r = client.post("/api/simulations", content=raw, headers={"content-type": "application/json"})
    assert r.status_code == 422
    assert r.json()["detail"][0]["loc"][:3] == ["body", "plant", "delay"]


def test_describe_reports_time_unit_and_delays(client: httpx.Client) -> None:
    r = client.post("/api/plants/describe", json={"plant": TF})
    assert r.status_code == 200, r.text
    doc = r.json()
    assert doc["time_unit"] == "min"
    assert doc["delay_samples"] == [[2, 1]]
    assert doc["n_states"] == 2 + 2  # the shared register of the longer delay, two lags
